# expect: execution.dask.jobqueue.kind
version: 1
name: dask
base: {version: 1}
sweep:
  grid: {tool.rake_deg: [20, 25]}
execution:
  dask:
    jobqueue: {kind: lsf, cores: 4, memory: 8GB}
