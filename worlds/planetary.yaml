# The CSA Mars Emulation Terrain of p2at_met: 60 m x 120 m, ridges, a crater, outcrops, ramps, rocks.
generator: planetary
params:
  seed: 0
max_slope_deg: 30
