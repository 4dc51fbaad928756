<!-- Test model: a free-floating body with a non-diagonal inertia and a ball-jointed appendage. -->
<mujoco model="floating">
  <compiler angle="radian"/>
  <option timestep="0.002"/>
  <default>
    <geom contype="1" conaffinity="0"/>
  </default>
  <worldbody>
    <geom name="floor" type="plane" size="0 0 1" contype="1" conaffinity="1"/>
    <body name="hull" pos="0 0 1" quat="0.7 0.1 0.7 0.1">
      <freejoint name="hull"/>
      <inertial pos="0.05 -0.02 0.01" mass="3" fullinertia="0.2 0.1 0.15 0.02 -0.01 0.03"/>
      <geom type="box" size="0.2 0.1 0.05" mass="0"/>
      <body name="arm" pos="0.2 0 0" euler="0.3 0 0.5">
        <joint name="arm" type="ball" pos="0.02 0 0"/>
        <geom type="capsule" fromto="0 0 0 0.3 0 0" size="0.03"/>
      </body>
    </body>
  </worldbody>
</mujoco>
