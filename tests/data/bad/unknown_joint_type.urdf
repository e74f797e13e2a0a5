<?xml version="1.0"?>
<!-- A joint type misspelled ("revolut"): no such joint type. -->
<robot name="typo">
  <link name="base"/>
  <link name="arm"/>
  <joint name="elbow" type="revolut">
    <parent link="base"/>
    <child link="arm"/>
    <axis xyz="0 1 0"/>
  </joint>
</robot>
