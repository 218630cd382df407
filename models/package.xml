<?xml version="1.0"?>
<package format="2">
  <name>drake_vio</name>
  <version>0.1.0</version>
  <description>
    Models for drake-vio: a 6R long-reach hydraulic manipulator (HIAB XS 031
    crane geometry plus slew and a roll-pitch-roll wrist) with tool, IMU and
    camera frames.
  </description>
  <maintainer email="drake-vio@example.invalid">drake-vio developers</maintainer>
  <license>BSD-3-Clause</license>
  <export/>
</package>
