<?xml version="1.0"?>
<!-- Lets Drake resolve package://ssm_models/... to this directory, with no network. -->
<package format="2">
  <name>ssm_models</name>
  <version>0.1.0</version>
  <description>
    Primitive-geometry models of the ssm-testbed: a 7-axis under-slung robot
    (overhead linear rail plus a 6-axis arm) and its static workcell, after the
    NIST speed-and-separation-monitoring testbed of NISTIR 7851.
  </description>
  <maintainer email="maintainers@ssm-testbed.invalid">ssm-testbed maintainers</maintainer>
  <license>MIT</license>
</package>
