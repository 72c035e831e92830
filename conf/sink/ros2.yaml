# @package sink.ros2
# ROS 2 topics through rclpy (source ROS 2 Jazzy first): /flint/costmap latched for Nav2's
# StaticLayer, the traversability overlay, all-unknown grids once no estimate came for max_age_s.
name: ros2
costmap_topic: /flint/costmap
overlay_topic: /flint/traversability
# Overlay image width in pixels (aspect kept, never enlarged; 0 = the camera's).
overlay_width: 640
max_age_s: 1.0
node_name: flint
