<mujoco model="two-link planar LSM">
  <!-- Rigid parts of the Martin Marietta Large Space Manipulator (seed 002): the shoulder
       drive on the ground turns the rigid inner link (hinge "shoulder"); at its far end the
       elbow drive turns the rotor "elbow" (hinge "elbow"), the mount of the flexible outer
       link, whose root lies at the rotor offset a_h. Elbow and tip float on air pads over a
       flat table, so the arm moves in the horizontal plane and gravity does not act in it.
       Masses, lengths and angles come from the [arm] table; geometry here is only drawn. -->
  <default>
    <geom contype="0" conaffinity="0" mass="0" group="2" rgba="0.35 0.37 0.4 1"/>
  </default>
  <worldbody>
    <geom name="table" type="box" size="1.1 1.1 0.01" pos="0.7 0.4 -0.09"/>
    <geom name="shoulder_drive" type="cylinder" size="0.07 0.05" pos="0 0 -0.06"/>
    <body name="inner">
      <joint name="shoulder" type="hinge" axis="0 0 1"/>
      <geom name="inner" type="box" size="0.5 0.03 0.02" rgba="0.55 0.57 0.6 1"/>
      <body name="elbow">
        <joint name="elbow" type="hinge" axis="0 0 1"/>
        <geom name="elbow_drive" type="cylinder" size="0.06 0.04" pos="0 0 -0.05"/>
        <geom name="elbow_air_pad" type="cylinder" size="0.08 0.01" pos="0 0 -0.085"/>
      </body>
    </body>
  </worldbody>
</mujoco>
