# flint eval zero-shot heads=[...] data=<RELLIS-3D folder>: pixel metrics of trained heads.
# Options, defaults and their docs: flint.plugins.commands.evaluate.ZeroShotOptions.
defaults:
  - /schema/command/eval_zero_shot@_here_
  - backbone: efficientnet_lite0
  - executor: local
  - _self_
