<?xml version="1.0"?>
<package format="2">
  <name>thor</name>
  <version>0.1.0</version>
  <description>THOR humanoid (simplified geometry) for thor_drake.</description>
  <maintainer email="dev@thor-drake.invalid">thor_drake developers</maintainer>
  <license>BSD-3-Clause</license>
</package>
