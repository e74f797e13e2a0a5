<!-- A 7-DOF human hand (right hand), the same hand as hand.urdf in MJCF: index finger (MCP, PIP and
     DIP flexion) and thumb (two-axis CMC saddle joint, MCP and IP flexion). Root body ZF_MCP sits at
     the base of the index metacarpal: x radial, y distal, z dorsal. Metres and radians. -->
<mujoco model="hand">
  <compiler angle="radian"/>
  <default>
    <joint type="hinge" limited="true" damping="0.01" armature="0.0001"/>
    <geom type="capsule" density="1100" rgba="0.9 0.75 0.65 1"/>
  </default>
  <worldbody>
    <body name="ZF_MCP">
      <geom name="ZF_MCP_bone" fromto="0 0.004 0 0 0.062 0.002" size="0.006"/>

      <body name="DAU_CMC" pos="0.021 -0.003 -0.013">
        <joint name="ZF_MCP_to_DAU_CMC" axis="0.8 -0.5 0.2" range="-0.35 0.7"/>
        <geom name="DAU_CMC_trapezium" type="sphere" size="0.005"/>

        <body name="DAU_MCP" pos="0.002 0.004 -0.002">
          <joint name="DAU_CMC_to_DAU_MCP" axis="0.1 -0.4 -0.9" range="-0.3 0.8"/>
          <geom name="DAU_MCP_bone" fromto="0.002 0.003 -0.0015 0.022 0.03 -0.0145" size="0.007"/>

          <body name="DAU_PIP" pos="0.024 0.033 -0.016">
            <joint name="DAU_MCP_to_DAU_PIP" axis="0.78 -0.56 0.12" range="-0.2 1.0"/>
            <geom name="DAU_PIP_bone" fromto="0.0015 0.002 -0.001 0.0155 0.022 -0.011" size="0.0065"/>

            <body name="DAU_DIP" pos="0.017 0.024 -0.012">
              <joint name="DAU_PIP_to_DAU_DIP" axis="0.74 -0.62 0.1" range="-0.35 1.4"/>
              <geom name="DAU_DIP_bone" fromto="0.001 0.0015 -0.001 0.011 0.016 -0.0085" size="0.006"/>

              <body name="DAU_TIP" pos="0.013 0.019 -0.01">
                <geom name="DAU_TIP_pad" type="sphere" size="0.004"/>
              </body>
            </body>
          </body>
        </body>
      </body>

      <body name="ZF_PIP2" pos="0 0.066 0.002">
        <joint name="ZF_MCP_to_ZF_PIP2" axis="-0.99 0.08 -0.1" range="-0.35 1.57"/>
        <geom name="ZF_PIP2_bone" fromto="0 0.003 0 0.0015 0.042 -0.001" size="0.007"/>

        <body name="ZF_PIP1" pos="0.0015 0.045 -0.001">
          <joint name="ZF_PIP2_to_ZF_PIP1" axis="-0.99 0.1 -0.06" range="0 1.9"/>
          <geom name="ZF_PIP1_bone" fromto="0 0.003 0 0.001 0.022 -0.0005" size="0.0065"/>

          <body name="ZF_DIP" pos="0.001 0.025 -0.0005">
            <joint name="ZF_PIP1_to_ZF_DIP" axis="-0.98 0.12 -0.05" range="-0.17 1.4"/>
            <geom name="ZF_DIP_bone" fromto="0 0.003 0 0.0005 0.017 -0.0015" size="0.006"/>

            <body name="ZF_TIP" pos="0.0005 0.02 -0.002">
              <geom name="ZF_TIP_pad" type="sphere" size="0.004"/>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>
</mujoco>
