# expect: method.kind
version: 1
method:
  kind: bem
