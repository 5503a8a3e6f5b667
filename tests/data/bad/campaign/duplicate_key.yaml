# expect: duplicate key 'sweep'
version: 1
name: dupkey
base: {version: 1}
sweep:
  grid: {tool.rake_deg: [20]}
sweep:
  grid: {tool.rake_deg: [25]}
