"""The case schema: defaults from the single sources, derived values, cross-field rules,
overrides and their merge semantics, YAML round trip, template, docs coverage."""

from __future__ import annotations

import math
from pathlib import Path

import pytest
import yaml

from cfrpcut.config import (
    Case,
    ConfigError,
    apply_overrides,
    case_to_yaml,
    load_case,
    load_case_text,
    parse_set_options,
    validate_case,
)
from cfrpcut.config.case import MAX_INERTIAL_STRESS_RATIO, FemMethod, SphMethod
from cfrpcut.config.template import field_rows, field_table_markdown, template_yaml
from cfrpcut.materials import data
from cfrpcut.scene import rules

ROOT = Path(__file__).resolve().parents[1]
CONFIGS = sorted((ROOT / "configs").glob("*.yaml"))


def case(**kw) -> Case:
    return validate_case({"version": 1, **kw})


def err(**kw) -> str:
    with pytest.raises(ConfigError) as e:
        case(**kw)
    msg = str(e.value)
    assert "\n" not in msg
    return msg


# --- defaults are the paper's numbers, taken from materials/data.py ------------------------
def test_material_defaults_are_the_data_module():
    m = case().materials
    for k, v in data.FIBRE.items():
        assert getattr(m.fibre, k) == v
    for k, v in data.MATRIX.items():
        assert getattr(m.matrix, k) == v
    for k, v in data.INTERFACE.items():
        assert getattr(m.interface, k) == v
    for k, v in data.EHM.items():
        assert getattr(m.ehm, k) == v
    assert m.fibre.density_kg_per_m3 == data.FIBRE_DENSITY_KG_PER_M3
    assert m.ehm.density_kg_per_m3 == data.EHM_DENSITY_KG_PER_M3
    d = case().damage.sph
    assert {k: getattr(d, k) for k in data.SPH_DAMAGE} == data.SPH_DAMAGE
    assert case().contact.friction == data.FRICTION


def test_machining_defaults_table2():
    c = case()
    assert (c.tool.edge_radius_um, c.tool.rake_deg, c.tool.clearance_deg) == (5.0, 25.0, 10.0)
    assert (c.cut.depth_um, c.cut.speed_mm_per_min) == (15.0, 500.0)
    assert c.tool.wedge_deg == 55.0  # DESIGN: 90 - 25 - 10
    assert c.method.kind == "sph" and c.method.spacing_um == 1.0


def test_default_flank_face_covers_the_flank_contact():
    t = case().tool
    contact = rules.flank_contact_length_um(t.edge_radius_um, t.clearance_deg)
    assert 28.0 < contact < 28.5  # 5 / tan 10° = 28.36 (DESIGN "Cut length")
    assert t.flank_face_length_um >= contact + 10.0


@pytest.mark.parametrize("theta", [0.0, 45.0, 90.0, 135.0, 170.0])
def test_derived_cut_length_and_micro_zone(theta):
    c = case(workpiece={"fibre_orientation_deg": theta})
    P = rules.layer_period_2d_um(7.5, 0.6)
    assert P == pytest.approx(12.5)
    expected = rules.default_cut_length_um(theta, 15.0, 5.0, 10.0, P)
    assert c.cut.length_um == expected
    assert c.workpiece.micro_zone_depth_um == rules.micro_zone_depth_um(theta, 15.0)
    assert c.workpiece.ahead_um == rules.ahead_um(theta)


def test_micro_zone_depth_is_at_least_the_design_rule():
    """DESIGN "Micro zone": at least max(2 × depth of cut, d(θ)) at every θ; 60 µm at 90°
    (docs/fem.md "Micro-zone depth"), the rule's 30 µm at 0° and 45°, 48 µm at 135°."""
    for theta in range(0, 180, 5):
        assert rules.micro_zone_depth_um(theta, 15.0) >= max(30.0, rules.damage_depth_um(theta))
    assert [rules.micro_zone_depth_um(t, 15.0) for t in (0, 45, 90, 135, 180)] == [30, 30, 60, 48, 30]
    assert rules.micro_zone_depth_um(90, 40.0) == 80.0  # twice a deep cut wins


