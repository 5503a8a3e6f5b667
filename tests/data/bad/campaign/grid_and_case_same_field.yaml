# expect: sweep.cases[0].tool.rake_deg
version: 1
name: both
base: {version: 1}
sweep:
  grid: {tool.rake_deg: [20, 25]}
  cases:
    - {tool.rake_deg: 30}
