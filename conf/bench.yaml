# flint bench: per-stage latency of the per-frame path on synthetic frames (no bag needed).
# The heads are random (timing only). For DINOv3 without its weights: backbone.weights=random.
# Top-level options, their defaults and docs: flint.bench.options.BenchOptions (flint bench --help).
defaults:
  - /schema/command/bench@_here_
  - backbone: efficientnet_lite0
  - costmap: default
  - sink: [mcap]
  - _self_

sink:
  mcap:
    path: ${scratch}/costmap_bag
    overwrite: true
