# flint hltm fit: the human-labelled baseline head from a bag with a label image per frame.
# Options, defaults and their docs: flint_hltm.fit.HltmFitOptions (flint hltm fit --help).
defaults:
  - /schema/command/hltm_fit@_here_
  - source: bag
  - backbone: efficientnet_lite0
  - _self_

source:
  # name -> topic of the per-pixel label image (mono8); the simulator records /gt/traversable
  ground_truth_topics:
    label: /gt/traversable
