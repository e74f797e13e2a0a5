<?xml version="1.0"?>
<robot name="badurdf" xmlns:xacro="http://www.ros.org/wiki/xacro">
  <xacro:macro name="j" params="child">
    <joint name="j_${child}" type="revolute">
      <parent link="nowhere"/>
      <child link="${child}"/>
      <axis xyz="0 0 1"/>
    </joint>
  </xacro:macro>
  <link name="base"/>
  <link name="tip"/>
  <xacro:j child="tip"/>
</robot>
