"""Constitutive kernels shared by SPH and FEM (docs/materials.md).

Per-point entry points (pure ``@njit`` kernels, state explicit, SI):
``fibre_update``, ``ehm_update``, ``matrix_update`` (large deformation, from F; ``*_plane``
take the (2,2) in-plane F of 2D plane strain) and
``matrix_stress_update``, ``fibre_stress_material`` (small strain, material frame),
``cohesive_update``. Props builders and helpers live in ``props``; numbers in ``data``.
"""

import importlib

# lazy: ``from cfrpcut.materials import data`` (config, CLI) must not import numba
_WHERE = {
    "cohesive_stored_energy": "cohesive", "cohesive_update": "cohesive",
    "ehm_update": "ehm", "ehm_update_plane": "ehm",
    "fibre_elastic_energy": "fibre", "fibre_material_strain": "fibre",
    "fibre_stress_material": "fibre", "fibre_update": "fibre",
    "fibre_update_plane": "fibre",
    "plane_strain_F": "kinematics", "polar_decomposition": "kinematics",
    "flow_stress": "matrix", "matrix_elastic_energy": "matrix",
    "matrix_stress_update": "matrix", "matrix_update": "matrix",
    "matrix_update_plane": "matrix",
    **{name: "props" for name in (
        "cohesive_node_stiffness", "cohesive_penalty_stiffness", "cohesive_props",
        "cohesive_stable_dt", "ehm_props", "fibre_props", "in_plane_shear_modulus", "matrix_p_wave_modulus",
        "matrix_props", "orthotropic_p_wave_modulus", "orthotropic_props", "wave_speed")},
}


def __getattr__(name):
    if name in _WHERE:
        return getattr(importlib.import_module(f".{_WHERE[name]}", __name__), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


__all__ = [
    "cohesive_node_stiffness", "cohesive_penalty_stiffness", "cohesive_props",
    "cohesive_stable_dt", "cohesive_stored_energy", "cohesive_update", "ehm_props",
    "ehm_update", "ehm_update_plane", "fibre_elastic_energy", "fibre_material_strain", "fibre_props",
    "fibre_stress_material", "fibre_update", "fibre_update_plane", "flow_stress", "in_plane_shear_modulus",
    "matrix_elastic_energy",
    "matrix_p_wave_modulus", "matrix_props", "matrix_stress_update", "matrix_update",
    "matrix_update_plane",
    "orthotropic_p_wave_modulus", "orthotropic_props", "plane_strain_F",
    "polar_decomposition", "wave_speed",
]
