<!-- Scene for the DDH model: includes the mechanics and adds floor, light and camera. -->
<mujoco model="ddh scene">
  <include file="ddh.xml"/>

  <visual>
    <headlight diffuse="0.6 0.6 0.6" ambient="0.3 0.3 0.3" specular="0 0 0"/>
    <global azimuth="150" elevation="-25"/>
  </visual>

  <asset>
    <texture name="grid" type="2d" builtin="checker" rgb1="0.2 0.3 0.4" rgb2="0.1 0.2 0.3"
             width="512" height="512"/>
    <material name="grid" texture="grid" texrepeat="8 8" reflectance="0.1"/>
  </asset>

  <worldbody>
    <light name="key_light" pos="0.5 -1 2" dir="0 0.4 -1" directional="true"/>
    <geom name="floor" type="plane" size="2 2 0.05" material="grid" contype="0" conaffinity="0"/>
    <camera name="overview" pos="1.9 -1.9 1.2" xyaxes="0.7 0.7 0 -0.3 0.3 0.9"/>
  </worldbody>
</mujoco>
