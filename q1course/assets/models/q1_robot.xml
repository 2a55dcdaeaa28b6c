<!-- The Q1: a small differential-drive robot (16 x 12 cm chassis, two 66 mm wheels, rear caster)
     with a forward camera like a Raspberry Pi Camera v2 (62.2 x 48.8 degrees). Included by arena.xml.
     Body frame: origin between the wheel axles at axle height, x forward, y left, z up. -->
<mujoco model="q1_robot">
  <default>
    <default class="q1">
      <joint damping="0.0005" armature="0.0001"/>
      <geom friction="1.0 0.005 0.0001" solref="0.004 1"/>
      <default class="q1_visual">
        <geom contype="0" conaffinity="0" group="1" density="0"/>
      </default>
      <default class="q1_wheel">
        <geom type="cylinder" size="0.033 0.011" zaxis="0 1 0" mass="0.045" rgba="0.12 0.12 0.12 1"/>
        <joint type="hinge" axis="0 1 0"/>
      </default>
    </default>
  </default>

  <worldbody>
    <body name="q1" pos="0 0 0.033" childclass="q1">
      <freejoint name="q1_root"/>
      <!-- Chassis, board and battery: 0.75 kg, bottom 10 mm above the floor. -->
      <geom name="chassis" type="box" size="0.08 0.06 0.025" pos="0 0 0.002" mass="0.75" rgba="0.85 0.87 0.9 1"/>
      <geom name="deck" class="q1_visual" type="box" size="0.07 0.05 0.004" pos="-0.005 0 0.029" rgba="0.15 0.35 0.75 1"/>
      <geom name="nose" class="q1_visual" type="box" size="0.012 0.03 0.004" pos="0.06 0 0.029" rgba="0.95 0.95 0.95 1"/>
      <!-- Rear caster: frictionless (condim 1 with priority, so the floor's friction does not win),
           its bottom level with the wheels' (centre 0.021 m below the axle, radius 0.012 m). -->
      <geom name="caster" type="sphere" size="0.012" pos="-0.065 0 -0.021" mass="0.01"
            condim="1" priority="1" friction="0 0 0" rgba="0.6 0.6 0.6 1"/>
      <camera name="q1_camera" pos="0.085 0 0.035" xyaxes="0 -1 0 0 0 1" fovy="48.8"/>
      <geom name="camera_housing" class="q1_visual" type="box" size="0.004 0.012 0.008" pos="0.08 0 0.035" rgba="0.1 0.1 0.1 1"/>
      <body name="left_wheel" pos="0 0.075 0">
        <joint name="left_wheel_joint" class="q1_wheel"/>
        <geom name="left_wheel" class="q1_wheel"/>
      </body>
      <body name="right_wheel" pos="0 -0.075 0">
        <joint name="right_wheel_joint" class="q1_wheel"/>
        <geom name="right_wheel" class="q1_wheel"/>
      </body>
    </body>
  </worldbody>

  <!-- Wheel motors as velocity servos (rad/s). A moderate kv and a torque limit below what the tyres
       can transmit (about 0.6 * 4 N * 0.033 m) keep the wheels from slipping. -->
  <actuator>
    <velocity name="left_wheel_motor" joint="left_wheel_joint" kv="0.3" ctrlrange="-10 10" forcerange="-0.08 0.08"/>
    <velocity name="right_wheel_motor" joint="right_wheel_joint" kv="0.3" ctrlrange="-10 10" forcerange="-0.08 0.08"/>
  </actuator>
</mujoco>
