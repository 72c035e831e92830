"""``flint arena``: the simulated Husky drives a route on FLINT's costmap, one head at a time.

Perception runs in lock-step with simulation time (results do not depend on the machine's
speed); a rolling odom costmap fuses the frames, the planner plugin plans on it towards the
route and pure pursuit drives. A simulated operator takes over at every intervention.
"""
