# expect: sweep.gird
version: 1
name: typo
base: {version: 1}
sweep:
  gird: {tool.rake_deg: [20, 25]}
