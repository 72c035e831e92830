# flint run: frames from a source → backbone (once per frame) → every head → IPM → sinks.
# Top-level options, their defaults and docs: flint.plugins.commands.run.RunOptions
# (flint run --help lists them and every plugin's options).
defaults:
  - /schema/command/run@_here_
  - source: bag
  - backbone: efficientnet_lite0
  - costmap: default
  - sink: [mcap]
  - _self_

# Heads to run, added with +head=<name> (several at once: +head=[traj,stego]).
head: {}
# Label strategies to preview on the stream (optional), added with +strategy=<name>.
strategy: {}
