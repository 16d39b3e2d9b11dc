<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>jem_core</name>
  <version>0.1.0</version>
  <description>Compiled core of the JEM-RMS/SFA control suite: the plant step and the controller step in C++ against Pinocchio, bound to Python (nanobind).</description>
  <maintainer email="maintainers@jem-rms-sfa.invalid">JEM-RMS/SFA control suite maintainers</maintainer>
  <license>Apache-2.0</license>

  <buildtool_depend>cmake</buildtool_depend>
  <build_depend>pinocchio</build_depend>
  <build_depend>python3-dev</build_depend>
  <exec_depend>pinocchio</exec_depend>
  <exec_depend>python3-numpy</exec_depend>

  <export>
    <build_type>cmake</build_type>
  </export>
</package>
