# @package sink.mcap
# A rosbag2 directory (metadata.yaml + .mcap) that ros2 bag and Foxglove open, inside the run's
# out folder. Every other option and its default: flint.io.rosbag2_sink (flint run --help).
defaults:
  - /schema/sink/mcap@_here_
  - _self_

path: ${out}/costmap_bag
