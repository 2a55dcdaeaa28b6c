<!-- The course's arena: a 5 x 5 m floor with low walls, the Q1 robot, the red ball and the props
     the image assets use (distractors and an occluder), parked under the floor until placed. -->
<mujoco model="q1_arena">
  <compiler angle="degree"/>
  <option timestep="0.002" integrator="implicitfast"/>
  <visual>
    <!-- No shadows and no anti-aliasing: in software rendering they cost ~15x and ~2x the frame time. -->
    <quality shadowsize="0" offsamples="0"/>
    <headlight ambient="0.25 0.25 0.25" diffuse="0.35 0.35 0.35" specular="0.05 0.05 0.05"/>
    <!-- Clip planes as fractions of the extent (~10 m): 1 cm near, so the ball stays visible up to the bumper. -->
    <map znear="0.001" zfar="2"/>
  </visual>

  <asset>
    <texture name="floor_tiles" type="2d" builtin="checker" width="256" height="256"
             rgb1="0.55 0.55 0.52" rgb2="0.42 0.42 0.40"/>
    <material name="floor" texture="floor_tiles" texrepeat="10 10" reflectance="0"/>
    <material name="wall" rgba="0.55 0.65 0.72 1"/>
    <texture name="sky" type="skybox" builtin="gradient" rgb1="0.78 0.82 0.88" rgb2="0.95 0.95 0.97" width="64" height="64"/>
  </asset>

  <include file="q1_robot.xml"/>

  <worldbody>
    <light name="sun" pos="0 0 4" dir="0 0 -1" directional="true" castshadow="false"
           diffuse="0.6 0.6 0.6" specular="0.1 0.1 0.1"/>
    <geom name="floor" type="plane" size="2.5 2.5 0.05" material="floor" friction="1.0 0.005 0.0001"/>
    <geom name="wall_north" type="box" size="2.5 0.02 0.15" pos="0 2.52 0.15" material="wall"/>
    <geom name="wall_south" type="box" size="2.5 0.02 0.15" pos="0 -2.52 0.15" material="wall"/>
    <geom name="wall_east" type="box" size="0.02 2.5 0.15" pos="2.52 0 0.15" material="wall"/>
    <geom name="wall_west" type="box" size="0.02 2.5 0.15" pos="-2.52 0 0.15" material="wall"/>
    <camera name="top" pos="0 0 6.2" xyaxes="1 0 0 0 1 0" fovy="46"/>

    <!-- The red ball: a 8 cm toy ball of 60 g that rolls when pushed (rolling friction stops it). -->
    <body name="ball" pos="1.5 0 0.04">
      <freejoint name="ball_root"/>
      <geom name="ball" type="sphere" size="0.04" mass="0.06" rgba="0.8 0.06 0.05 1"
            condim="6" friction="0.8 0.005 0.002"/>
    </body>
    <!-- Moves the ball along a path in the "moving" scenario, through a soft leash on its centre
         (off by default): a connect, not a weld, so the ball may turn and rolls, not slides. -->
    <body name="ball_target" mocap="true" pos="1.5 0 0.04"/>

    <!-- Props, mocap (static, but placeable). -->
    <body name="red_block" mocap="true" pos="0 0 -1">
      <geom name="red_block" type="box" size="0.02 0.02 0.02" rgba="0.8 0.06 0.05 1"/>
    </body>
    <body name="orange_box" mocap="true" pos="0 0 -1">
      <geom name="orange_box" type="box" size="0.05 0.05 0.05" rgba="1.0 0.45 0.05 1"/>
    </body>
    <body name="magenta_box" mocap="true" pos="0 0 -1">
      <geom name="magenta_box" type="box" size="0.05 0.05 0.05" rgba="0.85 0.1 0.75 1"/>
    </body>
    <body name="occluder" mocap="true" pos="0 0 -1">
      <geom name="occluder" type="box" size="0.01 0.06 0.12" rgba="0.3 0.3 0.32 1"/>
    </body>
  </worldbody>

  <equality>
    <connect name="ball_leash" body1="ball_target" body2="ball" anchor="0 0 0" active="false"
             solref="0.08 1"/>
  </equality>
</mujoco>
