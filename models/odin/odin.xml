<!--
  ODIN (Omni-Directional Intelligent Navigator), University of Hawaii.
  MuJoCo frames: world NWU (z up), body FLU (x forward, y left, z up); the body
  origin is the sphere's centre, which is the centre of buoyancy. The CG sits
  5 cm below it (estimate). Inertia from seed 002; see README.md.
  Thruster sites: the site z axis is the direction of the force on the vehicle
  for positive thrust; positions and axes reproduce the seed's thrust control
  matrices (eqs. 29-30) when converted to FRD.
-->
<mujoco model="odin">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.005" integrator="RK4" gravity="0 0 -9.81" density="0" viscosity="0"/>

  <default>
    <default class="odin_thruster">
      <geom type="cylinder" size="0.04 0.06" contype="0" conaffinity="0" group="2"
            rgba="0.15 0.15 0.15 1" fluidshape="none"/>
      <site size="0.02" rgba="0.9 0.2 0.1 1"/>
    </default>
  </default>

  <asset>
    <material name="odin_orange" rgba="0.95 0.45 0.1 1"/>
  </asset>

  <worldbody>
    <body name="odin" simple="false">
      <freejoint name="odin_root"/>
      <inertial pos="0 0 -0.05" mass="139.72" diaginertia="5.46 5.29 5.72"/>
      <geom name="hull" type="sphere" size="0.322" material="odin_orange" fluidshape="none"/>
      <!-- horizontal set H1..H4: yaw arm 0.4816 m, thrust at 45 degrees -->
      <site name="thruster_h1" class="odin_thruster" pos="0.34054 -0.34054 0" zaxis="-0.70711 -0.70711 0"/>
      <site name="thruster_h2" class="odin_thruster" pos="-0.34054 -0.34054 0" zaxis="0.70711 -0.70711 0"/>
      <site name="thruster_h3" class="odin_thruster" pos="-0.34054 0.34054 0" zaxis="0.70711 0.70711 0"/>
      <site name="thruster_h4" class="odin_thruster" pos="0.34054 0.34054 0" zaxis="-0.70711 0.70711 0"/>
      <!-- vertical set V1..V4 at (+-0.26989, +-0.26989) m, thrust up (FRD -z) -->
      <site name="thruster_v1" class="odin_thruster" pos="0.26989 -0.26989 0" zaxis="0 0 1"/>
      <site name="thruster_v2" class="odin_thruster" pos="-0.26989 -0.26989 0" zaxis="0 0 1"/>
      <site name="thruster_v3" class="odin_thruster" pos="-0.26989 0.26989 0" zaxis="0 0 1"/>
      <site name="thruster_v4" class="odin_thruster" pos="0.26989 0.26989 0" zaxis="0 0 1"/>
      <geom name="thruster_h1_geom" class="odin_thruster" pos="0.34054 -0.34054 0" zaxis="-0.70711 -0.70711 0"/>
      <geom name="thruster_h2_geom" class="odin_thruster" pos="-0.34054 -0.34054 0" zaxis="0.70711 -0.70711 0"/>
      <geom name="thruster_h3_geom" class="odin_thruster" pos="-0.34054 0.34054 0" zaxis="0.70711 0.70711 0"/>
      <geom name="thruster_h4_geom" class="odin_thruster" pos="0.34054 0.34054 0" zaxis="-0.70711 0.70711 0"/>
      <geom name="thruster_v1_geom" class="odin_thruster" pos="0.26989 -0.26989 0" zaxis="0 0 1"/>
      <geom name="thruster_v2_geom" class="odin_thruster" pos="-0.26989 -0.26989 0" zaxis="0 0 1"/>
      <geom name="thruster_v3_geom" class="odin_thruster" pos="-0.26989 0.26989 0" zaxis="0 0 1"/>
      <geom name="thruster_v4_geom" class="odin_thruster" pos="0.26989 0.26989 0" zaxis="0 0 1"/>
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
