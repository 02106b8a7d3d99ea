<?xml version="1.0"?>
<!-- Lets Drake resolve package://picking_models/... URIs:
     parser.package_map().AddPackageXml("<repo>/models/package.xml"). -->
<package format="2">
  <name>picking_models</name>
  <version>0.1.0</version>
  <description>Robot (Franka Panda arm and hand), wrist camera (RealSense D415), bin and table models
    for the picking project, written from published figures.</description>
  <maintainer email="maintainers@example.com">picking maintainers</maintainer>
  <license>MIT</license>
</package>
