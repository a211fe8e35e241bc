# Chapter 2 rig (Table 2.1): flat ground, then a ramp of 5.72 deg starting 1 m ahead.
generator: ramp
params:
  theta_deg: 5.72
  start: 1.0
starts:
  - [0.0, 0.0, 0.0]
