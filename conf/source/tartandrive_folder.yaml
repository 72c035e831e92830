# A TartanDrive 2.0 run in its per-modality folder layout (kitti/all_topics/<run>/): the
# `tartandrive` source with its defaults (flint/io/tartandrive.py). Select with
# source=tartandrive_folder source.root=<run folder>.
defaults:
  - /schema/source/tartandrive@_here_
  - _self_
