# @package sink.dds
# ROS 2 topics over plain DDS (cyclonedds, no ROS install): /flint/costmap latched for Nav2's
# StaticLayer, the traversability overlay, all-unknown grids once no estimate came for max_age_s.
name: dds
costmap_topic: /flint/costmap
overlay_topic: /flint/traversability
# Overlay image width in pixels (aspect kept, never enlarged; 0 = the camera's).
overlay_width: 640
max_age_s: 1.0
domain_id: ${oc.env:ROS_DOMAIN_ID,0}
