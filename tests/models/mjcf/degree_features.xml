<!-- Degrees (MuJoCo's default angle unit), eulerseq zyx, nested default classes, childclass on
     bodies and frames, nested frames, nested includes, sites, unnamed bodies/joints/sites, hinge
     joints with pos and ref, slide, ball, several joints in one body, a joint inside a frame. -->
<mujoco model="degree_features">
  <compiler eulerseq="zyx" autolimits="true"/>
  <default>
    <joint damping="0.5" axis="0 1 0"/>
    <geom type="sphere" size="0.05" density="500"/>
    <site size="0.01" euler="10 0 0"/>
    <default class="arm">
      <joint axis="1 0 0" armature="0.01" range="-90 90"/>
      <site euler="0 20 0" pos="0.01 0 0"/>
      <default class="finger">
        <joint type="slide" axis="0 0 1" range="-0.1 0.1"/>
        <geom size="0.02"/>
      </default>
    </default>
    <default class="tilted">
      <geom type="capsule" size="0.02" fromto="0 0 0 0.1 0.05 0"/>
    </default>
  </default>
  <worldbody>
    <geom type="plane" size="1 1 0.1"/>
    <site name="world_site" pos="0.1 0.2 0.3" euler="10 20 30"/>
    <site pos="0 0 1"/>
    <frame pos="0.5 0 0" euler="0 0 45">
      <site name="world_frame_site" quat="0.9 0.1 0.2 0.3"/>
      <body name="base" pos="0 0.1 0.2" euler="30 -20 10" childclass="arm">
        <geom euler="10 20 30" pos="0.01 0 0"/>
        <joint name="base_yaw" type="hinge" axis="0 0 1" pos="0.05 0.02 0" ref="30" range="-120 120"/>
        <joint name="base_pitch" pos="0 0.03 0.01"/>
        <site name="base_site"/>
        <frame pos="0.1 0 0" axisangle="0 1 0 30">
          <frame euler="15 25 35" childclass="finger">
            <site name="nested_site" pos="0.02 0 0"/>
            <body name="slider" pos="0.05 0 0">
              <geom/>
              <joint name="slide_j" ref="0.02"/>
              <body pos="0.03 0 0" xyaxes="0 1 0 -1 0 0">
                <geom class="tilted"/>
                <joint class="main" axis="1 1 0" pos="0.01 0 0" springref="10"/>
                <site/>
              </body>
            </body>
          </frame>
        </frame>
        <include file="parts/degree_arm.xml"/>
      </body>
    </frame>
    <body name="ball_body" pos="0 -0.5 0.3" zaxis="0 1 1">
      <geom class="tilted"/>
      <joint name="ball_j" type="ball" pos="0.02 0 0" range="0 60"/>
      <body name="two_joints" pos="0.1 0 0" quat="0 0 0 1">
        <geom/>
        <joint name="tj_a" axis="1 0 0" pos="0.01 0.02 0" ref="-15"/>
        <frame euler="0 90 0" pos="0.01 0 0">
          <joint name="tj_b" axis="1 0 0" pos="0 0 0.02"/>
          <geom pos="0.02 0 0" euler="0 0 30"/>
          <geom class="tilted"/>
        </frame>
        <joint name="tj_c" type="slide" axis="0 1 1" ref="-0.01"/>
        <site/>
      </body>
    </body>
  </worldbody>
</mujoco>
