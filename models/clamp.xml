<mujoco model="cantilever clamp">
  <!-- Rigid parts of a clamped cantilever test stand (seed 003: a thin-walled tube clamped
       over 1 m of its 2 m length): a fixed clamp block. Mount "clamp": the link's root is
       fixed at the clamp's face, the free length running along +x. Geometry is only drawn. -->
  <default>
    <geom contype="0" conaffinity="0" mass="0" group="2" rgba="0.35 0.37 0.4 1"/>
  </default>
  <worldbody>
    <body name="clamp">
      <geom name="jaws" type="box" size="0.05 0.04 0.04" pos="-0.05 0 0"/>
      <geom name="bench" type="box" size="0.5 0.08 0.02" pos="-0.5 0 -0.06"/>
    </body>
  </worldbody>
</mujoco>
