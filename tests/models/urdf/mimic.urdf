<?xml version="1.0"?>
<!-- A gripper: one actuated finger and two mimic fingers (gain and offset). -->
<robot name="gripper">
  <link name="palm"/>
  <link name="finger_a"/>
  <link name="finger_b"/>
  <link name="finger_c"/>
  <joint name="finger_a_joint" type="revolute">
    <parent link="palm"/><child link="finger_a"/>
    <origin xyz="0.02 0 0.05" rpy="0 0 0.1"/>
    <axis xyz="0 1 0"/>
    <limit lower="-1" upper="1" effort="1" velocity="1"/>
  </joint>
  <joint name="finger_b_joint" type="revolute">
    <parent link="palm"/><child link="finger_b"/>
    <origin xyz="-0.02 0 0.05" rpy="0 0 3.0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-1" upper="1" effort="1" velocity="1"/>
    <mimic joint="finger_a_joint" multiplier="-0.5" offset="0.1"/>
  </joint>
  <joint name="finger_c_joint" type="prismatic">
    <parent link="finger_a"/><child link="finger_c"/>
    <origin xyz="0 0 0.04"/>
    <axis xyz="0 0 1"/>
    <limit lower="0" upper="0.04" effort="1" velocity="1"/>
    <mimic joint="finger_a_joint" multiplier="0.02"/>
  </joint>
</robot>
