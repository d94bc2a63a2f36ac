<!-- The rehabilitation cell: the SIA5F with its end-effector welded to the drawer handle. The
     therapist's hand (RMKT) acts on the robot's end-effector body "ee", the patient on the drawer
     front; both reach the wrist sensor. The weld can be switched off ("drawer detached"). -->
<mujoco model="rehab_drawer">
  <include file="motoman_sia5f/sia5f.xml"/>
  <option timestep="0.001" integrator="implicitfast"/>
  <statistic center="0.45 0 0.4" extent="1.0"/>
  <visual><global azimuth="140" elevation="-20"/></visual>
  <asset>
    <model name="drawer" file="drawer/drawer.xml"/>
    <texture type="2d" name="grid" builtin="checker" mark="edge" rgb1="0.25 0.3 0.35" rgb2="0.2 0.25 0.3"
             markrgb="0.8 0.8 0.8" width="300" height="300"/>
    <material name="grid" texture="grid" texrepeat="5 5" reflectance="0.1"/>
  </asset>
  <worldbody>
    <light pos="0.5 -0.5 2.0" dir="-0.2 0.2 -1" directional="true"/>
    <geom name="floor" size="0 0 0.05" type="plane" material="grid" contype="0" conaffinity="0"/>
    <!-- Closed drawer: handle grip at (0.68, 0, 0.50) in the world; fully open at x = 0.43. -->
    <frame name="cabinet_frame" pos="0.725 0 0.50">
      <attach model="drawer" body="cabinet" prefix="drawer/"/>
    </frame>
  </worldbody>
  <equality>
    <weld name="ee_to_handle" site1="grip" site2="drawer/handle_grip" solref="0.004 1"/>
  </equality>
  <keyframe>
    <key name="home" qpos="0.030176 0.383880 -0.016929 0.062918 -0.045882 0.321136 0.037199 0"/>
  </keyframe>
</mujoco>
