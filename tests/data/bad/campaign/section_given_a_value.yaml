# expect: tool
version: 1
name: section
base: {version: 1}
sweep:
  grid:
    tool: [20, 25]
