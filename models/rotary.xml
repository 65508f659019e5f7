<mujoco model="single-link rotary arm">
  <!-- Rigid parts of a single-link rotary arm (seeds 004 and 001): a pedestal with the drive
       (motor and gear) and the hub it turns. Mount "hub": the rotor on hinge "hub" about the
       vertical; the link's root lies on the hub's x axis at the root offset (the hub radius).
       The hub's inertia comes from the link's root; the motor's rotor inertia, gear, friction
       and torque limits from the scenario's motor actuator. Geometry here is only drawn. -->
  <default>
    <geom contype="0" conaffinity="0" mass="0" group="2" rgba="0.35 0.37 0.4 1"/>
  </default>
  <worldbody>
    <geom name="pedestal" type="cylinder" size="0.05 0.15" pos="0 0 -0.2"/>
    <geom name="drive" type="cylinder" size="0.035 0.03" pos="0 0 -0.035"/>
    <body name="hub">
      <joint name="hub" type="hinge" axis="0 0 1"/>
      <geom name="hub" type="cylinder" size="0.02 0.008" rgba="0.6 0.6 0.65 1"/>
    </body>
  </worldbody>
</mujoco>
