<!-- Radians, eulerseq XYZ, free joints (<freejoint> and type="free", one inside a frame),
     axisangle/xyaxes/zaxis/unnormalised quat, ball and slide joints, joint-equality couplings. -->
<mujoco model="radian_free">
  <compiler angle="radian" eulerseq="XYZ"/>
  <default>
    <geom type="box" size="0.02 0.03 0.04"/>
  </default>
  <worldbody>
    <body name="floating" pos="0.1 0.2 0.5" euler="0.1 0.2 0.3">
      <freejoint name="root"/>
      <geom/>
      <body name="b1" pos="0.1 0 0" axisangle="1 1 0 0.7">
        <geom/>
        <joint name="h1" axis="0 0 2" pos="0.01 -0.02 0.03" ref="0.3" range="-2 2"/>
        <body name="b2" pos="0 0.1 0" xyaxes="1 1 0 -0.5 1 1">
          <geom/>
          <joint name="h2" axis="1 0 0" ref="-0.2"/>
          <joint name="s2" type="slide" axis="0 1 0" pos="0.5 0 0" ref="0.05" range="-0.1 0.1"/>
          <site name="b2_site" zaxis="0 0 -1" pos="0.01 0 0"/>
          <site name="b2_site2" class="main"
                fromto="0 0 0 0.1 0.2 0.3" type="capsule" size="0.01"/>
        </body>
        <body name="coupled" pos="0 0 0.1" euler="0.4 0.5 -0.6">
          <geom/>
          <joint name="h3" axis="0 1 0" ref="0.1"/>
        </body>
      </body>
    </body>
    <frame pos="0 1 0" quat="1 0 0 1">
      <body name="floating2" pos="0.2 0 0.3" quat="2 0 1 0">
        <joint type="free" name="root2"/>
        <geom/>
        <body name="ballchild" pos="0.05 0 0">
          <geom/>
          <joint name="ball2" type="ball" pos="0 0 0.01"/>
          <site name="ballsite" euler="0.5 -0.4 0.3"/>
        </body>
      </body>
    </frame>
    <body name="fixed_body" pos="1 1 1" euler="1 2 3">
      <geom/>
      <site name="fixed_site"/>
    </body>
  </worldbody>
  <equality>
    <joint joint1="h3" joint2="h1" polycoef="0.05 -0.7 0 0 0"/>
    <joint joint1="s2" joint2="h2" polycoef="0.01 0.5 0.1 0 0"/>
  </equality>
</mujoco>
