# The a100_dome setting: a 40 m gravel dome with gentle relief.
generator: dome
params:
  seed: 0
  diameter: 40.0
