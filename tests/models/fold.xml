<!-- Test model: a humanoid-like body of capsules and spheres whose limbs collide with each other and with the
     torso (self-collision; MuJoCo filters each parent-child pair), ball and hinge joints with limits, friction
     loss on the shoulders (ball) and knees (hinge). -->
<mujoco model="fold">
  <compiler angle="radian"/>
  <option timestep="0.002"/>
  <default>
    <joint damping="0.5" limited="true"/>
    <geom contype="1" conaffinity="1" condim="3"/>
  </default>
  <worldbody>
    <geom name="floor" type="plane" size="0 0 1"/>
    <body name="torso" pos="0 0 0.9">
      <freejoint/>
      <geom name="torso" type="capsule" fromto="0 0 -0.15 0 0 0.2" size="0.1"/>
      <geom name="head" type="sphere" pos="0 0 0.38" size="0.09"/>
      <body name="left_arm" pos="0 0.17 0.15">
        <joint name="left_shoulder" type="ball" range="0 2.5" frictionloss="0.6"/>
        <geom type="capsule" fromto="0 0 0 0 0 -0.25" size="0.04"/>
        <body name="left_forearm" pos="0 0 -0.27">
          <joint name="left_elbow" type="hinge" axis="0 1 0" range="-2.6 0"/>
          <geom type="capsule" fromto="0 0 0 0 0 -0.22" size="0.035"/>
          <geom type="sphere" pos="0 0 -0.26" size="0.045"/>
        </body>
      </body>
      <body name="right_arm" pos="0 -0.17 0.15">
        <joint name="right_shoulder" type="ball" range="0 2.5" frictionloss="0.3"/>
        <geom type="capsule" fromto="0 0 0 0 0 -0.25" size="0.04"/>
        <body name="right_forearm" pos="0 0 -0.27">
          <joint name="right_elbow" type="hinge" axis="0 1 0" range="-2.6 0"/>
          <geom type="capsule" fromto="0 0 0 0 0 -0.22" size="0.035"/>
          <geom type="sphere" pos="0 0 -0.26" size="0.045"/>
        </body>
      </body>
      <body name="left_thigh" pos="0 0.09 -0.25">
        <joint name="left_hip" type="ball" range="0 2"/>
        <geom type="capsule" fromto="0 0 0 0 0 -0.35" size="0.06"/>
        <body name="left_shin" pos="0 0 -0.4">
          <joint name="left_knee" type="hinge" axis="0 1 0" range="0 2.6" frictionloss="1.5"/>
          <geom type="capsule" fromto="0 0 0 0 0 -0.33" size="0.05"/>
          <geom type="sphere" pos="0.04 0 -0.4" size="0.05"/>
        </body>
      </body>
      <body name="right_thigh" pos="0 -0.09 -0.25">
        <joint name="right_hip" type="ball" range="0 2"/>
        <geom type="capsule" fromto="0 0 0 0 0 -0.35" size="0.06"/>
        <body name="right_shin" pos="0 0 -0.4">
          <joint name="right_knee" type="hinge" axis="0 1 0" range="0 2.6" frictionloss="0.4"/>
          <geom type="capsule" fromto="0 0 0 0 0 -0.33" size="0.05"/>
          <geom type="sphere" pos="0.04 0 -0.4" size="0.05"/>
        </body>
      </body>
    </body>
  </worldbody>
</mujoco>
