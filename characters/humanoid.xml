<!--
  wmimic humanoid: the DeepMimic humanoid3d character as MJCF.

  Authored from the numbers of DeepMimic's humanoid3d character file (segment offsets, shapes, masses, joint
  types and limits, torque limits, end effectors, DiffWeight) and its PD controller file (gains).

  Axes. DeepMimic is y-up with the character facing +x and its right side at +z. wmimic is z-up (MuJoCo's
  convention) with the character facing +x and its left side at +y. A DeepMimic vector (x, y, z) maps to
  (x, -z, y): a rotation of +90 degrees about x, the quaternion r = (cos 45, sin 45, 0, 0). A DeepMimic
  quaternion q maps to r q r^-1, i.e. (w, x, y, z) -> (w, x, -z, y). Motion files are converted with the same
  mapping (wmimic/motion.py).

  Shapes. DeepMimic's sphere Param0 is a diameter; capsule Param0 is the diameter and Param1 the length of the
  cylinder between the cap centres (MuJoCo size = radius, half-length); box Params are full side lengths
  (MuJoCo size = half sides). Inertia comes from the geoms with DeepMimic's masses (45 kg in all).

  Joints. Spherical joints are `ball`, revolute ones `hinge` about DeepMimic's joint z axis, i.e. wmimic's -y.
  A ball joint's range is a cone on its rotation angle in MuJoCo, whereas DeepMimic lists three per-axis
  limits: the cone's angle is the largest magnitude of the three. Wrists are welded bodies (no joint).

  Character data. Each body's `user` holds five numbers, read by wmimic.character:
    kp [N m/rad], kd [N m s/rad], diff_weight (DeepMimic's DiffWeight), end_effector (0/1),
    fall_contact (0/1: the body's ground contact ends an episode as a fall; DeepMimic's humanoid3d training
    arguments, fall_contact_bodies, list every body but the feet, which is what is set here, whereas the
    character file's own EnableFallContact flags only root, chest and neck). A clip may name its own set
    (wmimic/motion.py, Termination).
  PD control. kp is applied by wmimic's PD kernel through the motors (wmimic/control.py); kd is also each joint's
  `damping`, so that the Euler integrator of wmimic and of MuJoCo treats it implicitly (stable at 600 Hz).
  Torque limits are the actuators' forceranges: one motor per hinge and three per ball joint (gear along the
  joint's local x, y and z axes), 28 actuators in all.

  Collision. Body geoms collide with the floor only (contype 1, conaffinity 0), as DeepMimic's character does
  not collide with itself.
-->
<mujoco model="humanoid">
  <compiler angle="radian" inertiafromgeom="true"/>
  <option timestep="0.0016666666666666668"/>
  <size nuser_body="5"/>

  <default>
    <joint limited="true" damping="0" armature="0"/>
    <geom contype="1" conaffinity="0" condim="3" friction="0.9 0.005 0.0001"/>
    <motor ctrllimited="true" forcelimited="true"/>
  </default>

  <worldbody>
    <geom name="floor" type="plane" size="0 0 1" contype="1" conaffinity="1"/>
    <body name="root" pos="0 0 0.88142" user="0 0 1 0 1">
      <freejoint name="root"/>
      <geom name="root" type="sphere" size="0.09" pos="0 0 0.07" mass="6"/>
      <body name="chest" pos="0 0 0.236151" user="1000 100 0.5 0 1">
        <joint damping="100" name="chest" type="ball" range="0 1.2"/>
        <geom name="chest" type="sphere" size="0.11" pos="0 0 0.12" mass="14"/>
        <body name="neck" pos="0 0 0.223894" user="100 10 0.3 0 1">
          <joint damping="10" name="neck" type="ball" range="0 1"/>
          <geom name="neck" type="sphere" size="0.1025" pos="0 0 0.175" mass="2"/>
        </body>
        <body name="right_shoulder" pos="-0.02405 -0.18311 0.2435" user="400 40 0.3 0 1">
          <joint damping="40" name="right_shoulder" type="ball" range="0 3.14"/>
          <geom name="right_shoulder" type="capsule" size="0.045 0.09" pos="0 0 -0.14" mass="1.5"/>
          <body name="right_elbow" pos="0 0 -0.274788" user="300 30 0.2 0 1">
            <joint damping="30" name="right_elbow" type="hinge" axis="0 -1 0" range="0 3.14"/>
            <geom name="right_elbow" type="capsule" size="0.04 0.0675" pos="0 0 -0.12" mass="1"/>
            <body name="right_wrist" pos="0 0 -0.258947" user="0 0 0 1 1">
              <geom name="right_wrist" type="sphere" size="0.04" mass="0.5"/>
            </body>
          </body>
        </body>
        <body name="left_shoulder" pos="-0.02405 0.18311 0.2435" user="400 40 0.3 0 1">
          <joint damping="40" name="left_shoulder" type="ball" range="0 3.14"/>
          <geom name="left_shoulder" type="capsule" size="0.045 0.09" pos="0 0 -0.14" mass="1.5"/>
          <body name="left_elbow" pos="0 0 -0.274788" user="300 30 0.2 0 1">
            <joint damping="30" name="left_elbow" type="hinge" axis="0 -1 0" range="0 3.14"/>
            <geom name="left_elbow" type="capsule" size="0.04 0.0675" pos="0 0 -0.12" mass="1"/>
            <body name="left_wrist" pos="0 0 -0.258947" user="0 0 0 1 1">
              <geom name="left_wrist" type="sphere" size="0.04" mass="0.5"/>
            </body>
          </body>
        </body>
      </body>
      <body name="right_hip" pos="0 -0.084887 0" user="500 50 0.5 0 1">
        <joint damping="50" name="right_hip" type="ball" range="0 2.57"/>
        <geom name="right_hip" type="capsule" size="0.055 0.15" pos="0 0 -0.21" mass="4.5"/>
        <body name="right_knee" pos="0 0 -0.421546" user="500 50 0.3 0 1">
          <joint damping="50" name="right_knee" type="hinge" axis="0 -1 0" range="-3.14 0"/>
          <geom name="right_knee" type="capsule" size="0.05 0.155" pos="0 0 -0.2" mass="3"/>
          <body name="right_ankle" pos="0 0 -0.40987" user="400 40 0.2 1 0">
            <joint damping="40" name="right_ankle" type="ball" range="0 1.57"/>
            <geom name="right_ankle" type="box" size="0.0885 0.045 0.0275" pos="0.045 0 -0.0225" mass="1"/>
          </body>
        </body>
      </body>
      <body name="left_hip" pos="0 0.084887 0" user="500 50 0.5 0 1">
        <joint damping="50" name="left_hip" type="ball" range="0 2.57"/>
        <geom name="left_hip" type="capsule" size="0.055 0.15" pos="0 0 -0.21" mass="4.5"/>
        <body name="left_knee" pos="0 0 -0.421546" user="500 50 0.3 0 1">
          <joint damping="50" name="left_knee" type="hinge" axis="0 -1 0" range="-3.14 0"/>
          <geom name="left_knee" type="capsule" size="0.05 0.155" pos="0 0 -0.2" mass="3"/>
          <body name="left_ankle" pos="0 0 -0.40987" user="400 40 0.2 1 0">
            <joint damping="40" name="left_ankle" type="ball" range="0 1.57"/>
            <geom name="left_ankle" type="box" size="0.0885 0.045 0.0275" pos="0.045 0 -0.0225" mass="1"/>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <actuator>
    <motor name="chest_x" joint="chest" gear="1 0 0" ctrlrange="-200 200" forcerange="-200 200"/>
    <motor name="chest_y" joint="chest" gear="0 1 0" ctrlrange="-200 200" forcerange="-200 200"/>
    <motor name="chest_z" joint="chest" gear="0 0 1" ctrlrange="-200 200" forcerange="-200 200"/>
    <motor name="neck_x" joint="neck" gear="1 0 0" ctrlrange="-50 50" forcerange="-50 50"/>
    <motor name="neck_y" joint="neck" gear="0 1 0" ctrlrange="-50 50" forcerange="-50 50"/>
    <motor name="neck_z" joint="neck" gear="0 0 1" ctrlrange="-50 50" forcerange="-50 50"/>
    <motor name="right_shoulder_x" joint="right_shoulder" gear="1 0 0" ctrlrange="-100 100" forcerange="-100 100"/>
    <motor name="right_shoulder_y" joint="right_shoulder" gear="0 1 0" ctrlrange="-100 100" forcerange="-100 100"/>
    <motor name="right_shoulder_z" joint="right_shoulder" gear="0 0 1" ctrlrange="-100 100" forcerange="-100 100"/>
    <motor name="right_elbow" joint="right_elbow" ctrlrange="-60 60" forcerange="-60 60"/>
    <motor name="left_shoulder_x" joint="left_shoulder" gear="1 0 0" ctrlrange="-100 100" forcerange="-100 100"/>
    <motor name="left_shoulder_y" joint="left_shoulder" gear="0 1 0" ctrlrange="-100 100" forcerange="-100 100"/>
    <motor name="left_shoulder_z" joint="left_shoulder" gear="0 0 1" ctrlrange="-100 100" forcerange="-100 100"/>
    <motor name="left_elbow" joint="left_elbow" ctrlrange="-60 60" forcerange="-60 60"/>
    <motor name="right_hip_x" joint="right_hip" gear="1 0 0" ctrlrange="-200 200" forcerange="-200 200"/>
    <motor name="right_hip_y" joint="right_hip" gear="0 1 0" ctrlrange="-200 200" forcerange="-200 200"/>
    <motor name="right_hip_z" joint="right_hip" gear="0 0 1" ctrlrange="-200 200" forcerange="-200 200"/>
    <motor name="right_knee" joint="right_knee" ctrlrange="-150 150" forcerange="-150 150"/>
    <motor name="right_ankle_x" joint="right_ankle" gear="1 0 0" ctrlrange="-90 90" forcerange="-90 90"/>
    <motor name="right_ankle_y" joint="right_ankle" gear="0 1 0" ctrlrange="-90 90" forcerange="-90 90"/>
    <motor name="right_ankle_z" joint="right_ankle" gear="0 0 1" ctrlrange="-90 90" forcerange="-90 90"/>
    <motor name="left_hip_x" joint="left_hip" gear="1 0 0" ctrlrange="-200 200" forcerange="-200 200"/>
    <motor name="left_hip_y" joint="left_hip" gear="0 1 0" ctrlrange="-200 200" forcerange="-200 200"/>
    <motor name="left_hip_z" joint="left_hip" gear="0 0 1" ctrlrange="-200 200" forcerange="-200 200"/>
    <motor name="left_knee" joint="left_knee" ctrlrange="-150 150" forcerange="-150 150"/>
    <motor name="left_ankle_x" joint="left_ankle" gear="1 0 0" ctrlrange="-90 90" forcerange="-90 90"/>
    <motor name="left_ankle_y" joint="left_ankle" gear="0 1 0" ctrlrange="-90 90" forcerange="-90 90"/>
    <motor name="left_ankle_z" joint="left_ankle" gear="0 0 1" ctrlrange="-90 90" forcerange="-90 90"/>
  </actuator>
</mujoco>
