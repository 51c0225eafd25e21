<?xml version="1.0"?>
<!--
  A Husky-like skid-steer robot for husky-sim (rapier3d + rapier3d-urdf).

  Expanded by hand from the dimensions of Clearpath's husky_description:
  no xacro, no meshes, no $(optenv ...), primitive collision shapes only, so
  urdf-rs parses it as is.

  - base_link is the root (no empty base_footprint: rapier3d-urdf would make the
    robot fixed or pin it on a massless body).
  - Chassis box 0.9874 x 0.5709 x 0.2475 m, 46 kg, centred 0.12375 m above
    base_link; centre of mass lower (0.062 m), where the batteries sit.
  - Four wheels, radius 0.1651 m, width 0.1143 m, 2.637 kg each, on continuous
    joints about y at x = +-0.256 m (wheelbase 0.512 m), y = +-0.2854 m
    (track 0.5708 m), z = 0.03282 m. base_link is therefore 0.13228 m above the
    ground when the wheels touch it.
  - Inertias are those of a solid box / solid cylinder of the stated mass.
-->
<robot name="husky">
  <material name="dark_grey"><color rgba="0.2 0.2 0.2 1.0"/></material>
  <material name="yellow"><color rgba="0.95 0.75 0.05 1.0"/></material>
  <material name="black"><color rgba="0.05 0.05 0.05 1.0"/></material>

  <link name="base_link">
    <inertial>
      <origin xyz="0 0 0.062" rpy="0 0 0"/>
      <mass value="46.0"/>
      <inertia ixx="1.4841" ixy="0" ixz="0" iyy="3.9722" iyz="0" izz="4.9866"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.12375" rpy="0 0 0"/>
      <geometry><box size="0.9874 0.5709 0.2475"/></geometry>
      <material name="yellow"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.12375" rpy="0 0 0"/>
      <geometry><box size="0.9874 0.5709 0.2475"/></geometry>
    </collision>
  </link>

  <link name="front_left_wheel_link">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="2.637"/>
      <inertia ixx="0.020843" ixy="0" ixz="0" iyy="0.035940" iyz="0" izz="0.020843"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.1651" length="0.1143"/></geometry>
      <material name="black"/>
    </visual>
    <collision>
      <origin xyz="0 0 0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.1651" length="0.1143"/></geometry>
    </collision>
  </link>
  <joint name="front_left_wheel" type="continuous">
    <parent link="base_link"/>
    <child link="front_left_wheel_link"/>
    <origin xyz="0.256 0.2854 0.03282" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
  </joint>

  <link name="front_right_wheel_link">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="2.637"/>
      <inertia ixx="0.020843" ixy="0" ixz="0" iyy="0.035940" iyz="0" izz="0.020843"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.1651" length="0.1143"/></geometry>
      <material name="black"/>
    </visual>
    <collision>
      <origin xyz="0 0 0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.1651" length="0.1143"/></geometry>
    </collision>
  </link>
  <joint name="front_right_wheel" type="continuous">
    <parent link="base_link"/>
    <child link="front_right_wheel_link"/>
    <origin xyz="0.256 -0.2854 0.03282" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
  </joint>

  <link name="rear_left_wheel_link">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="2.637"/>
      <inertia ixx="0.020843" ixy="0" ixz="0" iyy="0.035940" iyz="0" izz="0.020843"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.1651" length="0.1143"/></geometry>
      <material name="black"/>
    </visual>
    <collision>
      <origin xyz="0 0 0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.1651" length="0.1143"/></geometry>
    </collision>
  </link>
  <joint name="rear_left_wheel" type="continuous">
    <parent link="base_link"/>
    <child link="rear_left_wheel_link"/>
    <origin xyz="-0.256 0.2854 0.03282" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
  </joint>

  <link name="rear_right_wheel_link">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="2.637"/>
      <inertia ixx="0.020843" ixy="0" ixz="0" iyy="0.035940" iyz="0" izz="0.020843"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.1651" length="0.1143"/></geometry>
      <material name="black"/>
    </visual>
    <collision>
      <origin xyz="0 0 0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.1651" length="0.1143"/></geometry>
    </collision>
  </link>
  <joint name="rear_right_wheel" type="continuous">
    <parent link="base_link"/>
    <child link="rear_right_wheel_link"/>
    <origin xyz="-0.256 -0.2854 0.03282" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
  </joint>
</robot>
