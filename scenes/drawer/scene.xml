<!-- The drawer alone, for checking its friction, end stops and springs. -->
<mujoco model="drawer_scene">
  <include file="drawer.xml"/>
  <option timestep="0.001" integrator="implicitfast"/>
  <worldbody>
    <light pos="0 -0.5 2.0" dir="0 0.2 -1" directional="true"/>
  </worldbody>
  <keyframe>
    <key name="home" qpos="0"/>
  </keyframe>
</mujoco>
