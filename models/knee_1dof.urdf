<?xml version="1.0"?>
<!-- A right knee as a single flexion hinge (femur -> tibia). The femur frame sits at the hip centre:
     x anterior, y left (medial for a right leg), z up. The flexion axis runs through the femoral
     epicondyles, tilted a few degrees from medio-lateral; positive flexion swings the tibia back.
     Metres and radians (flexion 0..120 deg); numbers are our own. -->
<robot name="knee_1dof">
  <link name="femur">
    <visual>
      <origin xyz="0 0 -0.21" rpy="0 0 0"/>
      <geometry><cylinder radius="0.015" length="0.4"/></geometry>
    </visual>
  </link>
  <link name="tibia">
    <visual>
      <origin xyz="0 0 -0.2" rpy="0 0 0"/>
      <geometry><cylinder radius="0.013" length="0.38"/></geometry>
    </visual>
  </link>
  <joint name="knee_flexion" type="revolute">
    <parent link="femur"/>
    <child link="tibia"/>
    <origin xyz="0.004 -0.006 -0.425" rpy="0 0 0"/>
    <axis xyz="0.03 0.998 0.05"/>
    <limit lower="0" upper="2.0943951023931953" effort="200" velocity="10"/>
  </joint>
</robot>
