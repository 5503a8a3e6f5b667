# expect: runtime.threads
version: 1
runtime:
  threads: 0
