<!-- Test model: equality constraints. A chain of two links whose tip is connected back to the world (a closed
     loop), a free box welded to the tip of a free arm (weld with relpose and torquescale), a hinge coupled to another
     by a polynomial (joint), a hinge locked to its reference angle (joint, one joint), and one inactive connect. -->
<mujoco model="equality">
  <compiler angle="radian"/>
  <option timestep="0.002"/>
  <default>
    <joint damping="0.2"/>
    <geom contype="0" conaffinity="0"/>
  </default>
  <worldbody>
    <geom name="floor" type="plane" size="0 0 1" contype="1" conaffinity="1"/>
    <body name="link1" pos="0 0 1">
      <joint name="j1" type="hinge" axis="0 1 0"/>
      <geom type="capsule" fromto="0 0 0 0.3 0 0" size="0.03"/>
      <body name="link2" pos="0.3 0 0">
        <joint name="j2" type="hinge" axis="0 1 0"/>
        <geom type="capsule" fromto="0 0 0 0.3 0 -0.2" size="0.03"/>
      </body>
    </body>
    <body name="arm" pos="1 0 1">
      <freejoint/>
      <geom type="capsule" fromto="0 0 0 0.3 0 0" size="0.04"/>
      <body name="hand" pos="0.3 0 0">
        <joint name="wrist" type="ball"/>
        <geom type="sphere" size="0.05"/>
      </body>
    </body>
    <body name="box" pos="1.35 0.05 1.02" euler="0.2 0.1 0.3">
      <freejoint/>
      <geom type="box" size="0.06 0.05 0.04" contype="1" conaffinity="1"/>
    </body>
    <body name="pend1" pos="-1 0 1">
      <joint name="p1" type="hinge" axis="1 0 0"/>
      <geom type="capsule" fromto="0 0 0 0 0 -0.4" size="0.03"/>
    </body>
    <body name="pend2" pos="-1.5 0 1">
      <joint name="p2" type="hinge" axis="1 0 0" ref="0.1"/>
      <geom type="capsule" fromto="0 0 0 0 0 -0.4" size="0.03"/>
      <body name="pend3" pos="0 0 -0.4">
        <joint name="p3" type="slide" axis="0 0 1"/>
        <geom type="sphere" size="0.05"/>
      </body>
    </body>
  </worldbody>
  <equality>
    <connect name="loop" body1="link2" body2="world" anchor="0.3 0 -0.2" solref="0.01 1"/>
    <weld name="grip" body1="box" body2="hand" relpose="0.05 0 0 1 0 0 0" torquescale="0.5"/>
    <joint name="couple" joint1="p1" joint2="p2" polycoef="0.05 0.8 0.3 -0.2 0.1"/>
    <joint name="lock" joint1="p3" solimp="0.95 0.99 0.001"/>
    <connect name="off" body1="pend1" body2="pend2" anchor="0 0 -0.4" active="false"/>
  </equality>
</mujoco>
