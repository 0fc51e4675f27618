<!--
  Point-mass AUV of seed 001 (Aguiar et al., IEEE/OES AUV 2018): a small sphere whose
  position is driven kinematically by uwsim.pointmass (x' = u1 + v_c,N, y' = u2 + v_c,E);
  MuJoCo holds its pose for the scene, the recorders and contacts with obstacles.
  MuJoCo frames: world NWU, body FLU, as for the other vehicles.
-->
<mujoco model="pointmass">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.01" gravity="0 0 -9.81" density="0" viscosity="0"/>
  <asset>
    <material name="pointmass_yellow" rgba="0.95 0.8 0.1 1"/>
  </asset>
  <worldbody>
    <body name="pointmass" simple="false">
      <freejoint name="pointmass_root"/>
      <inertial pos="0 0 0" mass="0.5" diaginertia="0.0005 0.0005 0.0005"/>
      <geom name="hull" type="sphere" size="0.05" material="pointmass_yellow"/>
    </body>
  </worldbody>
</mujoco>
