<!--
  LAUV (Light Autonomous Underwater Vehicle), LSTS Porto / OceanScan-MST.
  MuJoCo frames: world NWU (z up), body FLU (x forward, y left, z up); the body
  origin is the centre of gravity. uwsim converts to Fossen's NED/FRD.
  Rigid-body values: mass and inertia from uuvsimulator/lauv_gazebo (solid
  cylinder, L = 1.08 m, D = 0.15 m). Hydrodynamics: hydrodynamics.toml.
  See README.md for every number and its source.
-->
<mujoco model="lauv">
  <compiler angle="radian" autolimits="true"/>
  <!-- density/viscosity 0: MuJoCo's own fluid model is off; uwsim adds the water. -->
  <option timestep="0.005" integrator="RK4" gravity="0 0 -9.81" density="0" viscosity="0"/>

  <default>
    <default class="lauv_visual">
      <geom contype="0" conaffinity="0" group="2" fluidshape="none"/>
    </default>
    <default class="lauv_fin">
      <geom type="box" size="0.04 0.004 0.04" contype="0" conaffinity="0" group="2" rgba="0.15 0.15 0.15 1"/>
    </default>
  </default>

  <asset>
    <material name="lauv_yellow" rgba="0.95 0.75 0.1 1"/>
    <material name="lauv_dark" rgba="0.2 0.2 0.2 1"/>
  </asset>

  <worldbody>
    <!-- simple="false": keep the full 6x6 block of the joint-space inertia, where
         uwsim adds the added-mass matrix. -->
    <body name="lauv" simple="false">
      <freejoint name="lauv_root"/>
      <inertial pos="0 0 0" mass="18" diaginertia="0.050625 1.77491 1.77491"/>
      <!-- hull: capsule of overall length 1.08 m, radius 0.075 m, collides with the seabed -->
      <geom name="hull" type="capsule" size="0.075 0.465" euler="0 1.5707963267948966 0"
            material="lauv_yellow" fluidshape="none"/>
      <geom name="tail_cap" class="lauv_visual" type="cylinder" size="0.05 0.01"
            pos="-0.53 0 0" euler="0 1.5707963267948966 0" material="lauv_dark"/>
      <!-- four stern fins at x = -0.4 m; fin centres 0.04 m outside the hull surface -->
      <geom name="fin_top_geom" class="lauv_fin" pos="-0.4 0 0.115" euler="0 0 0"/>
      <geom name="fin_bottom_geom" class="lauv_fin" pos="-0.4 0 -0.115" euler="0 0 0"/>
      <geom name="fin_port_geom" class="lauv_fin" pos="-0.4 0.115 0" euler="1.5707963267948966 0 0"/>
      <geom name="fin_starboard_geom" class="lauv_fin" pos="-0.4 -0.115 0" euler="1.5707963267948966 0 0"/>
      <!-- propeller at the stern, thrust along +x (site z axis = force direction) -->
      <site name="propeller" pos="-0.54 0 0" zaxis="1 0 0" size="0.02" rgba="0.8 0.1 0.1 1"/>
      <!-- fin sites: z axis = fin hinge axis (pitch fins hinge about y, rudders about z) -->
      <site name="fin_top" pos="-0.4 0 0.115" zaxis="0 0 1" size="0.01"/>
      <site name="fin_bottom" pos="-0.4 0 -0.115" zaxis="0 0 -1" size="0.01"/>
      <site name="fin_port" pos="-0.4 0.115 0" zaxis="0 1 0" size="0.01"/>
      <site name="fin_starboard" pos="-0.4 -0.115 0" zaxis="0 -1 0" size="0.01"/>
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
