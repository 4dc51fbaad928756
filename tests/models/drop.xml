<!-- Test model: a box, two capsules and a sphere, each on a free joint, above a plane; they collide with the plane
     only (contype 1, conaffinity 0 against the floor's 1 / 1). One capsule has its own friction and solref. -->
<mujoco model="drop">
  <option timestep="0.002"/>
  <default>
    <geom contype="1" conaffinity="0" density="500"/>
  </default>
  <worldbody>
    <geom name="floor" type="plane" size="0 0 1" contype="1" conaffinity="1"/>
    <body name="box" pos="0 0 0.3" euler="0.2 0.1 0">
      <freejoint/>
      <geom name="box" type="box" size="0.1 0.15 0.05"/>
    </body>
    <body name="capsule" pos="0.5 0 0.2" euler="0 1.2 0.3">
      <freejoint/>
      <geom name="capsule" type="capsule" size="0.04 0.15"/>
    </body>
    <body name="capsule2" pos="-0.5 0.3 0.25" euler="0.3 0 0">
      <freejoint/>
      <geom name="capsule2" type="capsule" size="0.05 0.1" friction="0.5 0.01 0.001" solref="0.01 0.8"
            solimp="0.8 0.9 0.002 0.4 3"/>
    </body>
    <body name="ball" pos="0 0.6 0.15">
      <freejoint/>
      <geom name="ball" type="sphere" size="0.07"/>
    </body>
  </worldbody>
</mujoco>
