"""Property tests (hypothesis): configs drawn inside the allowed ranges validate and round-trip
through YAML; invalid values anywhere give the one-line error and exit 2, never a traceback."""

from __future__ import annotations

import math

import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from typer.testing import CliRunner

from cfrpcut.cli import app
from cfrpcut.config import ConfigError, case_to_yaml, load_case_text, parse_yaml_text, validate_case
from cfrpcut.config.template import field_rows
from cfrpcut.scene import rules

SETTINGS = settings(max_examples=120, deadline=None,
                    suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])

fl = lambda lo, hi: st.floats(lo, hi, allow_nan=False, allow_infinity=False)  # noqa: E731


@st.composite
def valid_raw(draw) -> dict:
    """A raw case inside the ranges where no cross-field rule can bite (bounds derived below)."""
    dim = draw(st.sampled_from([2, 3]))
    kind = draw(st.sampled_from(["sph", "fem"]))
    # 3D at Vf ≤ 0.6: minimum gap ≥ 1.08 µm, so ≤ 0.5 µm resolves it with two; 2D: layer ≥ 5 µm
    res = draw(fl(0.25, 0.5) if dim == 3 else fl(0.5, 1.5))
    r = draw(fl(1.0, 8.0))                 # < 10 µm = the smallest default micro depth
    rake = draw(fl(0.0, 30.0))             # rake face top ≥ 60 cos 30° = 52 µm ≥ 2 × 25 µm
    clearance = draw(fl(5.0, 15.0))        # wedge ≥ 45°
    contact = rules.flank_contact_length_um(r, clearance)
    h_factor = draw(fl(1.0, 2.0))
    method = ({"kind": "sph", "spacing_um": res, "h_factor": h_factor,
               "fixed_layers": math.ceil(2 * h_factor) + draw(st.integers(0, 3)),
               "kernel": draw(st.sampled_from(["wendland_c2", "cubic_spline"])),
               "av_alpha": draw(fl(0.0, 2.0)), "av_compression_only": draw(st.booleans())}
              if kind == "sph" else
              {"kind": "fem", "seed_um": res, "cfl": draw(fl(0.05, 1.0)),
               "hourglass": {"type": draw(st.sampled_from(["stiffness", "viscous"])),
                             "coefficient": draw(fl(0.0, 1.0))},
               "tie": "tie"})
    eps_d = draw(fl(0.05, 0.99))
    raw: dict = {
        "version": 1, "name": draw(st.from_regex(r"[A-Za-z0-9][A-Za-z0-9._-]{0,20}", fullmatch=True)),
        "dimension": dim,
        "tool": {"edge_radius_um": r, "rake_deg": rake, "clearance_deg": clearance,
                 "flank_face_length_um": contact + draw(fl(0.0, 50.0))},
        "cut": {"depth_um": draw(fl(5.0, 25.0)), "speed_mm_per_min": draw(fl(100.0, 1000.0)),
                "ramp_um": draw(fl(0.0, 5.0))},
        "workpiece": {"fibre_orientation_deg": draw(fl(0.0, 179.999)),
                      "fibre_volume_fraction": draw(fl(0.3, 0.6)),
                      "layer_offset_um": draw(fl(-20.0, 20.0)),
                      "ehm_element_size_um": draw(fl(2.0, 20.0))},
        "materials": {"fibre": {"E1_GPa": draw(fl(100.0, 400.0))},
                      "ehm": {"nu23": draw(fl(0.0, 0.45))},
                      "matrix": {"yield_MPa": draw(fl(40.0, 110.0))}},
        "damage": {"sph": {"D": draw(fl(0.0, 0.99)), "eps_pl_D": eps_d}},
        "contact": {"friction": draw(fl(0.0, 1.0))},
        "method": method,
        # speed ≤ 1000 mm/min × 2500 × √4 = 83 m/s is too fast; keep √f·s ≤ 2500 → ≤ 42 m/s
        "time_scaling": {"speed_factor": draw(fl(1.0, 1250.0)), "mass_factor": draw(fl(1.0, 4.0))},
        "runtime": {"threads": draw(st.none() | st.integers(1, 64))},
    }
    if draw(st.booleans()):
        raw["cut"]["length_um"] = draw(fl(10.0, 300.0))
    if draw(st.booleans()):  # an explicit hardening curve, strictly increasing, ending at eps_pl_D
        n = draw(st.integers(2, 8))
        y = raw["materials"]["matrix"]["yield_MPa"]
        eps = [eps_d * k / (n - 1) for k in range(n)]
        stress = [y + 10.0 * k + draw(fl(0.0, 5.0)) * (k > 0) for k in range(n)]
        raw["materials"]["matrix"]["hardening"] = [[e, s] for e, s in zip(eps, stress)]
    return raw


@SETTINGS
@given(valid_raw())
def test_valid_configs_validate_and_round_trip(raw):
    c = validate_case(raw)
    text = case_to_yaml(c)
    c2 = load_case_text(text)
    assert c2.model_dump() == c.model_dump()
    assert c2.physics_dict() == c.physics_dict()
    assert c.cut.length_um > 0 and c.workpiece.micro_zone_depth_um > c.cut.depth_um


LEAVES = sorted({r[0] for r in field_rows()})
JUNK = st.one_of(
    st.floats(), st.integers(-10**12, 10**12), st.text(max_size=12), st.booleans(), st.none(),
    st.lists(st.floats(allow_nan=False), max_size=3), st.dictionaries(st.text(max_size=4),
                                                                      st.integers(), max_size=2),
    st.sampled_from([-1e300, 1e300, -0.0, 180.0, 1.0, 0.0, "sph", "fem", [[0, 1]], "null"]),
)


def _set(raw: dict, path: str, value) -> dict:
    node = raw
    *head, last = path.split(".")
    for p in head:
        node = node.setdefault(p, {}) if isinstance(node.get(p, {}), dict) else {}
    node[last] = value
    return raw


@SETTINGS
@given(valid_raw(), st.sampled_from(LEAVES + ["tool", "method", "nonsense", "tool.nonsense"]), JUNK)
def test_invalid_values_give_one_line(raw, path, value):
    raw = _set(raw, path, value)
    try:
        validate_case(raw)
    except ConfigError as e:
        msg = str(e)
        assert msg and "\n" not in msg and "Traceback" not in msg


@settings(max_examples=40, deadline=None,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
@given(valid_raw(), st.sampled_from(LEAVES), JUNK)
def test_invalid_values_through_the_cli(tmp_path_factory, raw, path, value):
    raw = _set(raw, path, value)
    p = tmp_path_factory.mktemp("c") / "case.yaml"
    p.write_text(yaml.safe_dump(raw, allow_unicode=True))
    r = CliRunner().invoke(app, ["validate", str(p)])
    assert r.exception is None or isinstance(r.exception, SystemExit), repr(r.exception)
    if r.exit_code != 0:
        assert r.exit_code == 2 and len(r.output.splitlines()) == 1
        assert r.output.startswith("error: ")


@SETTINGS
@given(st.text(max_size=80))
def test_random_text_never_escapes(text):
    try:
        parse_yaml_text(text)
    except ConfigError as e:
        assert "\n" not in str(e)
