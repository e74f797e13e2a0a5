<?xml version="1.0"?>
<robot name="mesh" xmlns:xacro="http://www.ros.org/wiki/xacro">
  <link name="base">
    <visual>
      <geometry>
        <mesh filename="package://kinid_no_such_meshes/meshes/base.stl"/>
      </geometry>
    </visual>
  </link>
</robot>
