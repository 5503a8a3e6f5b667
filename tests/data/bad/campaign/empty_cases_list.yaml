# expect: sweep: empty
version: 1
name: nothing
base: {version: 1}
sweep:
  cases: []
