# expect: tool.edge_radius_um
version: 1
tool:
  edge_radius_um: five
