# Chapter 2 rig: flat ground, then a plane sloping down at 8.58 deg from 0.5 m ahead.
generator: incline
params:
  theta_deg: 8.58
  start: 0.5
