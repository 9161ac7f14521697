<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>lyapopt_tb3</name>
  <version>0.1.0</version>
  <description>
    Gradient-flow-approximation controller for a TurtleBot3 Burger with a Lyapunov function
    candidate chosen by lyapopt (lyapopt-tb3), and a simulated Burger for dry runs (lyapopt-tb3-sim).
    Needs the lyapopt Python package (pip install lyapopt from the repository root) in the
    Python that runs the nodes.
  </description>
  <maintainer email="lyapopt@example.invalid">lyapopt developers</maintainer>
  <license>MIT</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>nav_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
