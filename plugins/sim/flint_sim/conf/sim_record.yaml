# flint sim record world=<biome> seed=<n> duration=<s> out=<bag dir>
# Options, defaults and their docs: flint_sim.config.RecordConfig (flint sim record --help).
defaults:
  - /schema/command/sim_record@_here_
  - world: forest
  - _self_
