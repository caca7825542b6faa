<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>rl_agent</name>
  <version>0.1.0</version>
  <description>TEXPLORE and classic reinforcement-learning agents, and the ROS 2 agent node.</description>
  <maintainer email="dev@texplore-ros2.invalid">texplore-ros2 developers</maintainer>
  <license>BSD-3-Clause</license>

  <exec_depend>python3-numba</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>rl_common</exec_depend>
  <exec_depend>rl_msgs</exec_depend>

  <test_depend>python3-hypothesis</test_depend>
  <test_depend>python3-pytest</test_depend>
  <test_depend>python3-sklearn</test_depend>
  <test_depend>rl_env</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
