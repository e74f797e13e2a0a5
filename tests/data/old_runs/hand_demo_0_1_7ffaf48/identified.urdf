<?xml version='1.0' encoding='utf-8'?>
<robot name="hand">
  <link name="ZF_MCP">
    <visual>
      <origin xyz="0 0.033 0.001" rpy="-1.5707963267948966 0 0"/>
      <geometry>
        <cylinder radius="0.006" length="0.066"/>
      </geometry>
    </visual>
  </link>
  <link name="DAU_CMC__ZF_MCP_to_DAU_CMC"/>
  <link name="DAU_CMC"/>
  <link name="DAU_MCP__DAU_CMC_to_DAU_MCP"/>
  <link name="DAU_MCP">
    <visual>
      <origin xyz="0.012 0.0165 -0.008" rpy="0 0 0"/>
      <geometry>
        <sphere radius="0.008"/>
      </geometry>
    </visual>
  </link>
  <link name="DAU_PIP__DAU_MCP_to_DAU_PIP"/>
  <link name="DAU_PIP">
    <visual>
      <origin xyz="0.0085 0.012 -0.006" rpy="0 0 0"/>
      <geometry>
        <sphere radius="0.007"/>
      </geometry>
    </visual>
  </link>
  <link name="DAU_DIP__DAU_PIP_to_DAU_DIP"/>
  <link name="DAU_DIP">
    <visual>
      <origin xyz="0.0065 0.0095 -0.005" rpy="0 0 0"/>
      <geometry>
        <sphere radius="0.006"/>
      </geometry>
    </visual>
  </link>
  <link name="DAU_TIP"/>
  <link name="ZF_PIP2__ZF_MCP_to_ZF_PIP2"/>
  <link name="ZF_PIP2">
    <visual>
      <origin xyz="0.00075 0.0225 -0.0005" rpy="-1.5707963267948966 0 0"/>
      <geometry>
        <cylinder radius="0.007" length="0.045"/>
      </geometry>
    </visual>
  </link>
  <link name="ZF_PIP1__ZF_PIP2_to_ZF_PIP1"/>
  <link name="ZF_PIP1">
    <visual>
      <origin xyz="0.0005 0.0125 -0.00025" rpy="-1.5707963267948966 0 0"/>
      <geometry>
        <cylinder radius="0.0065" length="0.025"/>
      </geometry>
    </visual>
  </link>
  <link name="ZF_DIP__ZF_PIP1_to_ZF_DIP"/>
  <link name="ZF_DIP">
    <visual>
      <origin xyz="0.00025 0.01 -0.001" rpy="-1.5707963267948966 0 0"/>
      <geometry>
        <cylinder radius="0.006" length="0.02"/>
      </geometry>
    </visual>
  </link>
  <link name="ZF_TIP"/>
  <link name="ZF_MCP__tracker"/>
  <link name="ZF_PIP2__tracker"/>
  <link name="ZF_PIP1__tracker"/>
  <link name="ZF_DIP__tracker"/>
  <link name="DAU_MCP__tracker"/>
  <link name="DAU_PIP__tracker"/>
  <link name="DAU_DIP__tracker"/>
  <joint name="ZF_MCP_to_DAU_CMC" type="revolute">
    <origin xyz="0.019866008507878962 -0.005555010207105521 -0.01449945649096488" rpy="0 0 0"/>
    <parent link="ZF_MCP"/>
    <child link="DAU_CMC__ZF_MCP_to_DAU_CMC"/>
    <axis xyz="0.8346817918315508 -0.502599989406685 0.22516562133965312"/>
    <limit lower="-0.35" upper="0.7" effort="1" velocity="5"/>
  </joint>
  <joint name="DAU_CMC__tail" type="fixed">
    <origin xyz="0.0011339914921210392 0.0025550102071055206 0.0014994564909648813" rpy="0 0 0"/>
    <parent link="DAU_CMC__ZF_MCP_to_DAU_CMC"/>
    <child link="DAU_CMC"/>
  </joint>
  <joint name="DAU_CMC_to_DAU_MCP" type="revolute">
    <origin xyz="-0.007091172042590023 0.005855870216046416 -0.0036676594431229157" rpy="0 0 0"/>
    <parent link="DAU_CMC"/>
    <child link="DAU_MCP__DAU_CMC_to_DAU_MCP"/>
    <axis xyz="0.11987158634067017 -0.271019154081661 -0.9550808452215092"/>
    <limit lower="-0.3" upper="0.8" effort="1" velocity="5"/>
  </joint>
  <joint name="DAU_MCP__tail" type="fixed">
    <origin xyz="0.009091172042590023 -0.0018558702160464155 0.0016676594431229157" rpy="0 0 0"/>
    <parent link="DAU_MCP__DAU_CMC_to_DAU_MCP"/>
    <child link="DAU_MCP"/>
  </joint>
  <joint name="DAU_MCP_to_DAU_PIP" type="revolute">
    <origin xyz="0.01433824092707766 0.0354129158853292 -0.019993159396148805" rpy="0 0 0"/>
    <parent link="DAU_MCP"/>
    <child link="DAU_PIP__DAU_MCP_to_DAU_PIP"/>
    <axis xyz="0.75322716591621 -0.6574418991029661 -0.020469143355787613"/>
    <limit lower="-0.2" upper="1.0" effort="1" velocity="5"/>
  </joint>
  <joint name="DAU_PIP__tail" type="fixed">
    <origin xyz="0.00966175907292234 -0.002412915885329201 0.003993159396148805" rpy="0 0 0"/>
    <parent link="DAU_PIP__DAU_MCP_to_DAU_PIP"/>
    <child link="DAU_PIP"/>
  </joint>
  <joint name="DAU_PIP_to_DAU_DIP" type="revolute">
    <origin xyz="0.004449334028091804 0.032162849984914484 -0.014389886518974358" rpy="0 0 0"/>
    <parent link="DAU_PIP"/>
    <child link="DAU_DIP__DAU_PIP_to_DAU_DIP"/>
    <axis xyz="0.8252642740988875 -0.5646893135456673 0.00805338831544111"/>
    <limit lower="-0.35" upper="1.4" effort="1" velocity="5"/>
  </joint>
  <joint name="DAU_DIP__tail" type="fixed">
    <origin xyz="0.012550665971908197 -0.008162849984914485 0.002389886518974358" rpy="0 0 0"/>
    <parent link="DAU_DIP__DAU_PIP_to_DAU_DIP"/>
    <child link="DAU_DIP"/>
  </joint>
  <joint name="DAU_DIP_to_DAU_TIP" type="fixed">
    <origin xyz="0.013 0.019 -0.01" rpy="0 0 0"/>
    <parent link="DAU_DIP"/>
    <child link="DAU_TIP"/>
  </joint>
  <joint name="ZF_MCP_to_ZF_PIP2" type="revolute">
    <origin xyz="1.9090964085629073e-06 0.06600703794960425 0.0019875385746634475" rpy="0 0 0"/>
    <parent link="ZF_MCP"/>
    <child link="ZF_PIP2__ZF_MCP_to_ZF_PIP2"/>
    <axis xyz="-0.9908532426040687 0.08867756173783639 -0.10171598529845127"/>
    <limit lower="-0.35" upper="1.57" effort="1" velocity="5"/>
  </joint>
  <joint name="ZF_PIP2__tail" type="fixed">
    <origin xyz="-1.9090964085629073e-06 -7.037949604240145e-06 1.2461425336552418e-05" rpy="0 0 0"/>
    <parent link="ZF_PIP2__ZF_MCP_to_ZF_PIP2"/>
    <child link="ZF_PIP2"/>
  </joint>
  <joint name="ZF_PIP2_to_ZF_PIP1" type="revolute">
    <origin xyz="0.0014716772527296686 0.048075046544405524 -0.001111237811649823" rpy="0 0 0"/>
    <parent link="ZF_PIP2"/>
    <child link="ZF_PIP1__ZF_PIP2_to_ZF_PIP1"/>
    <axis xyz="-0.999897521741847 -0.011237048272169836 0.008869879403997067"/>
    <limit lower="0" upper="1.9" effort="1" velocity="5"/>
  </joint>
  <joint name="ZF_PIP1__tail" type="fixed">
    <origin xyz="2.8322747270331488e-05 -0.0030750465444055256 0.00011123781164982312" rpy="0 0 0"/>
    <parent link="ZF_PIP1__ZF_PIP2_to_ZF_PIP1"/>
    <child link="ZF_PIP1"/>
  </joint>
  <joint name="ZF_PIP1_to_ZF_DIP" type="revolute">
    <origin xyz="0.0010593743225234698 0.025160885322486875 -0.0009355775525801797" rpy="0 0 0"/>
    <parent link="ZF_PIP1"/>
    <child link="ZF_DIP__ZF_PIP1_to_ZF_DIP"/>
    <axis xyz="-0.9850458278439035 0.08392719577658103 0.1504690760800984"/>
    <limit lower="-0.17" upper="1.4" effort="1" velocity="5"/>
  </joint>
  <joint name="ZF_DIP__tail" type="fixed">
    <origin xyz="-5.9374322523469755e-05 -0.00016088532248687403 0.0004355775525801797" rpy="0 0 0"/>
    <parent link="ZF_DIP__ZF_PIP1_to_ZF_DIP"/>
    <child link="ZF_DIP"/>
  </joint>
  <joint name="ZF_DIP_to_ZF_TIP" type="fixed">
    <origin xyz="0.0005 0.02 -0.002" rpy="0 0 0"/>
    <parent link="ZF_DIP"/>
    <child link="ZF_TIP"/>
  </joint>
  <joint name="ZF_MCP__tracker__fixed" type="fixed">
    <origin xyz="-0.004538658589488126 0.0020969080537476224 -0.0021859323185016433" rpy="0.007562741233929619 0.10080723097606882 0.012509316482149918"/>
    <parent link="ZF_MCP"/>
    <child link="ZF_MCP__tracker"/>
  </joint>
  <joint name="ZF_PIP2__tracker__fixed" type="fixed">
    <origin xyz="-0.005104798091944732 0.002070545422142416 -0.0016609629097967039" rpy="0.00839834694914893 0.1005900562565919 0.01261059625784815"/>
    <parent link="ZF_PIP2"/>
    <child link="ZF_PIP2__tracker"/>
  </joint>
  <joint name="ZF_PIP1__tracker__fixed" type="fixed">
    <origin xyz="-0.00575382785293318 0.002083352878868906 -0.001393552324067208" rpy="-0.0004491934807158879 0.10072726953000265 0.011530942542287266"/>
    <parent link="ZF_PIP1"/>
    <child link="ZF_PIP1__tracker"/>
  </joint>
  <joint name="ZF_DIP__tracker__fixed" type="fixed">
    <origin xyz="-0.006091827426417484 0.002122680703754674 -0.001433837874826892" rpy="0.010691703238358679 0.09997885943989437 0.01106111609625235"/>
    <parent link="ZF_DIP"/>
    <child link="ZF_DIP__tracker"/>
  </joint>
  <joint name="DAU_MCP__tracker__fixed" type="fixed">
    <origin xyz="-0.006107874847931455 0.0025894933117941756 -0.003972041488962159" rpy="0.06772842491489987 0.05511812532523581 -0.005205014788371469"/>
    <parent link="DAU_MCP"/>
    <child link="DAU_MCP__tracker"/>
  </joint>
  <joint name="DAU_PIP__tracker__fixed" type="fixed">
    <origin xyz="-0.0067071664271788674 0.0035093710989136705 -0.0030359210032217796" rpy="0.05630305649070541 0.0650815358615854 -0.0054284364983981205"/>
    <parent link="DAU_PIP"/>
    <child link="DAU_PIP__tracker"/>
  </joint>
  <joint name="DAU_DIP__tracker__fixed" type="fixed">
    <origin xyz="-0.007296740331927594 0.004054783353186947 -0.002729194991207666" rpy="0.04804368449005995 0.07054099232350085 -0.0059930240860622845"/>
    <parent link="DAU_DIP"/>
    <child link="DAU_DIP__tracker"/>
  </joint>
</robot>
