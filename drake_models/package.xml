<?xml version="1.0"?>
<!-- DigiTact's own Drake models. Drake reserves the name drake_models for its
     remote model collection, so ours is registered as digitact_models. -->
<package format="2">
  <name>digitact_models</name>
  <version>0.1.0</version>
  <description>KUKA LBR iiwa 14 and the DigiTact touchpad, written from the parameter table in this folder.</description>
  <maintainer email="dev@digitact.invalid">DigiTact developers</maintainer>
  <license>Apache-2.0</license>
</package>
