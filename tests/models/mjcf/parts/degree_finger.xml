<!-- Included from parts/degree_arm.xml; the path is relative to the main model's directory. -->
<mujoco>
  <body name="inc_finger" pos="0.1 0 0" zaxis="0 0 -1">
    <geom/>
    <joint name="inc_finger_j" type="hinge" axis="0 1 0" ref="45"/>
    <site name="inc_tip" pos="0.03 0 0" zaxis="1 0 0"/>
  </body>
</mujoco>
