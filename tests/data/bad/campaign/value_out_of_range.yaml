# expect: tool.rake_deg, 95
version: 1
name: range
base: {version: 1}
sweep:
  grid:
    tool.rake_deg: [20, 95]
