<?xml version="1.0"?>
<!-- A URDF cut off mid-file (an editor crash, a failed copy): not well-formed XML. -->
<robot name="cut">
  <link name="base"/>
  <link name="arm"/>
  <joint name="elbow" type="revolute">
    <parent link="base"/>
