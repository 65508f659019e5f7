<mujoco model="3-PRR parallel manipulator">
  <!-- Rigid parts of a planar 3-PRR parallel robot (seed 000): three linear guides on the
       base, 120 deg apart; on each a slider (prismatic joint "slider<i>", measured from the
       home pose) carries a revolute rotor "revolute<i>", the mount of flexible intermediate
       link i, whose tip is pinned (a connect constraint: the passive revolute) to the moving
       platform (joints "platform_x", "platform_y", "platform_rz"). Poses, masses and the guide
       geometry come from the [arm] table and the links' lengths (flexlink.arms.prr); geometry
       here is only drawn. -->
  <default>
    <geom contype="0" conaffinity="0" mass="0" group="2" rgba="0.35 0.37 0.4 1"/>
  </default>
  <worldbody>
    <geom name="base" type="cylinder" size="0.32 0.01" pos="0 0 -0.06"/>
    <geom name="guide1" type="box" size="0.25 0.012 0.01"/>
    <geom name="guide2" type="box" size="0.25 0.012 0.01"/>
    <geom name="guide3" type="box" size="0.25 0.012 0.01"/>
    <body name="slider1">
      <joint name="slider1" type="slide" axis="1 0 0"/>
      <geom name="carriage1" type="box" size="0.03 0.025 0.012" pos="0 0 -0.02" rgba="0.2 0.3 0.6 1"/>
      <body name="revolute1">
        <joint name="revolute1" type="hinge" axis="0 0 1"/>
        <geom name="clamp1" type="cylinder" size="0.012 0.015" rgba="0.6 0.6 0.65 1"/>
      </body>
    </body>
    <body name="slider2">
      <joint name="slider2" type="slide" axis="1 0 0"/>
      <geom name="carriage2" type="box" size="0.03 0.025 0.012" pos="0 0 -0.02" rgba="0.2 0.3 0.6 1"/>
      <body name="revolute2">
        <joint name="revolute2" type="hinge" axis="0 0 1"/>
        <geom name="clamp2" type="cylinder" size="0.012 0.015" rgba="0.6 0.6 0.65 1"/>
      </body>
    </body>
    <body name="slider3">
      <joint name="slider3" type="slide" axis="1 0 0"/>
      <geom name="carriage3" type="box" size="0.03 0.025 0.012" pos="0 0 -0.02" rgba="0.2 0.3 0.6 1"/>
      <body name="revolute3">
        <joint name="revolute3" type="hinge" axis="0 0 1"/>
        <geom name="clamp3" type="cylinder" size="0.012 0.015" rgba="0.6 0.6 0.65 1"/>
      </body>
    </body>
    <body name="platform">
      <joint name="platform_x" type="slide" axis="1 0 0"/>
      <joint name="platform_y" type="slide" axis="0 1 0"/>
      <joint name="platform_rz" type="hinge" axis="0 0 1"/>
      <geom name="platform" type="cylinder" size="0.06 0.006" rgba="0.6 0.45 0.3 1"/>
    </body>
  </worldbody>
</mujoco>
