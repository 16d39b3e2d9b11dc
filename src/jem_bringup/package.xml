<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>jem_bringup</name>
  <version>0.1.0</version>
  <description>Bringup of the JEM-RMS/SFA suite: the paper's scenarios, the scenario runner jem_sim (ROS graph in lockstep, offline, hardware in the loop) and the launch file.</description>
  <maintainer email="maintainers@jem-rms-sfa.invalid">JEM-RMS/SFA control suite maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>jem_msgs_py</exec_depend>
  <exec_depend>jem_description</exec_depend>
  <exec_depend>jem_dynamics_sim</exec_depend>
  <exec_depend>jem_controller</exec_depend>
  <exec_depend>jem_core</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
