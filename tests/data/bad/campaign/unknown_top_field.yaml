# expect: sweeps
version: 1
name: typo
base: {version: 1}
sweeps:
  grid: {tool.rake_deg: [20, 25]}
