<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>car_interface</name>
  <version>0.1.0</version>
  <description>Connects a car's sensor and pedal topics to a TEXPLORE agent, with a simulated car.</description>
  <maintainer email="dev@texplore-ros2.invalid">texplore-ros2 developers</maintainer>
  <license>BSD-3-Clause</license>

  <depend>std_msgs</depend>
  <depend>geometry_msgs</depend>
  <depend>builtin_interfaces</depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>rl_common</exec_depend>
  <exec_depend>rl_env</exec_depend>
  <exec_depend>rl_msgs</exec_depend>
  <exec_depend>rl_agent</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
