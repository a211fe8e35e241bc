# A real elevation model (matplotlib's jacksboro_fault_dem.npz) rescaled to 40 m, 4 m of relief.
generator: dem
params:
  name: jacksboro
  size: 40.0
  relief: 4.0
