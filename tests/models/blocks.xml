<!-- Test model: a pile of boxes with a capsule and spheres on and among them (box-box, capsule-box, sphere-box and
     sphere-sphere pairs, and the plane ones), all free, on the floor. -->
<mujoco model="blocks">
  <compiler angle="radian"/>
  <option timestep="0.002"/>
  <worldbody>
    <geom name="floor" type="plane" size="0 0 1"/>
    <body name="box1" pos="0 0 0.1" euler="0.1 0.2 0.3"><freejoint/>
      <geom type="box" size="0.12 0.08 0.06"/></body>
    <body name="box2" pos="0.05 0.03 0.22" euler="0.5 0.1 0.9"><freejoint/>
      <geom type="box" size="0.05 0.1 0.04"/></body>
    <body name="box3" pos="-0.06 -0.02 0.3" euler="0.2 0.3 0.1"><freejoint/>
      <geom type="box" size="0.09 0.06 0.03"/></body>
    <body name="rod" pos="0.02 -0.04 0.38" euler="0.3 1.4 0.2"><freejoint/>
      <geom type="capsule" size="0.03 0.12"/></body>
    <body name="ball1" pos="0.15 0.08 0.1"><freejoint/><geom type="sphere" size="0.07"/></body>
    <body name="ball2" pos="0.1 0.1 0.32"><freejoint/><geom type="sphere" size="0.05"/></body>
  </worldbody>
</mujoco>
