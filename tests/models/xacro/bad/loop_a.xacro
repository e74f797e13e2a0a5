<?xml version="1.0"?>
<robot name="loop" xmlns:xacro="http://www.ros.org/wiki/xacro">
  <link name="base"/>
  <xacro:include filename="loop_b.xacro"/>
</robot>
