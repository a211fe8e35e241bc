# A real elevation model (matplotlib's jacksboro_fault_dem.npz) rescaled to 60 m, 2.5 m of relief.
generator: dem
params:
  name: jacksboro
  size: 60.0
  relief: 2.5
