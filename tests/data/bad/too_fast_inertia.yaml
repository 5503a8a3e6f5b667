# expect: time_scaling.speed_factor, time_scaling.mass_factor
version: 1
time_scaling:
  speed_factor: 3000
  mass_factor: 100
