<!-- A tiny imported object for the tests: a cabinet with one hinged door and a knob (primitives
     only, so it needs no mesh files). Used by tests/test_envs.py for the Articulated-* ids. -->
<mujoco model="tiny_cabinet">
  <compiler angle="radian"/>
  <default><geom contype="1" conaffinity="1"/></default>
  <worldbody>
    <body name="frame" pos="0 0 0.2">
      <geom name="back" type="box" pos="-0.14 0 0" size="0.01 0.15 0.2"/>
      <geom name="left" type="box" pos="0 0.14 0" size="0.15 0.01 0.2"/>
      <geom name="right" type="box" pos="0 -0.14 0" size="0.15 0.01 0.2"/>
      <geom name="top" type="box" pos="0 0 0.19" size="0.15 0.15 0.01"/>
      <geom name="bottom" type="box" pos="0 0 -0.19" size="0.15 0.15 0.01"/>
      <body name="door" pos="0.16 0.15 0">
        <joint name="door_hinge" type="hinge" axis="0 0 1" range="0 1.6"/>
        <geom name="panel" type="box" pos="0 -0.15 0" size="0.01 0.15 0.2"/>
        <body name="knob" pos="0.03 -0.26 0">
          <geom name="knob" type="capsule" fromto="-0.02 0 -0.04 -0.02 0 0.04" size="0.01"/>
        </body>
      </body>
    </body>
  </worldbody>
</mujoco>
