# expect: sweep.cases[0].label
version: 1
name: label
base: {version: 1}
sweep:
  cases:
    - {label: "", tool.rake_deg: 20}
