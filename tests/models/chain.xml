<!-- Test model: a chain mixing slide, hinge and ball joints, rotated body frames, joint offsets and explicit
     non-diagonal inertias, with a second kinematic tree beside it. -->
<mujoco model="chain">
  <compiler angle="radian"/>
  <option timestep="0.002"/>
  <default>
    <geom contype="1" conaffinity="0"/>
  </default>
  <worldbody>
    <geom name="floor" type="plane" size="0 0 1" contype="1" conaffinity="1"/>
    <body name="carriage" pos="0 0 1.5" quat="0.9 0.1 0.3 0.2">
      <joint name="rail" type="slide" axis="1 0.2 0" damping="1" armature="0.05"/>
      <inertial pos="0.01 0.02 -0.03" mass="2" fullinertia="0.05 0.04 0.03 0.005 -0.002 0.001"/>
      <geom type="box" size="0.1 0.1 0.05" mass="0"/>
      <body name="link1" pos="0.1 0 -0.1" euler="0 0.4 0">
        <joint name="swing" type="hinge" axis="0 1 0" pos="0 0 0.05" damping="0.2" stiffness="3" springref="0.1"/>
        <geom type="capsule" fromto="0 0 0 0 0 -0.3" size="0.03"/>
        <body name="link2" pos="0 0 -0.32" quat="0.8 0 0.6 0">
          <joint name="ball1" type="ball" pos="0 0 0.02" damping="0.1" armature="0.02"/>
          <inertial pos="0 0.01 -0.1" mass="0.7" fullinertia="0.01 0.012 0.004 0.001 0.0005 -0.0008"/>
          <geom type="capsule" fromto="0 0 0 0 0.05 -0.25" size="0.025" mass="0"/>
          <body name="link3" pos="0 0.05 -0.27">
            <joint name="telescope" type="slide" axis="0 0 1" stiffness="10"/>
            <joint name="twist" type="hinge" axis="0 0 1"/>
            <geom type="sphere" size="0.05" pos="0.02 0 -0.05"/>
            <body name="link4" pos="0 0 -0.1">
              <joint name="ball2" type="ball"/>
              <geom type="box" size="0.03 0.05 0.08" pos="0 0 -0.08" euler="0.2 0.3 0.1"/>
            </body>
          </body>
        </body>
      </body>
    </body>
    <body name="pendulum" pos="0.5 0.5 1">
      <joint name="pivot" type="ball"/>
      <geom type="capsule" fromto="0 0 0 0.1 0 -0.3" size="0.04"/>
      <body name="bob" pos="0.1 0 -0.32">
        <joint name="bob_hinge" type="hinge" axis="1 1 0"/>
        <geom type="sphere" size="0.06"/>
      </body>
    </body>
  </worldbody>
</mujoco>
