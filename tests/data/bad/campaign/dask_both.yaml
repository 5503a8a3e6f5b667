# expect: execution.dask
version: 1
name: dask
base: {version: 1}
sweep:
  grid: {tool.rake_deg: [20, 25]}
execution:
  dask:
    scheduler: tcp://127.0.0.1:8786
    jobqueue: {kind: slurm, cores: 4, memory: 8GB}
