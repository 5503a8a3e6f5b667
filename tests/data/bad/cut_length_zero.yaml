# expect: cut.length_um
version: 1
cut:
  length_um: 0
