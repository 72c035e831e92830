# Replay a ROS 1 .bag, a rosbag2 directory (MCAP or sqlite3) or a bare .mcap file.
name: bag
path: ???
image_topic: /camera/image_raw
camera_info_topic: /camera/camera_info
odom_topic: /odom
base_frame: base_link
odom_frame: odom
tolerance_s: 0.05
max_frames: 0
# Use every n-th image message (the others are not decoded).
every: 1
rectified: false
ground_offset_m: 0.0
ground_truth_topics: {}
