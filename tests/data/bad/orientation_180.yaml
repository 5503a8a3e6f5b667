# expect: workpiece.fibre_orientation_deg
version: 1
workpiece:
  fibre_orientation_deg: 180
