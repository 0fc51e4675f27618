<mujoco model="bluerov2 scene">
  <include file="bluerov2.xml"/>
  <statistic center="0 0 -5" extent="2"/>
  <visual>
    <headlight diffuse="0.6 0.6 0.6" ambient="0.3 0.3 0.3" specular="0 0 0"/>
    <global azimuth="120" elevation="-20"/>
  </visual>
  <asset>
    <texture type="2d" name="seabed" builtin="checker" mark="edge" rgb1="0.55 0.5 0.35"
             rgb2="0.45 0.4 0.3" markrgb="0.7 0.7 0.6" width="300" height="300"/>
    <material name="seabed" texture="seabed" texuniform="true" texrepeat="5 5" reflectance="0.05"/>
  </asset>
  <worldbody>
    <light pos="0 0 10" dir="0 0 -1" directional="true"/>
    <!-- seabed at 50 m depth (NED z = 50) -->
    <geom name="seabed" type="plane" pos="0 0 -50" size="0 0 0.05" material="seabed"/>
  </worldbody>
</mujoco>