def test_room_ahead_is_at_least_the_design_rule():
    """DESIGN "Scenes": at least 30 µm ahead of the tool's final position at every θ; 60 µm
    at 90° (docs/fem.md "Long cuts and the room ahead of the tool"); a given value is kept."""
    assert all(rules.ahead_um(theta) >= 30.0 for theta in range(0, 180, 5))
    assert [rules.ahead_um(t) for t in (0, 45, 67.5, 90, 135, 180)] == [30, 30, 45, 60, 30, 30]
    assert case(workpiece={"fibre_orientation_deg": 90, "ahead_um": 35}).workpiece.ahead_um == 35


def test_cut_length_at_zero_by_hand():
    # 15 (transient) + 2 × 30 (p(0) = 30 µm) + 5 / tan 10° + 10 (window)
    c = case()
    assert c.cut.length_um == pytest.approx(15 + 60 + 5 / math.tan(math.radians(10)) + 10, abs=1e-12)


def test_explicit_derived_fields_are_kept():
    c = case(cut={"length_um": 42.0}, workpiece={"micro_zone_depth_um": 33.0})
    assert (c.cut.length_um, c.workpiece.micro_zone_depth_um) == (42.0, 33.0)


def test_hardening_default_from_data_and_checks():
    c = case()
    h = c.materials.matrix.hardening
    assert h == [list(p) for p in data.matrix_hardening_table()]
    assert h[0] == [0.0, data.MATRIX["yield_MPa"]] and h[-1][0] == data.SPH_DAMAGE["eps_pl_D"]
    assert c.materials.matrix.ultimate_MPa == data.MATRIX_ULTIMATE_MPA
    # a changed damage onset moves the end of the derived curve with it
    c2 = case(damage={"sph": {"eps_pl_D": 0.25}})
    assert c2.materials.matrix.hardening[-1] == [0.25, data.MATRIX_ULTIMATE_MPA]
    # a changed yield moves its start
    c3 = case(materials={"matrix": {"yield_MPa": 80.0}})
    assert c3.materials.matrix.hardening[0] == [0.0, 80.0]


def test_time_scaling_default_speed_and_inertia():
    c = case()
    # 500 mm/min = 8.333e-3 m/s, × 3000 = 25 m/s, mass factor 1
    assert c.tool_speed_m_per_s == pytest.approx(25.0, rel=1e-12)
    assert c.scaled_speed_m_per_s == pytest.approx(25.0, rel=1e-12)
    # inertial stress ρ_fibre·v² = 1780 · 625 = 1.11 MPa, 1.5 % of 74.7 MPa: "a few %"
    assert c.inertial_stress_MPa == pytest.approx(1780.0 * 625.0 * 1e-6, rel=1e-12)
    assert 0.01 < c.inertial_stress_ratio < 0.03
    # √f·s·v: mass scaling by 4 doubles the effective speed at the same tool speed
    c4 = case(time_scaling={"speed_factor": 1500.0, "mass_factor": 4.0})
    assert c4.tool_speed_m_per_s == pytest.approx(12.5)
    assert c4.scaled_speed_m_per_s == pytest.approx(25.0)
    assert c4.inertial_stress_ratio == pytest.approx(c.inertial_stress_ratio)


def test_inertia_limit_boundary():
    # the largest effective speed allowed: ρ v² = 10 % of yield
    vmax = math.sqrt(MAX_INERTIAL_STRESS_RATIO * 74.7e6 / 1780.0)
    smax = vmax / (500e-3 / 60.0)
    case(time_scaling={"speed_factor": 0.99 * smax})
    msg = err(time_scaling={"speed_factor": 1.01 * smax})
    assert "time_scaling.speed_factor" in msg and "time_scaling.mass_factor" in msg


# --- cross-field rules at their boundaries ---------------------------------------------------
def test_wedge_boundary():
    case(tool={"rake_deg": 44.9, "clearance_deg": 35.0})  # wedge 10.1°
    msg = err(tool={"rake_deg": 45.0, "clearance_deg": 35.0})  # wedge exactly 10°
    assert "tool.rake_deg" in msg and "tool.clearance_deg" in msg


