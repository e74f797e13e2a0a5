<?xml version="1.0"?>
<robot name="nopkg" xmlns:xacro="http://www.ros.org/wiki/xacro">
  <link name="base"/>
  <xacro:include filename="$(find kinid_no_such_package)/urdf/arm.xacro"/>
</robot>
