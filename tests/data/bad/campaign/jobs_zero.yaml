# expect: execution.jobs
version: 1
name: jobs
base: {version: 1}
sweep:
  grid: {tool.rake_deg: [20, 25]}
execution: {jobs: 0}