def test_matrix_layer_2d_boundary():
    # 2D matrix layer D/Vf − D ≥ 2 spacings ⇔ Vf ≤ D / (D + 2 s) = 7.5 / 9.5
    vmax = 7.5 / 9.5
    case(workpiece={"fibre_volume_fraction": vmax - 1e-6})
    msg = err(workpiece={"fibre_volume_fraction": vmax + 1e-6})
    assert "workpiece.fibre_volume_fraction" in msg and "method.spacing_um" in msg


def test_fibre_gap_3d_boundary():
    # square cell s = D sqrt(π / 4 Vf); gap s − D ≥ 2 spacings ⇔ Vf ≤ π/4 (D / (D + 2 spacing))²
    sp = 0.5
    vmax = math.pi / 4 * (7.5 / (7.5 + 2 * sp)) ** 2
    m = {"kind": "fem", "seed_um": sp}
    case(dimension=3, method=m, workpiece={"fibre_volume_fraction": vmax - 1e-6})
    msg = err(dimension=3, method=m, workpiece={"fibre_volume_fraction": vmax + 1e-6})
    assert "method.seed_um" in msg and "minimum fibre gap" in msg


def test_3d_default_spacing_cannot_resolve_the_gap():
    # at 60 % the square packing leaves 1.08 µm between fibres: 1 µm particles are too coarse
    msg = err(dimension=3)
    assert "workpiece.fibre_volume_fraction" in msg and "method.spacing_um" in msg


def test_fibre_diameter_boundary():
    m = {"kind": "sph", "spacing_um": 2.0}
    case(method=m, workpiece={"fibre_diameter_um": 4.0, "fibre_volume_fraction": 0.4})
    msg = err(method=m, workpiece={"fibre_diameter_um": 3.99, "fibre_volume_fraction": 0.4})
    assert "workpiece.fibre_diameter_um" in msg


def test_positive_definite_boundary():
    # PD ⇔ ν12² < (1 − ν23) E1 / (2 E2) for E3 = E2, ν13 = ν12
    E1, E2, nu23 = 235.0, 14.0, 0.25
    nu_max = math.sqrt((1 - nu23) * E1 / (2 * E2))
    assert nu_max > 1.0  # Table 1 is far from the bound; test with a stiff E2 instead
    E2 = 200.0
    nu_max = math.sqrt((1 - nu23) * E1 / (2 * E2))
    case(materials={"fibre": {"E2_GPa": E2, "nu12": 0.99 * nu_max}})
    msg = err(materials={"fibre": {"E2_GPa": E2, "nu12": 1.01 * nu_max}})
    assert msg.startswith("materials.fibre.")


def test_fixed_layers_must_cover_the_support():
    case(method={"kind": "sph", "h_factor": 1.5, "fixed_layers": 3})
    msg = err(method={"kind": "sph", "h_factor": 1.6, "fixed_layers": 3})
    assert "method.fixed_layers" in msg


def test_micro_zone_against_depth_and_edge():
    assert "cut.depth_um" in err(workpiece={"micro_zone_depth_um": 15.0})
    case(workpiece={"micro_zone_depth_um": 15.5})
    assert "tool.edge_radius_um" in err(cut={"depth_um": 3.0},
                                        workpiece={"micro_zone_depth_um": 5.0})


def test_depth_of_cut_must_be_resolved():
    msg = err(cut={"depth_um": 1.5}, method={"kind": "sph", "spacing_um": 1.0})
    assert msg.startswith("cut.depth_um = 1.5") and "method.spacing_um = 1" in msg
    case(cut={"depth_um": 2.0}, method={"kind": "sph", "spacing_um": 1.0})


def test_error_message_format_example():
    assert err(tool={"rake_deg": 95}) == "tool.rake_deg = 95: must be between -45 and 60 (degrees)"


def test_strict_types():
    assert "must be a number" in err(cut={"depth_um": "15"})
    assert "must be a number" in err(contact={"friction": True})
    assert "must be an integer" in err(output={"n_frames": 3.0})
    case(cut={"depth_um": 15})  # an integer is a number


# --- overrides and merge semantics -----------------------------------------------------------
def test_set_values_are_yaml():
    items = parse_set_options(["tool.rake_deg=20", "name=abc", "runtime.threads=null",
                               "materials.matrix.hardening=[[0, 74.7], [0.32, 120]]"])
    assert items == [("tool.rake_deg", 20), ("name", "abc"), ("runtime.threads", None),
                     ("materials.matrix.hardening", [[0, 74.7], [0.32, 120]])]
    c = validate_case(apply_overrides({"version": 1}, items))
    assert c.tool.rake_deg == 20.0 and c.materials.matrix.ultimate_MPa == 120.0


