# expect: YAML syntax error
version: 1
name: broken
base: {version: 1
sweep:
  grid: {tool.rake_deg: [20, 25]}
