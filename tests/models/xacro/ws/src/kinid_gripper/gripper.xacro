<?xml version="1.0"?>
<!-- A gripper in another package, found by $(find kinid_gripper) -->
<robot xmlns:xacro="http://www.ros.org/wiki/xacro">
  <xacro:macro name="gripper" params="prefix parent">
    <link name="${prefix}finger">
      <visual>
        <geometry>
          <mesh filename="package://kinid_gripper/meshes/finger.stl"/>
        </geometry>
      </visual>
    </link>
    <joint name="${prefix}finger_joint" type="prismatic">
      <parent link="${parent}"/>
      <child link="${prefix}finger"/>
      <origin xyz="0 0.02 0.05" rpy="0 0 0"/>
      <axis xyz="0 1 0"/>
      <limit lower="0" upper="0.04" effort="10" velocity="0.1"/>
    </joint>
  </xacro:macro>
</robot>
