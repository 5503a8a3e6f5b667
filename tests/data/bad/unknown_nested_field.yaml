# expect: tool.rake_angle_deg
version: 1
tool:
  rake_angle_deg: 25
