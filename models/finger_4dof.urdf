<?xml version="1.0"?>
<!-- A right index finger with four joints: MCP abduction-adduction (+-15 deg about a roughly
     dorsal-palmar axis) and, 3 mm distal of it, MCP flexion (0..90 deg), then PIP (0..100 deg) and
     DIP (0..80 deg) flexion. mcp_abduction_link is an untracked intermediate body; metacarpal,
     proximal, middle and distal are the tracked segments. Root frame at the base of the index
     metacarpal: x radial (towards the thumb), y distal (along the metacarpal), z dorsal; positive
     flexion bends towards the palm. Segment lengths: metacarpal 66 mm, proximal phalanx 45 mm,
     middle 25 mm, distal 20 mm; every axis is tilted 3.5-5 deg from the ideal one. Metres and
     radians; numbers are our own. -->
<robot name="finger_4dof">
  <!-- index metacarpal (the tracked root segment) -->
  <link name="metacarpal">
    <visual>
      <origin xyz="0 0.033 0.001" rpy="-1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.006" length="0.066"/></geometry>
    </visual>
  </link>

  <!-- MCP abduction: axis roughly dorsal-palmar through the metacarpal head (untracked link) -->
  <link name="mcp_abduction_link"/>
  <joint name="mcp_abduction" type="revolute">
    <parent link="metacarpal"/>
    <child link="mcp_abduction_link"/>
    <origin xyz="0.001 0.066 0.002" rpy="0 0 0"/>
    <axis xyz="0.05 -0.035 0.998"/>
    <limit lower="-0.2617993877991494" upper="0.2617993877991494" effort="1" velocity="5"/>
  </joint>

  <!-- proximal phalanx (MCP flexion), axis radial-ulnar, 3 mm distal and 1 mm palmar -->
  <link name="proximal">
    <visual>
      <origin xyz="0.00075 0.0225 -0.0005" rpy="-1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.007" length="0.045"/></geometry>
    </visual>
  </link>
  <joint name="mcp_flexion" type="revolute">
    <parent link="mcp_abduction_link"/>
    <child link="proximal"/>
    <origin xyz="0 0.003 -0.001" rpy="0 0 0"/>
    <axis xyz="-0.996 0.06 -0.065"/>
    <limit lower="0" upper="1.5707963267948966" effort="1" velocity="5"/>
  </joint>

  <!-- middle phalanx (PIP flexion), 45 mm along the proximal phalanx -->
  <link name="middle">
    <visual>
      <origin xyz="0.0005 0.0125 -0.00025" rpy="-1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.0065" length="0.025"/></geometry>
    </visual>
  </link>
  <joint name="pip" type="revolute">
    <parent link="proximal"/>
    <child link="middle"/>
    <origin xyz="0.0015 0.045 -0.001" rpy="0 0 0"/>
    <axis xyz="-0.997 -0.045 0.06"/>
    <limit lower="0" upper="1.7453292519943295" effort="1" velocity="5"/>
  </joint>

  <!-- distal phalanx (DIP flexion), 25 mm along the middle phalanx; tip 20 mm further -->
  <link name="distal">
    <visual>
      <origin xyz="0.00025 0.01 -0.001" rpy="-1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.006" length="0.02"/></geometry>
    </visual>
  </link>
  <joint name="dip" type="revolute">
    <parent link="middle"/>
    <child link="distal"/>
    <origin xyz="0.001 0.025 -0.0005" rpy="0 0 0"/>
    <axis xyz="-0.995 0.07 0.05"/>
    <limit lower="0" upper="1.3962634015954636" effort="1" velocity="5"/>
  </joint>
</robot>
