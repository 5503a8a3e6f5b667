# expect: workpiece.ehm_element_size_um, method.spacing_um
version: 1
workpiece:
  ehm_element_size_um: 0.5
