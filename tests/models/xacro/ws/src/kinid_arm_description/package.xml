<?xml version="1.0"?>
<package format="3">
  <name>kinid_arm_description</name>
  <version>0.1.0</version>
  <description>A three-joint arm for kinid's xacro tests.</description>
  <maintainer email="kinid@example.com">kinid</maintainer>
  <license>MIT</license>
</package>
