# expect: base, must be a case file path or an inline case mapping
version: 1
name: nobase
base: [1, 2]
sweep:
  grid: {tool.rake_deg: [20, 25]}
