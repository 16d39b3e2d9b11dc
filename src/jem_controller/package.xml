<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>jem_controller</name>
  <version>0.1.0</version>
  <description>Path tracking with vibration suppression (vsc), reactionless motion (rmc) and momentum conservation (mcc) for JEM-RMS/SFA, the det A switching supervisor and the controller node.</description>
  <maintainer email="maintainers@jem-rms-sfa.invalid">JEM-RMS/SFA control suite maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>jem_msgs_py</exec_depend>
  <exec_depend>jem_description</exec_depend>
  <exec_depend>jem_core</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>pinocchio</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
