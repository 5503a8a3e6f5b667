# expect: duplicate case, sweep.cases[1]
version: 1
name: twice
base: {version: 1}
sweep:
  cases:
    - {tool.rake_deg: 20}
    - {tool.rake_deg: 20.0}
