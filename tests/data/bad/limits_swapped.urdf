<?xml version="1.0"?>
<!-- A revolute joint whose <limit> has lower above upper (kinid refuses it at load). -->
<robot name="limits_swapped">
  <link name="base"/>
  <link name="arm"/>
  <joint name="elbow" type="revolute">
    <parent link="base"/>
    <child link="arm"/>
    <origin xyz="0 0 0.3"/>
    <axis xyz="0 1 0"/>
    <limit lower="1.5" upper="-1.5" effort="1" velocity="1"/>
  </joint>
</robot>
