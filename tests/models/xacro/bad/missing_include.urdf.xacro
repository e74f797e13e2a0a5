<?xml version="1.0"?>
<robot name="missing" xmlns:xacro="http://www.ros.org/wiki/xacro">
  <link name="base"/>
  <xacro:include filename="no_such_file.xacro"/>
</robot>
