# expect: tool.rake_deg, tool.clearance_deg
version: 1
tool:
  rake_deg: 50
  clearance_deg: 35
