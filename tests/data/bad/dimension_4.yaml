# expect: dimension
version: 1
dimension: 4
