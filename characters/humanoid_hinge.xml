<!-- wmimic's second character: the humanoid's skeleton (same bodies, sizes and masses as characters/humanoid.xml)
  built the way most MJCF humanoids are, so that it exercises wmimic on a character without wmimic-specific data:

  - Joints are hinges only: each of the humanoid's ball joints is three hinges about the body's x, y and z axes
    (in that order), with per-axis ranges; elbows and knees are single hinges as before. 28 degrees of freedom
    besides the root's free joint.
  - Armature 0.01 kg m^2 on every hinge: three hinges at one point lose a degree of freedom where the middle one
    turns the first and last axes into line (gimbal lock), and the armature keeps the mass matrix well conditioned
    there; the humanoid's ball joints have no such configuration and no armature.
  - PD control comes from MuJoCo position actuators, one per hinge: kp is DeepMimic's gain of the body (as in
    characters/humanoid.xml), the target range is the joint's range and the force limit is the humanoid's torque
    limit. The derivative gain is the joints' damping (DeepMimic's kd), which the Euler integrator treats
    implicitly; an actuator kv would be explicit, and unstable at this timestep.
  - The body geoms collide with each other as well as with the floor (contype and conaffinity 1; MuJoCo leaves out
    parent-child pairs). Feet are two capsules each (chosen when wmimic had no capsule-box or box-box collider; it
    has both now, and the feet stay as they were trained).
  - No body user data: the gains come from the actuators, and wmimic takes the fall set (every body but those that
    touch the floor in the default pose: the feet), the end effectors (leaf bodies) and the pose weights (1 per
    body with a joint) from the model itself.

  Clips for it: `wmimic export-bvh` writes any clip of the humanoid as BVH, and `wmimic retarget --model
  characters/humanoid_hinge.xml --map humanoid_hinge` maps it onto this character; motions/hinge_walk.npz is the
  shipped walk retargeted this way.
