<!-- Test model: spheres and capsules that collide with each other and with the floor (every pair of
     wmimic's sphere and capsule colliders, and the plane ones), each body free. -->
<mujoco model="pile">
  <compiler angle="radian"/>
  <option timestep="0.002"/>
  <worldbody>
    <geom name="floor" type="plane" size="0 0 1"/>
    <body name="ball1" pos="0 0 0.2"><freejoint/><geom type="sphere" size="0.08"/></body>
    <body name="ball2" pos="0.1 0.05 0.35"><freejoint/><geom type="sphere" size="0.06" friction="0.5 0.005 0.0001"/></body>
    <body name="ball3" pos="-0.1 0.02 0.3"><freejoint/><geom type="sphere" size="0.07"/></body>
    <body name="rod1" pos="0.05 -0.05 0.45" euler="0.4 1.2 0"><freejoint/><geom type="capsule" size="0.04 0.15"/></body>
    <body name="rod2" pos="-0.05 0.05 0.55" euler="1.1 0.2 0.5"><freejoint/><geom type="capsule" size="0.05 0.12"/></body>
    <body name="rod3" pos="0 0.1 0.65" euler="0 1.57 0.3"><freejoint/><geom type="capsule" size="0.03 0.18" condim="1"/></body>
  </worldbody>
</mujoco>
