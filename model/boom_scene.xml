<!-- Scene for the boom model: includes the mechanics and adds floor, light and camera. -->
<mujoco model="ddh boom scene">
  <include file="boom.xml"/>

  <visual>
    <headlight diffuse="0.6 0.6 0.6" ambient="0.3 0.3 0.3" specular="0 0 0"/>
  </visual>

  <asset>
    <texture name="grid" type="2d" builtin="checker" rgb1="0.2 0.3 0.4" rgb2="0.1 0.2 0.3"
             width="512" height="512"/>
    <material name="grid" texture="grid" texrepeat="8 8" reflectance="0.1"/>
  </asset>

  <worldbody>
    <light name="key_light" pos="1 -2 3" dir="0 0.5 -1" directional="true"/>
    <geom name="floor" type="plane" size="3 3 0.05" material="grid" contype="0" conaffinity="0"/>
  </worldbody>
</mujoco>
