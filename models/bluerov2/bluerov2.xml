<!--
  BlueROV2 Heavy (Blue Robotics): an open frame with eight T200 thrusters in the
  ArduSub "vectored 6DOF" layout.
  MuJoCo frames: world NWU (z up), body FLU (x forward, y left, z up); the body
  origin is the centre of gravity (von Benzon et al. 2022: CG at the origin).
  Mass and inertia: von Benzon et al. (2022); thruster positions: the Gazebo model
  bluerov2_heavy of clydemcqueen/bluerov2_gz (ROS body frame = FLU); thrust
  directions: ArduSub's SUB_FRAME_VECTORED_6DOF motor factors. See README.md.
  Thruster sites: the site z axis is the direction of the force on the vehicle
  for a positive thrust command.
-->
<mujoco model="bluerov2">
  <compiler angle="radian" autolimits="true"/>
  <!-- density/viscosity 0: MuJoCo's own fluid model is off; uwsim adds the water.
       g = 9.82 m/s^2 as in von Benzon et al. (2022). -->
  <option timestep="0.005" integrator="RK4" gravity="0 0 -9.82" density="0" viscosity="0"/>

  <default>
    <default class="bluerov2_visual">
      <geom contype="0" conaffinity="0" group="2" fluidshape="none"/>
    </default>
    <default class="bluerov2_thruster">
      <geom type="cylinder" size="0.045 0.035" contype="0" conaffinity="0" group="2"
            rgba="0.1 0.1 0.1 1" fluidshape="none"/>
      <site size="0.015" rgba="0.9 0.2 0.1 1"/>
    </default>
  </default>

  <asset>
    <material name="bluerov2_frame" rgba="0.15 0.3 0.75 0.35"/>
    <material name="bluerov2_tube" rgba="0.8 0.8 0.85 1"/>
  </asset>

  <worldbody>
    <!-- simple="false": keep the full 6x6 block of the joint-space inertia, where
         uwsim adds the added-mass matrix. -->
    <body name="bluerov2" simple="false">
      <freejoint name="bluerov2_root"/>
      <inertial pos="0 0 0" mass="13.5" diaginertia="0.26 0.23 0.37"/>
      <!-- frame envelope L x W x H = 0.457 x 0.575 x 0.254 m: the only geom that collides -->
      <geom name="frame" type="box" size="0.2285 0.2875 0.127" material="bluerov2_frame" fluidshape="none"/>
      <geom name="electronics_tube" class="bluerov2_visual" type="cylinder" size="0.05 0.15"
            pos="0 0 0.06" euler="0 1.5707963267948966 0" material="bluerov2_tube"/>
      <!-- horizontal thrusters 1..4 at 45 degrees (ArduSub motors 1..4) -->
      <site name="thruster_1" class="bluerov2_thruster" pos="0.14 -0.092 0" zaxis="-0.70711 -0.70711 0"/>
      <site name="thruster_2" class="bluerov2_thruster" pos="0.14 0.092 0" zaxis="-0.70711 0.70711 0"/>
      <site name="thruster_3" class="bluerov2_thruster" pos="-0.14 -0.092 0" zaxis="0.70711 -0.70711 0"/>
      <site name="thruster_4" class="bluerov2_thruster" pos="-0.14 0.092 0" zaxis="0.70711 0.70711 0"/>
      <!-- vertical thrusters 5..8: a positive command pushes the vehicle down (FRD +z) -->
      <site name="thruster_5" class="bluerov2_thruster" pos="0.118 -0.215 0.064" zaxis="0 0 -1"/>
      <site name="thruster_6" class="bluerov2_thruster" pos="0.118 0.215 0.064" zaxis="0 0 -1"/>
      <site name="thruster_7" class="bluerov2_thruster" pos="-0.118 -0.215 0.064" zaxis="0 0 -1"/>
      <site name="thruster_8" class="bluerov2_thruster" pos="-0.118 0.215 0.064" zaxis="0 0 -1"/>
      <geom name="thruster_1_geom" class="bluerov2_thruster" pos="0.14 -0.092 0" zaxis="-0.70711 -0.70711 0"/>
      <geom name="thruster_2_geom" class="bluerov2_thruster" pos="0.14 0.092 0" zaxis="-0.70711 0.70711 0"/>
      <geom name="thruster_3_geom" class="bluerov2_thruster" pos="-0.14 -0.092 0" zaxis="0.70711 -0.70711 0"/>
      <geom name="thruster_4_geom" class="bluerov2_thruster" pos="-0.14 0.092 0" zaxis="0.70711 0.70711 0"/>
      <geom name="thruster_5_geom" class="bluerov2_thruster" pos="0.118 -0.215 0.064" zaxis="0 0 -1"/>
      <geom name="thruster_6_geom" class="bluerov2_thruster" pos="0.118 0.215 0.064" zaxis="0 0 -1"/>
      <geom name="thruster_7_geom" class="bluerov2_thruster" pos="-0.118 -0.215 0.064" zaxis="0 0 -1"/>
      <geom name="thruster_8_geom" class="bluerov2_thruster" pos="-0.118 0.215 0.064" zaxis="0 0 -1"/>
      <site name="imu" pos="0 0 0" size="0.01"/>
    </body>
  </worldbody>
  <!-- the IMU as MuJoCo measures it at the imu site (FLU): specific force and angular rate;
       uwsim.navigation adds the instrument's noise (sensors.toml). No effect on the physics. -->
  <sensor>
    <accelerometer name="imu_accelerometer" site="imu"/>
    <gyro name="imu_gyro" site="imu"/>
  </sensor>
</mujoco>
