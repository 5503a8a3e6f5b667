# expect: line 6
version: 1
tool:
  rake_deg: 25
  clearance_deg: [10
