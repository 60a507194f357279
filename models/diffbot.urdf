<?xml version="1.0"?>
<!--
  diffbot: the nominal description of mjslam's differential-drive robot.

  This file is what the estimator believes. The odometry model reads the wheel radius (the
  wheel collision cylinders' radius) and the track (the distance between the two wheel joints)
  from here and nowhere else; the simulated robot (src/sim/mjcf.rs) is generated from the same
  numbers, with the scenario's optional perturbations of the true radii and track.

  Conventions: base_link is at the wheel axle's midpoint, x forward, z up. Wheel links spin about
  their y axis. Inertias are those of solid boxes, cylinders and spheres of the given mass.
  <encoder> is mjslam's own element (URDF has none for it): ticks per wheel revolution.
-->
<robot name="diffbot">
  <link name="base_link">
    <inertial>
      <origin xyz="-0.02 0 0.03"/>
      <mass value="3.0"/>
      <!-- box 0.28 x 0.20 x 0.08 m, 3 kg -->
      <inertia ixx="0.0116" ixy="0" ixz="0" iyy="0.0212" iyz="0" izz="0.0296"/>
    </inertial>
    <visual>
      <origin xyz="-0.02 0 0.03"/>
      <geometry><box size="0.28 0.20 0.08"/></geometry>
    </visual>
    <collision>
      <origin xyz="-0.02 0 0.03"/>
      <geometry><box size="0.28 0.20 0.08"/></geometry>
    </collision>
  </link>

  <link name="left_wheel_link">
    <inertial>
      <mass value="0.2"/>
      <!-- cylinder r 0.05, length 0.03, spin axis y -->
      <inertia ixx="0.00014" ixy="0" ixz="0" iyy="0.00025" iyz="0" izz="0.00014"/>
    </inertial>
    <collision>
      <origin rpy="-1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.05" length="0.03"/></geometry>
    </collision>
  </link>
  <joint name="left_wheel_joint" type="continuous">
    <parent link="base_link"/>
    <child link="left_wheel_link"/>
    <origin xyz="0 0.15 0"/>
    <axis xyz="0 1 0"/>
  </joint>

  <link name="right_wheel_link">
    <inertial>
      <mass value="0.2"/>
      <inertia ixx="0.00014" ixy="0" ixz="0" iyy="0.00025" iyz="0" izz="0.00014"/>
    </inertial>
    <collision>
      <origin rpy="-1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.05" length="0.03"/></geometry>
    </collision>
  </link>
  <joint name="right_wheel_joint" type="continuous">
    <parent link="base_link"/>
    <child link="right_wheel_link"/>
    <origin xyz="0 -0.15 0"/>
    <axis xyz="0 1 0"/>
  </joint>

  <!-- Ball casters, front and rear: spheres touching the ground at the wheels' contact height. -->
  <link name="caster_front_link">
    <inertial>
      <mass value="0.05"/>
      <inertia ixx="0.000008" ixy="0" ixz="0" iyy="0.000008" iyz="0" izz="0.000008"/>
    </inertial>
    <collision><geometry><sphere radius="0.02"/></geometry></collision>
  </link>
  <joint name="caster_front_joint" type="fixed">
    <parent link="base_link"/>
    <child link="caster_front_link"/>
    <origin xyz="0.11 0 -0.03"/>
  </joint>

  <link name="caster_rear_link">
    <inertial>
      <mass value="0.05"/>
      <inertia ixx="0.000008" ixy="0" ixz="0" iyy="0.000008" iyz="0" izz="0.000008"/>
    </inertial>
    <collision><geometry><sphere radius="0.02"/></geometry></collision>
  </link>
  <joint name="caster_rear_joint" type="fixed">
    <parent link="base_link"/>
    <child link="caster_rear_link"/>
    <origin xyz="-0.13 0 -0.03"/>
  </joint>

  <!-- Planar lidar: the scan plane is the lidar link's xy plane, beam 0 along its x axis. -->
  <link name="lidar_link">
    <inertial>
      <mass value="0.17"/>
      <!-- cylinder r 0.035, height 0.04 -->
      <inertia ixx="0.000075" ixy="0" ixz="0" iyy="0.000075" iyz="0" izz="0.000104"/>
    </inertial>
    <collision><geometry><cylinder radius="0.035" length="0.04"/></geometry></collision>
  </link>
  <joint name="lidar_joint" type="fixed">
    <parent link="base_link"/>
    <child link="lidar_link"/>
    <origin xyz="0.05 0 0.11"/>
  </joint>

  <encoder joint="left_wheel_joint" ticks_per_revolution="2048"/>
  <encoder joint="right_wheel_joint" ticks_per_revolution="2048"/>
</robot>
