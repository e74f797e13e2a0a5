<?xml version="1.0"?>
<!-- A floating base under a bare world link, with a two-joint leg. -->
<robot name="floater">
  <link name="world"/>
  <link name="pelvis">
    <inertial><mass value="5"/><inertia ixx="0.1" ixy="0" ixz="0" iyy="0.1" iyz="0" izz="0.1"/></inertial>
  </link>
  <link name="thigh"/>
  <link name="shin"/>
  <joint name="root" type="floating">
    <parent link="world"/><child link="pelvis"/>
    <origin xyz="0.1 0.2 0.9" rpy="0.05 -0.1 1.3"/>
  </joint>
  <joint name="hip" type="revolute">
    <parent link="pelvis"/><child link="thigh"/>
    <origin xyz="0 0.1 -0.05" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2" upper="2" effort="100" velocity="5"/>
  </joint>
  <joint name="knee" type="revolute">
    <parent link="thigh"/><child link="shin"/>
    <origin xyz="0 0 -0.4" rpy="0 0.2 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="0" upper="2.5" effort="100" velocity="5"/>
  </joint>
</robot>
