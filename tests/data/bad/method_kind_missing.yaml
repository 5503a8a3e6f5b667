# expect: method.kind
version: 1
method:
  spacing_um: 1.0
