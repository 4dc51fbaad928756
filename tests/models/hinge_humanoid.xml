<!-- Test model: a humanoid built from hinge joints only. The pelvis hangs from the world on three hinges (several
     joints in one body), limbs have two or three hinges with offsets, springs, damping and armature; knees,
     elbows and neck have ranges; feet and hands reach the floor. -->
<mujoco model="hinge_humanoid">
  <compiler angle="radian"/>
  <option timestep="0.002"/>
  <default>
    <joint type="hinge" damping="0.5" armature="0.01"/>
    <geom contype="1" conaffinity="0" density="800"/>
  </default>
  <worldbody>
    <geom name="floor" type="plane" size="0 0 1" contype="1" conaffinity="1"/>
    <body name="pelvis" pos="0 0 0.8" euler="0.1 0 0.2">
      <joint name="pelvis_x" axis="1 0 0"/>
      <joint name="pelvis_y" axis="0 1 0" pos="0 0 0.05"/>
      <joint name="pelvis_z" axis="0 0 1" stiffness="20" springref="0.3"/>
      <geom type="capsule" fromto="0 -0.1 0 0 0.1 0" size="0.08"/>
      <body name="torso" pos="0 0 0.1">
        <joint name="abdomen_y" axis="0 1 0" ref="0.2"/>
        <joint name="abdomen_z" axis="0 0 1" pos="0 0 0.02"/>
        <geom type="box" size="0.1 0.15 0.2" pos="0 0 0.2" euler="0 0.1 0"/>
        <body name="head" pos="0 0 0.45">
          <joint name="neck" axis="0 1 0" range="-0.5 0.5"/>
          <geom type="sphere" size="0.1" pos="0 0 0.1"/>
        </body>
        <body name="r_arm" pos="0 -0.2 0.35" euler="0.3 0 0">
          <joint name="r_shoulder1" axis="1 0 0"/>
          <joint name="r_shoulder2" axis="0 1 1"/>
          <geom type="capsule" fromto="0 0 0 0 -0.05 -0.25" size="0.04"/>
          <body name="r_forearm" pos="0 -0.05 -0.27">
            <joint name="r_elbow" axis="0 1 0" stiffness="5" range="-1.5 0.2"/>
            <geom type="capsule" fromto="0 0 0 0.2 0 -0.1" size="0.035"/>
          </body>
        </body>
        <body name="l_arm" pos="0 0.2 0.35" euler="-0.3 0 0">
          <joint name="l_shoulder1" axis="1 0 0"/>
          <joint name="l_shoulder2" axis="0 1 -1"/>
          <geom type="capsule" fromto="0 0 0 0 0.05 -0.25" size="0.04"/>
          <body name="l_forearm" pos="0 0.05 -0.27">
            <joint name="l_elbow" axis="0 1 0" range="-1.5 0.2"/>
            <geom type="capsule" fromto="0 0 0 0.2 0 -0.1" size="0.035"/>
          </body>
        </body>
      </body>
      <body name="r_thigh" pos="0 -0.1 -0.05">
        <joint name="r_hip1" axis="1 0 0"/>
        <joint name="r_hip2" axis="0 1 0"/>
        <joint name="r_hip3" axis="0 0 1"/>
        <geom type="capsule" fromto="0 0 0 0 0 -0.4" size="0.06"/>
        <body name="r_shin" pos="0 0 -0.42">
          <joint name="r_knee" axis="0 -1 0" ref="-0.1" range="-0.2 2"/>
          <geom type="capsule" fromto="0 0 0 0 0 -0.4" size="0.05"/>
          <body name="r_foot" pos="0 0 -0.45">
            <joint name="r_ankle" axis="0 1 0" pos="0 0 0.03"/>
            <geom type="box" size="0.1 0.04 0.02" pos="0.05 0 0"/>
          </body>
        </body>
      </body>
      <body name="l_thigh" pos="0 0.1 -0.05">
        <joint name="l_hip1" axis="1 0 0"/>
        <joint name="l_hip2" axis="0 1 0"/>
        <geom type="capsule" fromto="0 0 0 0 0 -0.4" size="0.06"/>
        <body name="l_shin" pos="0 0 -0.42">
          <joint name="l_knee" axis="0 -1 0" range="-0.2 2"/>
          <geom type="capsule" fromto="0 0 0 0 0 -0.4" size="0.05"/>
        </body>
      </body>
    </body>
  </worldbody>
</mujoco>
