<!-- Motoman SIA5F (Yaskawa), 7-DOF, built from the ROS-Industrial SIA5D kinematics with the SIA5F
     joint_t offset. Every number and its provenance: README.md beside this file. -->
<mujoco model="motoman_sia5f">
  <compiler angle="radian" autolimits="true"/>

  <default>
    <default class="sia5f">
      <joint type="hinge" limited="true" actuatorfrclimited="true"/>
      <geom type="capsule" contype="0" conaffinity="0" group="2" density="0" rgba="0.17 0.32 0.62 1"/>
      <site group="4"/>
      <motor ctrllimited="true"/>
      <!-- armature = rotor inertia x gear^2; damping and frictionloss are the gearbox's, joint side -->
      <default class="joint_s">
        <joint axis="0 0 1" range="-3.14159 3.14159" armature="0.18" damping="8" frictionloss="4"
               actuatorfrcrange="-120 120"/>
        <motor ctrlrange="-120 120"/>
      </default>
      <default class="joint_l">
        <joint axis="0 1 0" range="-1.91986 1.91986" armature="0.18" damping="8" frictionloss="4"
               actuatorfrcrange="-120 120"/>
        <motor ctrlrange="-120 120"/>
      </default>
      <default class="joint_e">
        <joint axis="0 0 1" range="-2.96706 2.96706" armature="0.01" damping="3" frictionloss="2"
               actuatorfrcrange="-60 60"/>
        <motor ctrlrange="-60 60"/>
      </default>
      <default class="joint_u">
        <joint axis="0 -1 0" range="-1.57080 2.00713" armature="0.0025" damping="2" frictionloss="1.5"
               actuatorfrcrange="-60 60"/>
        <motor ctrlrange="-60 60"/>
      </default>
      <default class="joint_r">
        <joint axis="-1 0 0" range="-1.57080 1.57080" armature="0.00045" damping="1" frictionloss="0.8"
               actuatorfrcrange="-30 30"/>
        <motor ctrlrange="-30 30"/>
      </default>
      <default class="joint_b">
        <joint axis="0 -1 0" range="-1.91986 1.91986" armature="0.00045" damping="1" frictionloss="0.8"
               actuatorfrcrange="-30 30"/>
        <motor ctrlrange="-30 30"/>
      </default>
      <default class="joint_t">
        <joint axis="-1 0 0" range="-1.57080 1.57080" armature="0.00005" damping="0.3" frictionloss="0.3"
               actuatorfrcrange="-15 15"/>
        <motor ctrlrange="-15 15"/>
      </default>
      <default class="white">
        <geom rgba="0.92 0.92 0.92 1"/>
      </default>
    </default>
  </default>

  <custom>
    <!-- Rated joint speeds [rad/s] (200, 200, 200, 200, 200, 230, 350 deg/s), joint_s ... joint_t. -->
    <numeric name="max_joint_speed_rad_s" data="3.49066 3.49066 3.49066 3.49066 3.49066 4.01426 6.10865"/>
  </custom>

  <worldbody>
    <body name="base_link" childclass="sia5f">
      <geom class="white" type="cylinder" fromto="0 0 0 0 0 0.25" size="0.09"/>
      <body name="link_s" pos="0 0 0.31">
        <inertial pos="0 0.00465 -0.01898" mass="8.370" diaginertia="0.1285 0.1277 0.0187"/>
        <joint name="joint_s" class="joint_s"/>
        <geom type="cylinder" fromto="0 0 -0.06 0 0 0.02" size="0.075"/>
        <geom fromto="0 -0.06 0 0 0.06 0" size="0.06"/>
        <body name="link_l" pos="0 0 0">
          <inertial pos="0.1142 0 0.01894" mass="7.609" diaginertia="0.1225 0.1176 0.0177"/>
          <joint name="joint_l" class="joint_l"/>
          <geom class="white" fromto="0 0 0.03 0 0 0.24" size="0.055"/>
          <body name="link_e" pos="0 0 0.27">
            <inertial pos="0 -0.0119 -0.0360" mass="1.304" diaginertia="0.0123 0.0117 0.00344"/>
            <joint name="joint_e" class="joint_e"/>
            <geom fromto="0 0 -0.03 0 0 0.02" size="0.05"/>
            <geom fromto="0 0 0 0.085 0 0" size="0.045"/>
            <body name="link_u" pos="0.085 0 0">
              <inertial pos="0 -0.01566 0.13526" mass="1.087" diaginertia="0.0110 0.00997 0.00214"/>
              <joint name="joint_u" class="joint_u"/>
              <geom fromto="0 -0.04 0 0 0.04 0" size="0.045"/>
              <geom class="white" fromto="0.03 0 0.01 0.24 0 0.055" size="0.04"/>
              <body name="link_r" pos="0.27 0 0.06">
                <inertial pos="0 -0.01127 -0.0416" mass="0.978" diaginertia="0.0108 0.0107 0.00140"/>
                <joint name="joint_r" class="joint_r"/>
                <geom fromto="-0.02 0 0 0.02 0 0" size="0.042"/>
                <body name="link_b" pos="0 0 0">
                  <!-- izz raised from 0.000737 to 0.00110 so that iyy + izz >= ixx (README.md) -->
                  <inertial pos="0 0.00744 0.07872" mass="0.870" diaginertia="0.00814 0.00709 0.00110"/>
                  <joint name="joint_b" class="joint_b"/>
                  <geom fromto="0 -0.035 0 0 0.035 0" size="0.038"/>
                  <geom class="white" fromto="0.03 0 0 0.12 0 0" size="0.034"/>
                  <body name="link_t" pos="0.134 -0.0078 0">
                    <inertial pos="0 0 0" mass="0.543" diaginertia="0.003 0.003 0.001"/>
                    <joint name="joint_t" class="joint_t"/>
                    <geom type="cylinder" fromto="0 0 0 0.011 0 0" size="0.032"/>
                    <site name="tool0" pos="0.011 0 0" quat="0 -0.7071068 0 -0.7071068"/>
                    <!-- End-effector: the 6-axis F/T sensor's tool side, the adaptor and the handle
                         the therapist grasps in RMKT. Forces on this body (hand, drawer weld) are
                         what the wrist sensor measures. -->
                    <body name="ee" pos="0.011 0 0" quat="0 -0.7071068 0 -0.7071068">
                      <inertial pos="0 0 0.04" mass="0.2" diaginertia="0.00015 0.00015 0.0001"/>
                      <site name="ft_sensor" pos="0 0 0"/>
                      <site name="grip" pos="0 0 0.08"/>
                      <geom class="white" type="cylinder" fromto="0 0 0 0 0 0.033" size="0.038"/>
                      <geom type="box" pos="0 0 0.06" size="0.02 0.035 0.027" rgba="0.3 0.3 0.3 1"/>
                    </body>
                  </body>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <actuator>
    <motor name="motor_s" joint="joint_s" class="joint_s"/>
    <motor name="motor_l" joint="joint_l" class="joint_l"/>
    <motor name="motor_e" joint="joint_e" class="joint_e"/>
    <motor name="motor_u" joint="joint_u" class="joint_u"/>
    <motor name="motor_r" joint="joint_r" class="joint_r"/>
    <motor name="motor_b" joint="joint_b" class="joint_b"/>
    <motor name="motor_t" joint="joint_t" class="joint_t"/>
  </actuator>

  <sensor>
    <force name="wrist_force" site="ft_sensor"/>
    <torque name="wrist_torque" site="ft_sensor"/>
  </sensor>
</mujoco>
