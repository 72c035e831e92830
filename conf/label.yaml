# flint label: labels from driving for every strategy chosen, over a dataset of logs.
# Top-level options, their defaults and docs: flint.plugins.commands.label.LabelOptions
# (flint label --help lists them and every strategy's options).
defaults:
  - /schema/command/label@_here_
  - source: bag
  - backbone: efficientnet_lite0
  - executor: local
  - strategy: [traj]
  - _self_

# The strategies' segmenters (strategy.sam3.segmenter=oracle|sam3) are built from the registry;
# configure the one named with +segmenter=<name> segmenter.<option>=..., e.g.
#   +segmenter=sam3 segmenter.model_dir=~/models/sam3
