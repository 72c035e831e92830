# flint arena heads=[<name or checkpoint>,...] world=<biome> route=trail route_m=<m> seed=<n>
# Options, defaults and their docs: flint_sim.arena.command.ArenaOptions (flint arena --help).
defaults:
  - /schema/command/arena@_here_
  - world: forest
  - backbone: efficientnet_lite0
  - costmap: default
  - planner: mcp
  - executor: local
  - _self_

# Heads may also be added the way flint run takes them: +head=<name>.
head: {}
