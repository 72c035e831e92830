# flint eval driven-cost heads=[...] data=<logs>: the driven-cost percentile of trained heads.
# Options, defaults and their docs: flint.plugins.commands.evaluate.DrivenCostOptions.
defaults:
  - /schema/command/eval_driven_cost@_here_
  - source: bag
  - backbone: efficientnet_lite0
  - executor: local
  - costmap: default
  - _self_
