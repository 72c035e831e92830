# flint hltm fit: the human-labelled baseline head from a bag with a label image per frame.
defaults:
  - source: bag
  - backbone: efficientnet_lite0
  - _self_

source:
  # name -> topic of the per-pixel label image (mono8); the simulator records /gt/traversable
  ground_truth_topics:
    label: /gt/traversable
# Label values in that image; any other value (sky, robot body, 255 = ignore) abstains.
labels:
  positive: 1
  negative: 0
  # A patch takes a label only when this fraction of its pixels agree.
  min_agreement: 0.75
# Fraction of the frames (the last ones, by time) held out for validation.
val_fraction: 0.15
train:
  epochs: 20
  lr: 1.0e-4
  weight_decay: 0.01
  batch_size: 256
  seed: 0
out: heads/hltm.safetensors
threads: 0
progress: true
