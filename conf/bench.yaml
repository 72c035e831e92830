# flint bench: per-stage latency of the per-frame path on synthetic frames (no bag needed).
# The heads are random (timing only). For DINOv3 without its weights: backbone.weights=random.
defaults:
  - backbone: efficientnet_lite0
  - costmap: default
  - sink: [mcap]
  - _self_

# Backbone runtimes to compare in one run, interleaved; the first is the baseline of the ratios
# (eager, compile, torch_bf16, onnxruntime, onnxruntime_int8, openvino, openvino_bf16, openvino_int8).
runtime: [eager]
# Intra-op thread counts to compare (0 = torch's default).
threads: [2]
# Frames decoded ahead on a second thread (0 = none), to compare.
prefetch: [0]
# Heads, IPM and sinks on a second thread while the backbone encodes the next frame, to compare.
overlap: [false]
# Random MLP heads on the shared backbone pass.
heads: 4
# Precision of the fused heads, as flint run's head_precision (fp32, bf16, auto).
head_precision: auto
# Backbone input [H, W] or [S]; [] = the backbone config's input_size.
resolution: []
# Frames per backbone pass.
batch: 1
# Untimed batches per variant first; then repeats x frames timed per variant.
warmup: 3
repeats: 5
frames: 20
# Synthetic camera images [H, W].
image_size: [720, 1280]
# How they arrive: jpeg (decoded every frame, as a CompressedImage topic), or raw bgr8 / rgb8.
frame_encoding: jpeg
# n of the n x n fp32 matmul that measures this machine's GFLOP/s.
matmul_size: 2048
# Frames on which every runtime's features are compared with fp32 eager (cosine >= 0.99).
cosine_frames: 2
# JSON report path ('' = print the table only).
out: ''
# Folder for the sinks' output and random weights ('' = a temporary folder, removed after).
scratch: ''
# Also profile the backbone (eager, and OpenVINO runtimes compared): ms, GFLOP/s per operator kind.
breakdown: false
progress: true
log_level: WARNING

sink:
  mcap:
    path: ${scratch}/costmap_bag
    overwrite: true
