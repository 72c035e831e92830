# @package sink.png
# Pictures (traversability overlay beside the costmap) inside the run's out folder. Every other
# option and its default: flint.io.png_sink (flint run --help).
defaults:
  - /schema/sink/png@_here_
  - _self_

path: ${out}/pictures
