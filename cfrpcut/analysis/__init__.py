"""Measurements of a run, pure functions of numpy arrays, shared by the solvers' `/summary`
(measured during the run) and the campaign report (`cfrpcut.report`, from result files):

- `steady`: steady-window force statistics, DESIGN.md "Steady" (the Fc test);
- `surface`: machined surface behind the tool — bouncing back, actual depth of cut, recovery,
  damage depth (DESIGN.md "Bouncing back", "Where SPH material ends");
- `quasistatic`: the quasi-static flags and the energy balance;
- `monitor`: the run-time side — frames measured as they are written, the automatic stop
  once the run is steady, the `/summary` fields (docs/analysis.md "During the run").

Below the solvers in DESIGN.md "Layers": imports numpy, numba and `scene.rules` (constants) only.
"""
