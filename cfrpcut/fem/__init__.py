"""FEM method (2D plane strain): meshing, Q4 with hourglass control, cohesive interfaces, tie.

See docs/fem.md.
"""
