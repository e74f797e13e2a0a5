<!-- A right knee with three hinges (femur -> tibia), in the order of the Grood-Suntay joint
     coordinate system: flexion about the femoral epicondylar axis, varus-valgus (ab-adduction) about
     an antero-posterior floating axis 2 cm distal of it, and internal-external rotation about the
     tibial long axis, 1.2 cm anterior and 1 cm medial. knee_flexion_link and knee_varus_link are
     untracked intermediate bodies; the tibia frame has 3 deg of external tibial torsion. Femur frame
     at the hip centre: x anterior, y left (medial), z up. Metres, angles in degrees. -->
<mujoco model="knee_3dof">
  <compiler angle="degree"/>
  <default>
    <joint type="hinge" limited="true" damping="0.5"/>
    <geom type="capsule" density="1900"/>
  </default>
  <worldbody>
    <body name="femur" pos="0 0 0.9">
      <geom name="femur_shaft" fromto="0 0 -0.02 0.004 -0.006 -0.4" size="0.015"/>
      <body name="knee_flexion_link" pos="0.004 -0.006 -0.425">
        <joint name="knee_flexion" axis="0.03 0.998 0.05" range="0 120"/>
        <geom name="knee_condyles" type="sphere" size="0.02"/>
        <body name="knee_varus_link">
          <joint name="knee_varus" pos="0 0 -0.02" axis="1 0.02 -0.03" range="-6 6"/>
          <geom name="knee_plateau" type="sphere" pos="0 0 -0.02" size="0.012"/>
          <body name="tibia" pos="0 0 -0.025" euler="0 0 -3">
            <joint name="knee_rotation" pos="0.012 0.01 0" axis="0.02 -0.01 1" range="-15 15"/>
            <geom name="tibia_shaft" fromto="0.006 0.004 -0.01 0.004 0.002 -0.375" size="0.013"/>
          </body>
        </body>
      </body>
    </body>
  </worldbody>
</mujoco>
