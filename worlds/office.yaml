# The Jaguar experiment's floor (Figure 3.7): a corridor with six offices each side, doors, clutter.
generator: office
params:
  seed: 0
  n_offices: 6
starts:
  - [1.0, 0.0, 0.0]
