<?xml version="1.0"?>
<!-- kinid's xacro fixture: a macro, an include, arguments, $(find) and package:// meshes -->
<robot name="kinid_arm" xmlns:xacro="http://www.ros.org/wiki/xacro">
  <xacro:arg name="prefix" default=""/>
  <xacro:arg name="upper_length" default="0.3"/>
  <xacro:arg name="with_gripper" default="true"/>
  <xacro:property name="prefix" value="$(arg prefix)"/>
  <xacro:property name="upper" value="$(arg upper_length)"/>
  <xacro:include filename="$(find kinid_arm_description)/urdf/link.xacro"/>
  <xacro:include filename="$(find kinid_gripper)/gripper.xacro"/>

  <link name="${prefix}base_link"/>
  <xacro:arm_link prefix="${prefix}" name="shoulder" parent="${prefix}base_link"
                  xyz="0 0 0.1" length="0.1"/>
  <xacro:arm_link prefix="${prefix}" name="upper_arm" parent="${prefix}shoulder"
                  xyz="0 0 0.1" axis="0 1 0" length="${upper}"/>
  <xacro:arm_link prefix="${prefix}" name="forearm" parent="${prefix}upper_arm"
                  xyz="0.01 0 ${upper}" rpy="0 0 0.1" axis="0 1 0" length="0.25"/>
  <xacro:if value="$(arg with_gripper)">
    <xacro:gripper prefix="${prefix}" parent="${prefix}forearm"/>
  </xacro:if>
</robot>
