# A flat 40 m floor (bubble_explore.sim.worlds.flat). Format: bubble_explore/sim/world_file.py.
generator: flat
params:
  size: 40.0
