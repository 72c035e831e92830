# @package strategy.example_corridor
# The option `+strategy=example_corridor`. Its options and defaults come from CorridorConfig
# (stored by FLINT as /schema/strategy/example_corridor); state here only what differs.
defaults:
  - /schema/strategy/example_corridor@_here_
  - _self_
