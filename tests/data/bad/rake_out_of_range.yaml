# expect: tool.rake_deg
version: 1
tool:
  rake_deg: 95
