<!-- A right knee with two hinges (femur -> tibia): flexion about the epicondylar axis, then internal-
     external rotation of the tibia about its long axis, which passes 1.5 cm anterior and 1 cm medial
     of the flexion axis (through the medial tibial plateau). knee_link is an untracked intermediate
     body. Femur frame at the hip centre: x anterior, y left (medial), z up. Metres and radians. -->
<mujoco model="knee_2dof">
  <compiler angle="radian"/>
  <default>
    <joint type="hinge" limited="true" damping="0.5"/>
    <geom type="capsule" density="1900"/>
  </default>
  <worldbody>
    <body name="femur" pos="0 0 0.9">
      <geom name="femur_shaft" fromto="0 0 -0.02 0.004 -0.006 -0.4" size="0.015"/>
      <body name="knee_link" pos="0.004 -0.006 -0.425">
        <joint name="knee_flexion" axis="0.03 0.998 0.05" range="0 2.0943951023931953"/>
        <geom name="knee_condyles" type="sphere" size="0.02"/>
        <body name="tibia" pos="0 0 -0.015">
          <joint name="knee_rotation" pos="0.015 0.01 0" axis="0.02 -0.01 1"
                 range="-0.2617993877991494 0.2617993877991494"/>
          <geom name="tibia_shaft" fromto="0.006 0.004 -0.01 0.004 0.002 -0.38" size="0.013"/>
        </body>
      </body>
    </body>
  </worldbody>
</mujoco>
