<!-- Test model: a torso on two legs of hinges whose tendons have limits: a fixed hamstring on each leg (hip and
     knee, as in MuJoCo's humanoid), one fixed tendon across the two hips (joints in different branches), and a
     spatial tendon from the torso down the right shin and, after a pulley, from the torso to the left shin; springs
     (one with a dead band), dampers and friction loss on some; with self-collision between the legs and contacts
     with the floor. -->
<mujoco model="tendon">
  <compiler angle="degree"/>
  <option timestep="0.004"/>
  <default>
    <joint type="hinge" damping="0.5" armature="0.01" limited="true"/>
    <geom type="capsule" contype="1" conaffinity="1" condim="3"/>
  </default>
  <worldbody>
    <geom name="floor" type="plane" size="0 0 1"/>
    <body name="torso" pos="0 0 0.95">
      <freejoint/>
      <geom fromto="0 -0.1 0 0 0.1 0" size="0.08"/>
      <site name="front" pos="0.08 0 0"/>
      <body name="thigh_r" pos="0 -0.08 -0.08">
        <joint name="hip_r" axis="0 1 0" range="-120 30"/>
        <joint name="hipx_r" axis="1 0 0" range="-30 30"/>
        <geom fromto="0 0 0 0 0.02 -0.38" size="0.05"/>
        <body name="shin_r" pos="0 0.02 -0.42">
          <joint name="knee_r" axis="0 -1 0" range="-150 0"/>
          <geom fromto="0 0 0 0 0 -0.36" size="0.04"/>
          <site name="shin_r_top" pos="0.04 0 -0.05"/>
          <site name="shin_r_low" pos="0.04 0 -0.3"/>
        </body>
      </body>
      <body name="thigh_l" pos="0 0.08 -0.08">
        <joint name="hip_l" axis="0 1 0" range="-120 30"/>
        <joint name="hipx_l" axis="1 0 0" range="-30 30"/>
        <geom fromto="0 0 0 0 -0.02 -0.38" size="0.05"/>
        <body name="shin_l" pos="0 -0.02 -0.42">
          <joint name="knee_l" axis="0 -1 0" range="-150 0"/>
          <geom fromto="0 0 0 0 0 -0.36" size="0.04"/>
          <site name="shin_l_top" pos="0.04 0 -0.05"/>
        </body>
      </body>
    </body>
  </worldbody>
  <tendon>
    <fixed name="hamstring_r" limited="true" range="-0.4 1.5" margin="0.01" stiffness="20" springlength="0.1 0.3" damping="0.5">
      <joint joint="hip_r" coef="0.6"/><joint joint="knee_r" coef="-0.4"/></fixed>
    <fixed name="hamstring_l" limited="true" range="-0.4 1.5" solreflimit="0.03 1" solimplimit="0.8 0.95 0.002">
      <joint joint="hip_l" coef="0.6"/><joint joint="knee_l" coef="-0.4"/></fixed>
    <fixed name="hips" limited="true" range="-0.5 0.5">
      <joint joint="hip_r" coef="1"/><joint joint="hip_l" coef="-1"/></fixed>
    <spatial name="strap" limited="true" range="0.5 1.05" frictionloss="0.5" stiffness="30" springlength="0.9">
      <site site="front"/><site site="shin_r_top"/><site site="shin_r_low"/>
      <pulley divisor="2"/><site site="front"/><site site="shin_l_top"/></spatial>
    <fixed name="free_hips" stiffness="5" damping="0.3" frictionloss="0.2"><joint joint="hipx_r" coef="1"/><joint joint="hipx_l" coef="1"/></fixed>
  </tendon>
</mujoco>
