# A live camera over plain DDS (cyclonedds, no ROS install), on the ROS_DOMAIN_ID of the shell.
# Every other option and its default: flint.io.dds (flint run --help).
defaults:
  - /schema/source/dds@_here_
  - _self_

domain_id: ${oc.env:ROS_DOMAIN_ID,0}
