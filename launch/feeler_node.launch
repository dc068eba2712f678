<!-- feeler_node on live topics or on `rosbag play clock:=...`.
     roslaunch feeler feeler_node.launch config:=/path/to/bluerov2_antenna.yaml
     (ROS_PACKAGE_PATH must contain the feeler source tree, whose package.xml
     names the package, and feeler_node must be built under it, in build/). -->
<launch>
  <arg name="config" default="$(find feeler)/data/config/bluerov2_antenna.yaml"/>
  <arg name="use_sim_time" default="false"/>  <!-- true with rosbag play -\-clock -->
  <arg name="map_dir" default="$(env HOME)/feeler_map"/>
  <param name="/use_sim_time" value="$(arg use_sim_time)"/>
  <node pkg="feeler" type="feeler_node" name="feeler_node" output="screen" required="true">
    <rosparam command="load" file="$(find feeler)/launch/feeler_node.yaml"/>
    <param name="config" value="$(arg config)"/>
    <param name="map_dir" value="$(arg map_dir)"/>
  </node>
</launch>
