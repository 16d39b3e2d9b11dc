<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>jem_description</name>
  <version>0.1.0</version>
  <description>JEM-RMS/SFA robot description: the 12-joint URDF (JEM-RMS with the Small Fine Arm) and its Pinocchio loader with the structural checks, joint names and the paper's initial configuration.</description>
  <maintainer email="maintainers@jem-rms-sfa.invalid">JEM-RMS/SFA control suite maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>pinocchio</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