-->
<mujoco model="humanoid_hinge">
  <compiler angle="radian" inertiafromgeom="true"/>
  <option timestep="0.0016666666666666668"/>

  <default>
    <joint type="hinge" limited="true" armature="0.01"/>
    <geom contype="1" conaffinity="1" condim="3" friction="0.9 0.005 0.0001"/>
    <position ctrllimited="true" forcelimited="true"/>
  </default>

  <worldbody>
    <geom name="floor" type="plane" size="0 0 1" contype="1" conaffinity="1"/>
    <body name="root" pos="0 0 0.88142">
      <freejoint name="root"/>
      <geom name="root" type="sphere" size="0.09" pos="0 0 0.07" mass="6"/>
      <body name="chest" pos="0 0 0.236151">
        <joint name="chest_x" axis="1 0 0" range="-1.2 1.2" damping="100"/>
        <joint name="chest_y" axis="0 1 0" range="-1.2 1.2" damping="100"/>
        <joint name="chest_z" axis="0 0 1" range="-1.2 1.2" damping="100"/>
        <geom name="chest" type="sphere" size="0.11" pos="0 0 0.12" mass="14"/>
        <body name="neck" pos="0 0 0.223894">
          <joint name="neck_x" axis="1 0 0" range="-1 1" damping="10"/>
          <joint name="neck_y" axis="0 1 0" range="-1 1" damping="10"/>
          <joint name="neck_z" axis="0 0 1" range="-1 1" damping="10"/>
          <geom name="neck" type="sphere" size="0.1025" pos="0 0 0.175" mass="2"/>
        </body>
        <body name="right_shoulder" pos="-0.02405 -0.18311 0.2435">
          <joint name="right_shoulder_x" axis="1 0 0" range="-3.14 1" damping="40"/>
          <joint name="right_shoulder_y" axis="0 1 0" range="-3.14 3.14" damping="40"/>
          <joint name="right_shoulder_z" axis="0 0 1" range="-1.6 1.6" damping="40"/>
          <geom name="right_shoulder" type="capsule" size="0.045 0.09" pos="0 0 -0.14" mass="1.5"/>
          <body name="right_elbow" pos="0 0 -0.274788">
            <joint name="right_elbow" axis="0 -1 0" range="0 3.14" damping="30"/>
            <geom name="right_elbow" type="capsule" size="0.04 0.0675" pos="0 0 -0.12" mass="1"/>
            <body name="right_wrist" pos="0 0 -0.258947">
              <geom name="right_wrist" type="sphere" size="0.04" mass="0.5"/>
            </body>
          </body>
        </body>
        <body name="left_shoulder" pos="-0.02405 0.18311 0.2435">
          <joint name="left_shoulder_x" axis="1 0 0" range="-1 3.14" damping="40"/>
          <joint name="left_shoulder_y" axis="0 1 0" range="-3.14 3.14" damping="40"/>
          <joint name="left_shoulder_z" axis="0 0 1" range="-1.6 1.6" damping="40"/>
          <geom name="left_shoulder" type="capsule" size="0.045 0.09" pos="0 0 -0.14" mass="1.5"/>
          <body name="left_elbow" pos="0 0 -0.274788">
            <joint name="left_elbow" axis="0 -1 0" range="0 3.14" damping="30"/>
            <geom name="left_elbow" type="capsule" size="0.04 0.0675" pos="0 0 -0.12" mass="1"/>
            <body name="left_wrist" pos="0 0 -0.258947">
              <geom name="left_wrist" type="sphere" size="0.04" mass="0.5"/>
            </body>
          </body>
        </body>
      </body>
      <body name="right_hip" pos="0 -0.084887 0">
        <joint name="right_hip_x" axis="1 0 0" range="-1.2 0.6" damping="50"/>
        <joint name="right_hip_y" axis="0 1 0" range="-2.57 1.2" damping="50"/>
        <joint name="right_hip_z" axis="0 0 1" range="-1 1" damping="50"/>
        <geom name="right_hip" type="capsule" size="0.055 0.15" pos="0 0 -0.21" mass="4.5"/>
        <body name="right_knee" pos="0 0 -0.421546">
          <joint name="right_knee" axis="0 -1 0" range="-3.14 0" damping="50"/>
          <geom name="right_knee" type="capsule" size="0.05 0.155" pos="0 0 -0.2" mass="3"/>
          <body name="right_ankle" pos="0 0 -0.40987">
            <joint name="right_ankle_x" axis="1 0 0" range="-0.8 0.8" damping="40"/>
            <joint name="right_ankle_y" axis="0 1 0" range="-1.2 1.2" damping="40"/>
            <joint name="right_ankle_z" axis="0 0 1" range="-0.6 0.6" damping="40"/>
            <geom name="right_ankle_in" type="capsule" fromto="-0.03 0.022 -0.0225 0.12 0.022 -0.0225" size="0.0275" mass="0.5"/>
            <geom name="right_ankle_out" type="capsule" fromto="-0.03 -0.022 -0.0225 0.12 -0.022 -0.0225" size="0.0275" mass="0.5"/>
          </body>
        </body>
      </body>
      <body name="left_hip" pos="0 0.084887 0">
        <joint name="left_hip_x" axis="1 0 0" range="-0.6 1.2" damping="50"/>
        <joint name="left_hip_y" axis="0 1 0" range="-2.57 1.2" damping="50"/>
        <joint name="left_hip_z" axis="0 0 1" range="-1 1" damping="50"/>
        <geom name="left_hip" type="capsule" size="0.055 0.15" pos="0 0 -0.21" mass="4.5"/>
        <body name="left_knee" pos="0 0 -0.421546">
          <joint name="left_knee" axis="0 -1 0" range="-3.14 0" damping="50"/>
          <geom name="left_knee" type="capsule" size="0.05 0.155" pos="0 0 -0.2" mass="3"/>
          <body name="left_ankle" pos="0 0 -0.40987">
            <joint name="left_ankle_x" axis="1 0 0" range="-0.8 0.8" damping="40"/>
            <joint name="left_ankle_y" axis="0 1 0" range="-1.2 1.2" damping="40"/>
            <joint name="left_ankle_z" axis="0 0 1" range="-0.6 0.6" damping="40"/>
            <geom name="left_ankle_in" type="capsule" fromto="-0.03 0.022 -0.0225 0.12 0.022 -0.0225" size="0.0275" mass="0.5"/>
            <geom name="left_ankle_out" type="capsule" fromto="-0.03 -0.022 -0.0225 0.12 -0.022 -0.0225" size="0.0275" mass="0.5"/>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <actuator>
    <position name="chest_x" joint="chest_x" kp="1000" ctrlrange="-1.2 1.2" forcerange="-200 200"/>
    <position name="chest_y" joint="chest_y" kp="1000" ctrlrange="-1.2 1.2" forcerange="-200 200"/>
    <position name="chest_z" joint="chest_z" kp="1000" ctrlrange="-1.2 1.2" forcerange="-200 200"/>
    <position name="neck_x" joint="neck_x" kp="100" ctrlrange="-1 1" forcerange="-50 50"/>
    <position name="neck_y" joint="neck_y" kp="100" ctrlrange="-1 1" forcerange="-50 50"/>
    <position name="neck_z" joint="neck_z" kp="100" ctrlrange="-1 1" forcerange="-50 50"/>
    <position name="right_shoulder_x" joint="right_shoulder_x" kp="400" ctrlrange="-3.14 1" forcerange="-100 100"/>
    <position name="right_shoulder_y" joint="right_shoulder_y" kp="400" ctrlrange="-3.14 3.14" forcerange="-100 100"/>
    <position name="right_shoulder_z" joint="right_shoulder_z" kp="400" ctrlrange="-1.6 1.6" forcerange="-100 100"/>
    <position name="right_elbow" joint="right_elbow" kp="300" ctrlrange="0 3.14" forcerange="-60 60"/>
    <position name="left_shoulder_x" joint="left_shoulder_x" kp="400" ctrlrange="-1 3.14" forcerange="-100 100"/>
    <position name="left_shoulder_y" joint="left_shoulder_y" kp="400" ctrlrange="-3.14 3.14" forcerange="-100 100"/>
    <position name="left_shoulder_z" joint="left_shoulder_z" kp="400" ctrlrange="-1.6 1.6" forcerange="-100 100"/>
    <position name="left_elbow" joint="left_elbow" kp="300" ctrlrange="0 3.14" forcerange="-60 60"/>
    <position name="right_hip_x" joint="right_hip_x" kp="500" ctrlrange="-1.2 0.6" forcerange="-200 200"/>
    <position name="right_hip_y" joint="right_hip_y" kp="500" ctrlrange="-2.57 1.2" forcerange="-200 200"/>
    <position name="right_hip_z" joint="right_hip_z" kp="500" ctrlrange="-1 1" forcerange="-200 200"/>
    <position name="right_knee" joint="right_knee" kp="500" ctrlrange="-3.14 0" forcerange="-150 150"/>
    <position name="right_ankle_x" joint="right_ankle_x" kp="400" ctrlrange="-0.8 0.8" forcerange="-90 90"/>
    <position name="right_ankle_y" joint="right_ankle_y" kp="400" ctrlrange="-1.2 1.2" forcerange="-90 90"/>
    <position name="right_ankle_z" joint="right_ankle_z" kp="400" ctrlrange="-0.6 0.6" forcerange="-90 90"/>
    <position name="left_hip_x" joint="left_hip_x" kp="500" ctrlrange="-0.6 1.2" forcerange="-200 200"/>
    <position name="left_hip_y" joint="left_hip_y" kp="500" ctrlrange="-2.57 1.2" forcerange="-200 200"/>
    <position name="left_hip_z" joint="left_hip_z" kp="500" ctrlrange="-1 1" forcerange="-200 200"/>
    <position name="left_knee" joint="left_knee" kp="500" ctrlrange="-3.14 0" forcerange="-150 150"/>
    <position name="left_ankle_x" joint="left_ankle_x" kp="400" ctrlrange="-0.8 0.8" forcerange="-90 90"/>
    <position name="left_ankle_y" joint="left_ankle_y" kp="400" ctrlrange="-1.2 1.2" forcerange="-90 90"/>
    <position name="left_ankle_z" joint="left_ankle_z" kp="400" ctrlrange="-0.6 0.6" forcerange="-90 90"/>
  </actuator>
</mujoco>
