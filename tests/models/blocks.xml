<!-- Test model: spheres against boxes and each other (boxes do not collide with each other: contype 2,
     conaffinity 1), all on the floor. -->
<mujoco model="blocks">
  <compiler angle="radian"/>
  <option timestep="0.002"/>
  <default>
    <geom contype="1" conaffinity="3"/>
  </default>
  <worldbody>
    <geom name="floor" type="plane" size="0 0 1"/>
    <body name="box1" pos="0 0 0.1" euler="0.1 0.2 0.3"><freejoint/>
      <geom type="box" size="0.12 0.08 0.06" contype="2" conaffinity="1"/></body>
    <body name="box2" pos="0.15 0.1 0.25" euler="0.5 0.1 0.9"><freejoint/>
      <geom type="box" size="0.05 0.1 0.04" contype="2" conaffinity="1"/></body>
    <body name="ball1" pos="0.02 0.01 0.2"><freejoint/><geom type="sphere" size="0.07"/></body>
    <body name="ball2" pos="0.12 0.08 0.3"><freejoint/><geom type="sphere" size="0.05"/></body>
    <body name="ball3" pos="-0.08 -0.03 0.15"><freejoint/><geom type="sphere" size="0.04"/></body>
  </worldbody>
</mujoco>
