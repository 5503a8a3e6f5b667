# expect: duplicate case
# workpiece.micro_zone_depth_um = 30 is the derived default at θ = 0 (max(2 × 15, 12)): the
# two cases validate to the same physics
version: 1
name: twice
base: {version: 1}
sweep:
  cases:
    - {workpiece.micro_zone_depth_um: null}
    - {workpiece.micro_zone_depth_um: 30}
