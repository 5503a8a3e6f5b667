# expect: method.kernel
version: 1
method:
  kind: sph
  kernel: gaussian
