<mujoco model="hrp4c_like scene">
  <include file="robot.xml"/>

  <statistic center="0 0 0.8" extent="1.6"/>

  <visual>
    <headlight diffuse="0.6 0.6 0.6" ambient="0.3 0.3 0.3" specular="0 0 0"/>
    <global azimuth="150" elevation="-20"/>
  </visual>

  <asset>
    <texture type="2d" name="groundplane" builtin="checker" mark="edge" rgb1="0.25 0.3 0.35"
      rgb2="0.2 0.25 0.3" markrgb="0.8 0.8 0.8" width="300" height="300"/>
    <material name="groundplane" texture="groundplane" texuniform="true" texrepeat="5 5"
      reflectance="0.1"/>
  </asset>

  <worldbody>
    <light pos="0 0 3" dir="0 0 -1" directional="true"/>
    <!-- floor: contype 1 / conaffinity 2 so it touches the robot's collision
         geoms (contype 2 / conaffinity 1) while those ignore each other. -->
    <geom name="floor" size="0 0 0.05" type="plane" material="groundplane"
      contype="1" conaffinity="2" friction="1.0 0.02 0.001"/>
  </worldbody>
</mujoco>
