<?xml version="1.0"?>
<package format="3">
  <name>kinid_gripper</name>
  <version>0.1.0</version>
  <description>A gripper macro for kinid's xacro tests.</description>
  <maintainer email="kinid@example.com">kinid</maintainer>
  <license>MIT</license>
</package>
