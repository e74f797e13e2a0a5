<?xml version="1.0"?>
<robot xmlns:xacro="http://www.ros.org/wiki/xacro">
  <!-- one link and the revolute joint that carries it -->
  <xacro:macro name="arm_link" params="prefix name parent xyz rpy:='0 0 0' axis:='0 0 1' length">
    <link name="${prefix}${name}">
      <visual>
        <origin xyz="0 0 ${length / 2}"/>
        <geometry>
          <mesh filename="package://kinid_arm_description/meshes/link.stl" scale="1 1 ${length}"/>
        </geometry>
      </visual>
    </link>
    <joint name="${prefix}${name}_joint" type="revolute">
      <parent link="${parent}"/>
      <child link="${prefix}${name}"/>
      <origin xyz="${xyz}" rpy="${rpy}"/>
      <axis xyz="${axis}"/>
      <limit lower="${-pi}" upper="${pi}" effort="10" velocity="2"/>
    </joint>
  </xacro:macro>
</robot>
