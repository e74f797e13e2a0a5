<?xml version="1.0"?>
<robot name="param" xmlns:xacro="http://www.ros.org/wiki/xacro">
  <xacro:macro name="bar" params="name">
    <link name="${name}"/>
  </xacro:macro>
  <xacro:bar name="base" colour="red"/>
</robot>
