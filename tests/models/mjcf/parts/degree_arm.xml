<!-- Included from degree_features.xml inside body "base" (childclass "arm" applies here). -->
<mujoco>
  <body name="inc_upper" pos="0 0 0.2" euler="5 10 15">
    <geom/>
    <joint name="inc_shoulder" pos="0 0 -0.02" ref="10"/>
    <include file="parts/degree_finger.xml"/>
  </body>
</mujoco>
