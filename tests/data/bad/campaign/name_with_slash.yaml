# expect: name
version: 1
name: ../../escape
base: {version: 1}
sweep:
  grid: {tool.rake_deg: [20, 25]}
