<!-- An MJCF hinge whose range has its lower end above its upper end. -->
<mujoco model="range_reversed">
  <worldbody>
    <body name="arm" pos="0 0 0.3">
      <joint name="elbow" type="hinge" axis="0 1 0" range="1.5 -1.5" limited="true"/>
      <geom type="capsule" size="0.02" fromto="0 0 0 0 0 0.3"/>
    </body>
  </worldbody>
</mujoco>
