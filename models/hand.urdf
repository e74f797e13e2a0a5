<?xml version="1.0"?>
<!-- A 7-DOF human hand (right hand): index finger (MCP, PIP and DIP flexion) and thumb (two-axis CMC
     saddle joint, MCP and IP flexion). Root frame ZF_MCP sits at the base of the index metacarpal:
     x radial (towards the thumb), y distal (along the metacarpal), z dorsal. In the zero pose every
     frame is parallel to the root frame. Lengths in metres, limits in radians; numbers are our own. -->
<robot name="hand">
  <!-- index metacarpal, fixed to the world -->
  <link name="ZF_MCP">
    <visual>
      <origin xyz="0 0.033 0.001" rpy="-1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.006" length="0.066"/></geometry>
    </visual>
  </link>

  <!-- thumb: trapeziometacarpal (CMC) joint, flexion-extension axis in the trapezium -->
  <link name="DAU_CMC"/>
  <joint name="ZF_MCP_to_DAU_CMC" type="revolute">
    <parent link="ZF_MCP"/>
    <child link="DAU_CMC"/>
    <origin xyz="0.021 -0.003 -0.013" rpy="0 0 0"/>
    <axis xyz="0.8 -0.5 0.2"/>
    <limit lower="-0.35" upper="0.7" effort="1" velocity="5"/>
  </joint>

  <!-- thumb metacarpal; CMC abduction-adduction axis, 5 mm from the flexion axis -->
  <link name="DAU_MCP">
    <visual>
      <origin xyz="0.012 0.0165 -0.008" rpy="0 0 0"/>
      <geometry><sphere radius="0.008"/></geometry>
    </visual>
  </link>
  <joint name="DAU_CMC_to_DAU_MCP" type="revolute">
    <parent link="DAU_CMC"/>
    <child link="DAU_MCP"/>
    <origin xyz="0.002 0.004 -0.002" rpy="0 0 0"/>
    <axis xyz="0.1 -0.4 -0.9"/>
    <limit lower="-0.3" upper="0.8" effort="1" velocity="5"/>
  </joint>

  <!-- thumb proximal phalanx (MCP flexion), 44 mm along the metacarpal -->
  <link name="DAU_PIP">
    <visual>
      <origin xyz="0.0085 0.012 -0.006" rpy="0 0 0"/>
      <geometry><sphere radius="0.007"/></geometry>
    </visual>
  </link>
  <joint name="DAU_MCP_to_DAU_PIP" type="revolute">
    <parent link="DAU_MCP"/>
    <child link="DAU_PIP"/>
    <origin xyz="0.024 0.033 -0.016" rpy="0 0 0"/>
    <axis xyz="0.78 -0.56 0.12"/>
    <limit lower="-0.2" upper="1.0" effort="1" velocity="5"/>
  </joint>

  <!-- thumb distal phalanx (IP flexion), 32 mm along the proximal phalanx -->
  <link name="DAU_DIP">
    <visual>
      <origin xyz="0.0065 0.0095 -0.005" rpy="0 0 0"/>
      <geometry><sphere radius="0.006"/></geometry>
    </visual>
  </link>
  <joint name="DAU_PIP_to_DAU_DIP" type="revolute">
    <parent link="DAU_PIP"/>
    <child link="DAU_DIP"/>
    <origin xyz="0.017 0.024 -0.012" rpy="0 0 0"/>
    <axis xyz="0.74 -0.62 0.1"/>
    <limit lower="-0.35" upper="1.4" effort="1" velocity="5"/>
  </joint>

  <!-- thumb tip, 25 mm along the distal phalanx -->
  <link name="DAU_TIP"/>
  <joint name="DAU_DIP_to_DAU_TIP" type="fixed">
    <parent link="DAU_DIP"/>
    <child link="DAU_TIP"/>
    <origin xyz="0.013 0.019 -0.01" rpy="0 0 0"/>
  </joint>

  <!-- index proximal phalanx (MCP flexion; positive flexes towards the palm) -->
  <link name="ZF_PIP2">
    <visual>
      <origin xyz="0.00075 0.0225 -0.0005" rpy="-1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.007" length="0.045"/></geometry>
    </visual>
  </link>
  <joint name="ZF_MCP_to_ZF_PIP2" type="revolute">
    <parent link="ZF_MCP"/>
    <child link="ZF_PIP2"/>
    <origin xyz="0 0.066 0.002" rpy="0 0 0"/>
    <axis xyz="-0.99 0.08 -0.1"/>
    <limit lower="-0.35" upper="1.57" effort="1" velocity="5"/>
  </joint>

  <!-- index middle phalanx (PIP flexion), 45 mm along the proximal phalanx -->
  <link name="ZF_PIP1">
    <visual>
      <origin xyz="0.0005 0.0125 -0.00025" rpy="-1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.0065" length="0.025"/></geometry>
    </visual>
  </link>
  <joint name="ZF_PIP2_to_ZF_PIP1" type="revolute">
    <parent link="ZF_PIP2"/>
    <child link="ZF_PIP1"/>
    <origin xyz="0.0015 0.045 -0.001" rpy="0 0 0"/>
    <axis xyz="-0.99 0.1 -0.06"/>
    <limit lower="0" upper="1.9" effort="1" velocity="5"/>
  </joint>

  <!-- index distal phalanx (DIP flexion), 25 mm along the middle phalanx -->
  <link name="ZF_DIP">
    <visual>
      <origin xyz="0.00025 0.01 -0.001" rpy="-1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.006" length="0.02"/></geometry>
    </visual>
  </link>
  <joint name="ZF_PIP1_to_ZF_DIP" type="revolute">
    <parent link="ZF_PIP1"/>
    <child link="ZF_DIP"/>
    <origin xyz="0.001 0.025 -0.0005" rpy="0 0 0"/>
    <axis xyz="-0.98 0.12 -0.05"/>
    <limit lower="-0.17" upper="1.4" effort="1" velocity="5"/>
  </joint>

  <!-- index tip, 20 mm along the distal phalanx -->
  <link name="ZF_TIP"/>
  <joint name="ZF_DIP_to_ZF_TIP" type="fixed">
    <parent link="ZF_DIP"/>
    <child link="ZF_TIP"/>
    <origin xyz="0.0005 0.02 -0.002" rpy="0 0 0"/>
  </joint>
</robot>
