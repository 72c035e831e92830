# @package sink.mcap
# A rosbag2 directory (metadata.yaml + .mcap) that ros2 bag and Foxglove open.
name: mcap
path: ${out}/costmap_bag
costmap_topic: /flint/costmap
overlay_topic: /flint/traversability
overlay_every: 1
# Overlay image width in pixels (aspect kept, never enlarged; 0 = the camera's).
overlay_width: 640
labels_topic: /flint/labels
overwrite: false
odom_frame: odom
base_frame: base_link
