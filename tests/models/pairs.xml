<!-- Test model: explicit <contact><pair> elements with their own parameters. floor-ball replaces the dynamic pair
     (condim 1, lower friction); floor-block has its own margin, gap, solref and solimp; ball-rod collides only
     through its pair (the rod's contype and conaffinity are 0); block-cap's bodies are <exclude>d, and their pair
     still collides; block-ball2 is a plain dynamic pair beside them. -->
<mujoco model="pairs">
  <option timestep="0.002"/>
  <worldbody>
    <geom name="floor" type="plane" size="0 0 1"/>
    <body name="ball" pos="0 0 0.1">
      <freejoint/>
      <geom name="ball" type="sphere" size="0.1" density="500"/>
    </body>
    <body name="rod" pos="0 0 0.24" euler="0 1.5708 0">
      <freejoint/>
      <geom name="rod" type="capsule" size="0.05 0.15" contype="0" conaffinity="0" density="500"/>
    </body>
    <body name="block" pos="0.5 0 0.1">
      <freejoint/>
      <geom name="block" type="box" size="0.1 0.1 0.1" density="500"/>
    </body>
    <body name="cap" pos="0.5 0 0.27">
      <freejoint/>
      <geom name="cap" type="sphere" size="0.08" density="500"/>
    </body>
    <body name="ball2" pos="0.68 0 0.1">
      <freejoint/>
      <geom name="ball2" type="sphere" size="0.07" density="500"/>
    </body>
  </worldbody>
  <contact>
    <pair geom1="ball" geom2="floor" condim="1" friction="0.3 0.3 0.005 0.0001 0.0001"/>
    <pair geom1="floor" geom2="block" margin="0.02" gap="0.005" solref="0.03 1.2" solimp="0.8 0.95 0.002 0.5 2"/>
    <pair name="ball_rod" geom1="ball" geom2="rod" friction="0.6 0.6 0.005 0.0001 0.0001"/>
    <exclude body1="block" body2="cap"/>
    <pair geom1="cap" geom2="block"/>
  </contact>
</mujoco>
