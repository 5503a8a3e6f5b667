# expect: method.hourglass.type
version: 1
method:
  kind: fem
  hourglass:
    type: magic