def test_exponent_floats_without_a_dot_are_numbers():
    # YAML 1.1 (PyYAML) reads 3e8 and 3.0e8 as strings; the loader reads them as YAML 1.2
    # does, and integers stay integers
    items = parse_set_options(["method.far_field_damping_per_s=3e8", "name=1e3x", "a=-2E-3",
                               "b=3.0e8", "c=.5e1", "d=12", "e=1.5"])
    assert items == [("method.far_field_damping_per_s", 3e8), ("name", "1e3x"), ("a", -2e-3),
                     ("b", 3e8), ("c", 5.0), ("d", 12), ("e", 1.5)]
    assert isinstance(items[5][1], int)
    c = load_case_text("version: 1\nmethod: {kind: fem, far_field_damping_per_s: 3e8}\n")
    assert c.method.far_field_damping_per_s == 3e8


def test_base_60_numbers_are_refused_and_quoted_text_is_kept():
    # YAML 1.1 (PyYAML) reads 1:30 as 90 and 1:30.5 as 90.5: a θ or a time typed that way
    # would be silently another number
    for bad in ("workpiece.fibre_orientation_deg=1:30", "tool.rake_deg=1:30.5"):
        with pytest.raises(ConfigError, match="base-60"):
            parse_set_options([bad])
    assert parse_set_options(["name='1:30'"]) == [("name", "1:30")]


@pytest.mark.parametrize("text, reads_as", [("010", "octal"), ("-07", "octal"),
                                            ("0x10", "hexadecimal"), ("0b11", "binary")])
def test_numbers_in_another_base_are_refused(text, reads_as):
    # YAML 1.1 reads 010 as 8: a depth of cut typed with a leading zero would silently be 8 µm
    with pytest.raises(ConfigError, match=f"line 2: '{text}' reads as .*{reads_as}"):
        load_case_text(f"version: 1\ncut: {{depth_um: {text}}}\n")
    with pytest.raises(ConfigError, match=reads_as):
        parse_set_options([f"cut.depth_um={text}"])
    # decimal forms YAML 1.1 reads as written are kept
    assert [v for _, v in parse_set_options(["a=10", "b=0", "c=010.5", "d=0.5"])] == \
        [10, 0, 10.5, 0.5]


def test_deeply_nested_yaml_is_one_error():
    # PyYAML's composer recurses once per level: 600 levels exhaust Python's stack
    deep = "[" * 600 + "]" * 600
    with pytest.raises(ConfigError, match="nested too deeply"):
        load_case_text(f"version: 1\ntool: {deep}\n")
    with pytest.raises(ConfigError, match="nested too deeply"):
        parse_set_options([f"tool.rake_deg={deep}"])


def test_negative_zero_is_the_same_case():
    from cfrpcut.campaign.naming import physics_hash

    a = validate_case(apply_overrides({"version": 1}, {"workpiece.fibre_orientation_deg": -0.0}))
    b = validate_case(apply_overrides({"version": 1}, {"workpiece.fibre_orientation_deg": 0}))
    assert physics_hash(a) == physics_hash(b)
    # and it is printed as 0 (a label "-0deg" would name another case)
    assert f"{a.workpiece.fibre_orientation_deg:g}" == "0"


def test_method_switch_replaces_the_block():
    raw = {"version": 1, "method": {"kind": "sph", "spacing_um": 0.5, "cfl": 0.2}}
    c = validate_case(apply_overrides(raw, {"method.kind": "fem"}))
    assert isinstance(c.method, FemMethod) and c.method == FemMethod()
    # method.* given with the switch apply on top, whatever their order
    c = validate_case(apply_overrides(raw, [("method.seed_um", 0.5), ("method.kind", "fem")]))
    assert c.method.seed_um == 0.5 and c.method.cfl == FemMethod().cfl
    # the same kind keeps the block
    c = validate_case(apply_overrides(raw, {"method.kind": "sph"}))
    assert isinstance(c.method, SphMethod) and (c.method.spacing_um, c.method.cfl) == (0.5, 0.2)
    # the input is not modified
    assert raw["method"] == {"kind": "sph", "spacing_um": 0.5, "cfl": 0.2}


