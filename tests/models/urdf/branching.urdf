<?xml version="1.0"?>
<!-- A branching arm: revolute, continuous, prismatic and fixed joints, a missing <axis>,
     non-unit axes, rpy origins with pitch at and near +-90 degrees, link visuals/inertials. -->
<robot name="branching">
  <material name="grey"><color rgba="0.5 0.5 0.5 1"/></material>
  <link name="base">
    <inertial>
      <origin xyz="0 0 0.05" rpy="0 0 0"/>
      <mass value="2.0"/>
      <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.02"/>
    </inertial>
    <visual><geometry><box size="0.2 0.2 0.1"/></geometry><material name="grey"/></visual>
    <collision><geometry><box size="0.2 0.2 0.1"/></geometry></collision>
  </link>
  <link name="shoulder"/>
  <link name="upper_arm">
    <visual><origin xyz="0 0 0.15"/><geometry><cylinder radius="0.03" length="0.3"/></geometry></visual>
  </link>
  <link name="forearm"/>
  <link name="slider"/>
  <link name="tool"/>
  <link name="left_branch"/>
  <link name="left_tip"/>
  <link name="right_branch"/>
  <link name="camera"/>
  <joint name="yaw" type="revolute">
    <parent link="base"/><child link="shoulder"/>
    <origin xyz="0.01 -0.02 0.1" rpy="0.1 -0.2 0.3"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.0" upper="3.0" effort="10" velocity="2"/>
    <dynamics damping="0.1" friction="0.01"/>
  </joint>
  <joint name="pitch" type="revolute">
    <parent link="shoulder"/><child link="upper_arm"/>
    <origin xyz="0 0.05 0.02" rpy="0.3 1.5707963267948966 -0.4"/>
    <axis xyz="0 1 1"/>
    <limit lower="-1.5" upper="1.5" effort="10" velocity="2"/>
  </joint>
  <joint name="elbow" type="continuous">
    <parent link="upper_arm"/><child link="forearm"/>
    <origin xyz="0 0 0.3" rpy="-0.7 -1.5707963 0.2"/>
    <axis xyz="0.6 0 0.8"/>
  </joint>
  <joint name="extend" type="prismatic">
    <parent link="forearm"/><child link="slider"/>
    <origin xyz="0.25 0 0" rpy="1.2 0.4 -2.9"/>
    <axis xyz="0.6 0.8 0"/>
    <limit lower="-0.1" upper="0.2" effort="50" velocity="0.5"/>
  </joint>
  <joint name="wrist" type="revolute">
    <parent link="slider"/><child link="tool"/>
    <origin xyz="0.05 0.01 -0.02" rpy="3.0 -1.5707963267 1.0"/>
    <limit lower="-2" upper="2" effort="1" velocity="1"/>
  </joint>
  <joint name="left_joint" type="revolute">
    <parent link="shoulder"/><child link="left_branch"/>
    <origin xyz="-0.1 0.2 0" rpy="0 0.7 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="-1" upper="1" effort="1" velocity="1"/>
  </joint>
  <joint name="left_tip_joint" type="prismatic">
    <parent link="left_branch"/><child link="left_tip"/>
    <origin xyz="0 0 0.1"/>
    <axis xyz="0 0 1"/>
    <limit lower="0" upper="0.05" effort="1" velocity="1"/>
  </joint>
  <joint name="right_fixed" type="fixed">
    <parent link="base"/><child link="right_branch"/>
    <origin xyz="0.1 -0.2 0.05" rpy="0.5 0.5 0.5"/>
  </joint>
  <joint name="camera_mount" type="fixed">
    <parent link="upper_arm"/><child link="camera"/>
    <origin xyz="0.02 0 0.1" rpy="-1.5707963267948966 0 -1.5707963267948966"/>
  </joint>
</robot>
