# flint sim preview world=<biome> seed=<n> out=<sheet.png>
# Options, defaults and their docs: flint_sim.config.PreviewConfig (flint sim preview --help).
defaults:
  - /schema/command/sim_preview@_here_
  - world: forest
  - _self_