def test_bad_override_paths_are_named():
    with pytest.raises(ConfigError, match=r"unknown field 'tool\.rake'"):
        apply_overrides({"version": 1}, {"tool.rake": 1})
    with pytest.raises(ConfigError, match=r"'method\.seed_um'"):
        apply_overrides({"version": 1}, {"method.seed_um": 1})  # not an SPH field
    with pytest.raises(ConfigError, match=r"'cut\.depth_um' is a value"):
        apply_overrides({"version": 1}, {"cut.depth_um.x": 1})
    with pytest.raises(ConfigError, match="expected path.to.field=value"):
        parse_set_options(["tool.rake_deg"])


def test_override_validated_like_the_file(tmp_path):
    p = tmp_path / "c.yaml"
    p.write_text("version: 1\n")
    with pytest.raises(ConfigError, match=r"^tool\.rake_deg = 95: must be between"):
        load_case(p, ["tool.rake_deg=95"])
    assert load_case(p, ["workpiece.fibre_orientation_deg=45"]).workpiece.fibre_orientation_deg == 45


# --- round trip, template, shipped configs ------------------------------------------------
@pytest.mark.parametrize("path", CONFIGS, ids=lambda p: p.name)
def test_shipped_configs_validate_and_round_trip(path):
    c = load_case(path)
    assert c.name == path.stem
    text = case_to_yaml(c)
    c2 = load_case_text(text)
    assert c2.model_dump() == c.model_dump()
    assert case_to_yaml(c2) == text


def test_quickstart_is_reduced_and_the_others_are_the_paper():
    q = load_case(ROOT / "configs" / "quickstart.yaml")
    assert q.method.kind == "sph" and q.dimension == 2 and q.workpiece.fibre_orientation_deg == 0
    assert "REDUCED" in (ROOT / "configs" / "quickstart.yaml").read_text()
    for m in ("sph", "fem"):
        for t in (0, 45, 90, 135):
            c = load_case(ROOT / "configs" / f"{m}-2d-{t}deg.yaml")
            assert (c.method.kind, c.workpiece.fibre_orientation_deg, c.resolution_um) == (m, t, 1.0)
            assert c.cut.length_um == case(workpiece={"fibre_orientation_deg": t}).cut.length_um


@pytest.mark.parametrize("method", ["sph", "fem"])
@pytest.mark.parametrize("theta", [0.0, 45.0, 135.0])
@pytest.mark.parametrize("dim", [2, 3])
def test_template_validates(method, theta, dim):
    text = template_yaml(method, theta, dim)
    assert text.count("\n#") + text.count("  #") > 40  # commented
    c = load_case_text(text)
    assert (c.method.kind, c.workpiece.fibre_orientation_deg, c.dimension) == (method, theta, dim)
    raw = yaml.safe_load(text)
    assert raw["cut"]["length_um"] is None  # derived fields are shown as null


def test_physics_dict_excludes_output_and_runtime():
    a = case()
    b = case(runtime={"threads": 2}, output={"n_frames": 3, "directory": "x"})
    c = case(contact={"friction": 0.31})
    assert a.physics_dict() == b.physics_dict()
    assert a.physics_dict() != c.physics_dict()
    assert "output" not in a.physics_dict() and "runtime" not in a.physics_dict()
    assert a.physics_hash() == b.physics_hash() != c.physics_hash()
    # the hash sees derived values: an explicit value equal to the derived one is the same case
    d = case(cut={"length_um": a.cut.length_um})
    assert d.physics_hash() == a.physics_hash()


def test_docs_list_every_field():
    doc = (ROOT / "docs" / "config.md").read_text()
    missing = [r[0] for r in field_rows() if f"`{r[0]}`" not in doc]
    assert not missing, f"docs/config.md lacks {missing}"
    # and the generated table is the current one (regenerate it with field_table_markdown())
    assert field_table_markdown() in doc


def test_json_schema():
    s = Case.model_json_schema()
    assert set(s["properties"]) >= {"version", "tool", "cut", "workpiece", "method"}
