# Figure 4.2: a walled outdoor field with obstacles, three robots' start poses; plus one extra box.
generator: webots_outdoor
params:
  seed: 0
starts:
  - [-17.0, -17.0, 45.0]
  - [17.0, -17.0, 135.0]
  - [0.0, 17.0, -90.0]
obstacles:
  - {type: box, center: [0.0, 0.0], size: [2.0, 1.0, 1.0], yaw_deg: 30}
