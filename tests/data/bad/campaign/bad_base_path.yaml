# expect: base, no such file
version: 1
name: nobase
base: ../no-such-case.yaml
sweep:
  grid: {tool.rake_deg: [20, 25]}
