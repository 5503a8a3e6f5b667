# expect: tool.rake
version: 1
name: nofield
base: {version: 1}
sweep:
  grid:
    tool.rake: [20, 25]
