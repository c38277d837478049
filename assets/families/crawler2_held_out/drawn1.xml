<!-- Held-out body 1: drawn on the held-out stream from the family crawler2.json, by crawler_env/family.py:
     mass = [0.413478, 0.237856], friction_amplitude = [2.022239, 0.90461], stiffness = [30.298867], damping = [0.127511], rest_length = [0.1], friction_anisotropy = 2.0. -->
<mujoco model="crawler_family">
  <compiler angle="radian" autolimits="true"/>
  <!-- 1 ms substeps, 10 per 10 ms control step; MuJoCo contacts off: ground friction is ours. -->
  <option timestep="0.001" integrator="Euler">
    <flag contact="disable"/>
  </option>

  <include file="../../scene.xml"/>

  <custom>
    <!-- F_sigma per mass (N), N_f, eps_f (m/s), IMU bias (m/s^2); gait box: amplitude bound (N), omega_max
         (rad/s). N_f and the gait box are calibrated by benchmarks/landscape.py --sweep (docs/model.md). -->
    <numeric name="friction_amplitude" data="2.022239 0.90461"/>
    <numeric name="friction_anisotropy" data="2"/>
    <numeric name="friction_smoothing" data="0.01"/>
    <numeric name="imu_bias" data="0.05"/>
    <numeric name="gait_bounds" data="0.6 40"/>
  </custom>

  <default>
    <default class="segment">
      <joint type="slide" axis="1 0 0" damping="0" armature="0" limited="false"/>
      <geom type="box" size="0.02 0.03 0.02" contype="0" conaffinity="0"/>
      <site type="sphere" size="0.004" rgba="1 1 1 1"/>
    </default>
  </default>

  <worldbody>
    <!-- From the tail, at the links' rest lengths, the centre of mass at x = 0.05. Each rangefinder
         but the head's sits on a mast above the segments ahead of it, so every ray reaches the wall. -->
    <body name="base" pos="0.013481716 0 0.02" childclass="segment">
      <joint name="base_x"/>
      <inertial pos="0 0 0" mass="0.413478" diaginertia="1e-4 1e-4 1e-4"/>
      <geom name="base_geom" rgba=".15 .35 .8 1"/>
      <site name="base_imu" pos="0 0 0"/>
      <site name="base_tof" pos="0.02 0 0.06" zaxis="1 0 0"/>
      <geom name="base_mast" type="cylinder" size="0.003 0.02" pos="0.015 0 0.04" rgba=".15 .35 .8 1"/>
    </body>
    <body name="head" pos="0.113481716 0 0.02" childclass="segment">
      <joint name="head_x"/>
      <inertial pos="0 0 0" mass="0.237856" diaginertia="1e-4 1e-4 1e-4"/>
      <geom name="head_geom" rgba=".9 .45 .1 1"/>
      <site name="head_imu" pos="0 0 0"/>
      <site name="head_tof" pos="0.02 0 0" zaxis="1 0 0"/>
    </body>
  </worldbody>

  <tendon>
    <!-- Link j: length = x_j - x_(j-1) (its strain), rest at 0; the range keeps a 3 cm gap. -->
    <fixed name="body_spring" stiffness="30.298867" damping="0.127511" springlength="0"
           limited="true" range="-0.07 0.15">
      <joint joint="base_x" coef="-1"/>
      <joint joint="head_x" coef="1"/>
    </fixed>
    <!-- Drawn only: the soft body stretching between the segments. -->
    <spatial name="body_visual" width="0.008" rgba=".3 .75 .35 1">
      <site site="base_imu"/>
      <site site="head_imu"/>
    </spatial>
  </tendon>

  <actuator>
    <!-- gear -B_u: +B_u u on the rear mass of the link, -B_u u on the front one. -->
    <motor name="drive" tendon="body_spring" gear="-1" ctrlrange="-5 5"/>
  </actuator>

  <sensor>
    <accelerometer name="base_imu" site="base_imu"/>
    <accelerometer name="head_imu" site="head_imu"/>
    <rangefinder name="base_tof" site="base_tof"/>
    <rangefinder name="head_tof" site="head_tof"/>
  </sensor>
</mujoco>
