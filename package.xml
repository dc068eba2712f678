<?xml version="1.0"?>
<!-- For roslaunch and rospack only (launch/feeler_node.launch): feeler builds
     with plain CMake, not catkin. -->
<package format="2">
  <name>feeler</name>
  <version>0.1.0</version>
  <description>Wall mapping by touch: the feeler library, CLI and ROS 1 node.</description>
  <maintainer email="feeler@example.org">feeler</maintainer>
  <license>BSD</license>
  <buildtool_depend>cmake</buildtool_depend>
  <depend>roscpp</depend>
  <depend>sensor_msgs</depend>
  <depend>geometry_msgs</depend>
  <depend>visualization_msgs</depend>
  <depend>diagnostic_msgs</depend>
  <depend>std_srvs</depend>
  <export><build_type>cmake</build_type></export>
</package>
