# flint run: frames from a source → backbone (once per frame) → every head → IPM → sinks.
defaults:
  - source: bag
  - backbone: efficientnet_lite0
  - costmap: default
  - sink: [mcap]
  - _self_

# Heads to run, added with +head=<name> (several at once: +head=[traj,stego]).
head: {}
# Label strategies to preview on the stream (optional), added with +strategy=<name>.
strategy: {}
# Output folder of this run (sinks write below it, plus summary.json).
out: runs/${now:%Y%m%d-%H%M%S}
# Frames per backbone pass when replaying (live sources always use 1).
batch_size: 1
# Stop after this many frames (0 = all).
max_frames: 0
# Precision of the fused MLP heads: fp32; bf16 (2.5-3x faster on CPUs with AMX or
# AVX512-BF16, probabilities within ~0.002; much slower elsewhere); auto = bf16 where this CPU
# has those bf16 units, else fp32. See docs/speed.md.
head_precision: auto
# Decode this many frames ahead on a second thread (replay only; 0 = off).
prefetch: 0
# Run heads, IPM and sinks of frame i on a second thread while the backbone encodes frame i+1
# (a win with backbone.runtime=openvino_bf16; see docs/speed.md).
overlap: false
# torch intra-op threads (0 = torch's default).
threads: 0
# Show a progress bar.
progress: true
log_level: INFO
