<!-- The SIA5F alone on a floor, for bring-up and the impedance tests with the drawer detached. -->
<mujoco model="sia5f_scene">
  <include file="sia5f.xml"/>
  <option timestep="0.001" integrator="implicitfast"/>
  <statistic center="0.3 0 0.4" extent="1.0"/>
  <visual><global azimuth="150" elevation="-20"/></visual>
  <asset>
    <texture type="2d" name="grid" builtin="checker" mark="edge" rgb1="0.25 0.3 0.35" rgb2="0.2 0.25 0.3"
             markrgb="0.8 0.8 0.8" width="300" height="300"/>
    <material name="grid" texture="grid" texrepeat="5 5" reflectance="0.1"/>
  </asset>
  <worldbody>
    <light pos="0.5 -0.5 2.0" dir="-0.2 0.2 -1" directional="true"/>
    <geom name="floor" size="0 0 0.05" type="plane" material="grid" contype="0" conaffinity="0"/>
  </worldbody>
  <keyframe>
    <key name="home" qpos="0.030176 0.383880 -0.016929 0.062918 -0.045882 0.321136 0.037199"/>
  </keyframe>
</mujoco>
