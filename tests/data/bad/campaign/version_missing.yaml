# expect: version
name: nover
base: {version: 1}
sweep:
  grid: {tool.rake_deg: [20, 25]}
