<!-- A cabinet with one drawer on a slide joint. The cabinet's open face is the local x = 0 plane and
     the drawer opens towards -x. Friction (objects inside) and the optional closing spring are set
     here as defaults and overridden at run time from the slave config. README.md beside this file. -->
<mujoco model="drawer">
  <compiler angle="radian" autolimits="true"/>
  <default>
    <default class="cabinet">
      <geom type="box" contype="0" conaffinity="0" group="2" density="0" rgba="0.72 0.55 0.38 1"/>
      <site group="4"/>
    </default>
  </default>
  <worldbody>
    <body name="cabinet" childclass="cabinet">
      <geom name="cabinet_top" pos="0.2 0 0.13" size="0.2 0.22 0.01"/>
      <geom name="cabinet_bottom" pos="0.2 0 -0.13" size="0.2 0.22 0.01"/>
      <geom name="cabinet_left" pos="0.2 0.21 0" size="0.2 0.01 0.12"/>
      <geom name="cabinet_right" pos="0.2 -0.21 0" size="0.2 0.01 0.12"/>
      <geom name="cabinet_back" pos="0.39 0 0" size="0.01 0.2 0.12"/>
      <geom name="cabinet_plinth" type="box" pos="0.2 0 -0.32" size="0.2 0.22 0.18"/>
      <site name="patient_anchor" pos="-0.15 0 0" size="0.01" rgba="0.9 0.2 0.2 1"/>
      <!-- Drawer: 1.5 kg box plus the objects inside; q = 0 closed, q = 0.25 m fully open. -->
      <body name="drawer" pos="0 0 0">
        <inertial pos="0.17 0 -0.02" mass="2.0" diaginertia="0.02 0.02 0.03"/>
        <joint name="drawer_slide" type="slide" axis="-1 0 0" range="0 0.25" limited="true"
               damping="5" frictionloss="3" stiffness="0" springref="0"
               solreflimit="0.02 1" solimplimit="0.9 0.99 0.001"/>
        <geom name="drawer_front" pos="0.0 0 0" size="0.01 0.19 0.11" rgba="0.82 0.66 0.48 1"/>
        <geom name="drawer_floor" pos="0.17 0 -0.1" size="0.17 0.18 0.008" rgba="0.62 0.47 0.32 1"/>
        <geom name="drawer_side_l" pos="0.17 0.18 -0.04" size="0.17 0.008 0.06" rgba="0.62 0.47 0.32 1"/>
        <geom name="drawer_side_r" pos="0.17 -0.18 -0.04" size="0.17 0.008 0.06" rgba="0.62 0.47 0.32 1"/>
        <geom name="drawer_back" pos="0.34 0 -0.04" size="0.008 0.18 0.06" rgba="0.62 0.47 0.32 1"/>
        <geom name="object_a" pos="0.12 0.06 -0.07" size="0.04 0.04 0.025" rgba="0.3 0.5 0.3 1"/>
        <geom name="object_b" pos="0.24 -0.05 -0.065" size="0.05 0.06 0.03" rgba="0.5 0.3 0.3 1"/>
        <body name="handle" pos="-0.045 0 0">
          <geom name="handle_bar" type="capsule" fromto="0 -0.06 0 0 0.06 0" size="0.012" rgba="0.7 0.7 0.72 1"/>
          <geom name="handle_post_l" type="capsule" fromto="0 0.06 0 0.035 0.06 0" size="0.008" rgba="0.7 0.7 0.72 1"/>
          <geom name="handle_post_r" type="capsule" fromto="0 -0.06 0 0.035 -0.06 0" size="0.008" rgba="0.7 0.7 0.72 1"/>
          <!-- Where the robot's grip site is welded; its z axis points into the drawer (+x). -->
          <site name="handle_grip" pos="0 0 0" quat="0 -0.7071068 0 -0.7071068"/>
          <site name="patient_attach" pos="0 0 -0.05" size="0.01" rgba="0.9 0.2 0.2 1"/>
        </body>
      </body>
    </body>
  </worldbody>
</mujoco>
