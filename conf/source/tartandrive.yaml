# Replay a TartanDrive 2.0 ROS 1 bag (CMU's Yamaha Viking ATV): the MultiSense's rectified left
# colour camera, super odometry for the pose and the camera mount from /tf_static. Where the
# names come from: flint/io/tartandrive.py. Select with source=tartandrive source.path=<run>_0.bag.
# Only what differs from the bag source's defaults (flint.io.bag_source) is listed.
defaults:
  - /schema/source/bag@_here_
  - _self_

image_topic: /multisense/left/image_rect_color
camera_info_topic: /multisense/left/image_rect_color/camera_info
# Super odometry as the 2023 recordings name it; later Yamaha stacks publish
# /superodometry/integrated_to_init (override source.odom_topic for those).
odom_topic: /integrated_to_init
base_frame: vehicle
# Super odometry's fixed frame, used only with odom_topic: "".
odom_frame: sensor_init
# image_rect_color is rectified: its camera is camera_info's P, without distortion.
rectified: true
# The vehicle frame sits ~1.94 m above the ground (camera ~1.8 m up, 0.14 m below the vehicle
# origin; not a published calibration: see flint/io/tartandrive.py). Check it for your runs.
ground_offset_m: 1.94
