<?xml version="1.0"?>
<robot name="broken" xmlns:xacro="http://www.ros.org/wiki/xacro">
  <link name="base">
  <link name="tip"/>
</robot>
