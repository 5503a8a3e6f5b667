"""HDF5 results (results/hdf5.py): round trip, atomic writes, broken files give one-line errors."""

import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import h5py
import numpy as np
import pytest

from cfrpcut.results.hdf5 import (
    SCHEMA_VERSION,
    ResultFileError,
    ResultWriter,
    check_disk_space,
    check_result,
    estimate_result_bytes,
    partial_path,
    read_result,
    unit_of,
    write_result,
)
from cfrpcut.results.provenance import collect

CONFIG = "dimension: 2\ntool:\n  edge_radius_um: 5.0  # µm\nmethod:\n  kind: sph\n"
REPO = Path(__file__).resolve().parents[1]


def history(n=50, seed=0):
    rng = np.random.default_rng(seed)
    return {
        "time_s": np.linspace(0.0, 1e-6, n),
        "tool_displacement_m": np.linspace(0.0, 5e-6, n),
        "Fc_N_per_mm": rng.normal(0.1, 0.01, n),
        "Ft_N_per_mm": rng.normal(0.05, 0.01, n),
        "kinetic_J_per_m": rng.random(n),
        "step": np.arange(n, dtype=np.int64),
    }


def frames(k=3, n=200, seed=1):
    rng = np.random.default_rng(seed)
    for i in range(k):
        yield {
            "time_s": 1e-7 * i,
            "step": 100 * i,
            "position_m": rng.random((n, 2)) * 1e-4,
            "velocity_m_per_s": rng.normal(size=(n, 2)),
            "phase": rng.integers(0, 2, n).astype(np.int8),
            "eps_pl": rng.random(n),
            "von_mises_Pa": rng.random(n) * 1e8,
            "alive": rng.random(n) > 0.1,
        }


def scene_arrays():
    return {"workpiece_box_um": np.array([0.0, 150.0, -75.0, 0.0]),
            "phase_map": (np.arange(60).reshape(6, 10) % 2).astype(np.int8)}


def write_sample(path, **kw):
    args = dict(config_yaml=CONFIG, provenance=collect(case="t"), scene=scene_arrays(), history=history(),
                frames=list(frames()), summary={"Fc_mean_N_per_mm": 0.1, "steady": True, "note": "ok",
                                                "window_um": [40.0, 70.0], "extra": {"a": 1}})
    args.update(kw)
    return write_result(path, **args)


def test_round_trip_returns_the_same_config_and_arrays(tmp_path):
    out = tmp_path / "case.h5"
    prov = collect(case="t")
    fr = list(frames())
    p = write_sample(out, provenance=prov, frames=fr, frame_dtype=None)
    assert p == out and out.exists()
    assert sorted(x.name for x in tmp_path.iterdir()) == ["case.h5"]  # no partial left behind
    r = read_result(out)
    assert r.config_yaml == CONFIG
    assert r.schema_version == SCHEMA_VERSION
    assert r.provenance["finished_utc"]  # added by finalize
    assert {k: r.provenance[k] for k in prov} == prov
    h = history()
    assert set(r.history) == set(h)
    for k in h:
        np.testing.assert_array_equal(r.history[k], h[k])
    assert r.history_units == {"time_s": "s", "tool_displacement_m": "m", "Fc_N_per_mm": "N/mm",
                               "Ft_N_per_mm": "N/mm", "kinetic_J_per_m": "J/m", "step": "1"}
    for k, v in scene_arrays().items():
        np.testing.assert_array_equal(r.scene[k], v)
        assert r.scene[k].dtype == v.dtype
    assert r.scene_units["workpiece_box_um"] == "um"
    assert r.summary == {"Fc_mean_N_per_mm": 0.1, "steady": True, "note": "ok", "window_um": [40.0, 70.0],
                         "extra": {"a": 1}}
    assert len(r.frames) == 3
    for i, f in enumerate(fr):
        g = r.frames[i]
        assert set(g) == set(f)
        for k, v in f.items():
            np.testing.assert_array_equal(g[k], v)
            assert np.asarray(g[k]).dtype == np.asarray(v).dtype or np.ndim(v) == 0
    assert r.frames.units(0)["velocity_m_per_s"] == "m/s"


def test_frames_default_to_compressed_float32(tmp_path):
    out = tmp_path / "case.h5"
    fr = list(frames(k=1, n=5000))
    write_sample(out, frames=fr)
    with h5py.File(out, "r") as f:
        ds = f["frames/00000/position_m"]
        assert ds.dtype == np.float32 and ds.compression == "gzip" and ds.fletcher32
        assert f["frames/00000/phase"].dtype == np.int8  # integer fields keep their type
    g = read_result(out).frames[0]
    np.testing.assert_array_equal(g["position_m"], fr[0]["position_m"].astype(np.float32))
    write_sample(tmp_path / "lzf.h5", frames=fr, compression="lzf")
    with h5py.File(tmp_path / "lzf.h5", "r") as f:
        assert f["frames/00000/position_m"].compression == "lzf"


def test_a_scene_object_goes_under_scene(tmp_path):
    from cfrpcut.scene.zones import Scene

    sc = Scene.build(
        dimension=2, theta_deg=45.0, fibre_diameter_um=7.5, volume_fraction=0.6, layer_offset_um=0.0,
        depth_um=15.0, cut_length_um=80.0, start_gap_um=1.0, micro_zone_depth_um=30.0, ahead_um=30.0,
        ehm_depth_um=30.0, edge_radius_um=5.0, rake_deg=25.0, clearance_deg=10.0, rake_face_length_um=60.0,
        flank_face_length_um=60.0, resolution_um=1.0,
    )
    write_sample(tmp_path / "s.h5", scene=sc)
    r = read_result(tmp_path / "s.h5")
    for k, v in sc.to_arrays().items():
        np.testing.assert_array_equal(r.scene[k], v)
    assert r.scene_attrs == sc.summary()


def failing_frames():
    yield from frames(k=2)
    raise RuntimeError("solver blew up")


@pytest.mark.parametrize("exc", [RuntimeError, KeyboardInterrupt])
def test_exception_mid_write_leaves_no_file(tmp_path, exc):
    def gen():
        yield from frames(k=2)
        raise exc("interrupted")

    out = tmp_path / "case.h5"
    with pytest.raises(exc):
        write_sample(out, frames=gen())
    assert list(tmp_path.iterdir()) == []  # neither the result nor its partial file


def test_bad_data_mid_write_leaves_no_file(tmp_path):
    out = tmp_path / "case.h5"
    with pytest.raises(ValueError, match="equal lengths"):
        write_sample(out, history={"time_s": np.zeros(3), "Fc_N_per_mm": np.zeros(4)})
    with pytest.raises(TypeError):
        write_sample(out, frames=[{"label": np.array(["a", "b"], dtype=object)}])
    assert list(tmp_path.iterdir()) == []


def test_failed_rewrite_keeps_the_previous_complete_result(tmp_path):
    out = tmp_path / "case.h5"
    write_sample(out)
    before = out.read_bytes()
    with pytest.raises(RuntimeError):
        write_sample(out, frames=failing_frames())
    assert out.read_bytes() == before
    assert not partial_path(out).exists()


def test_streaming_writer(tmp_path):
    out = tmp_path / "long.h5"
    h = history(90)
    with ResultWriter(out, config_yaml=CONFIG, provenance=collect()) as w:
        for a in range(0, 90, 30):
            w.append_history({k: v[a:a + 30] for k, v in h.items()})
            w.add_frame(next(frames(k=1, seed=a)))
            assert partial_path(out).exists() and not out.exists()
        with pytest.raises(ValueError, match="history names changed"):
            w.append_history({"time_s": np.zeros(2)})
        w.set_summary({"steps": 90})
    r = read_result(out)
    for k in h:
        np.testing.assert_array_equal(r.history[k], h[k])
    assert len(r.frames) == 3 and r.summary == {"steps": 90}
    with pytest.raises(RuntimeError, match="already finalized"):
        w.add_frame({"x_m": np.zeros(2)})


def test_streaming_writer_abort_and_exception(tmp_path):
    out = tmp_path / "a.h5"
    w = ResultWriter(out, config_yaml=CONFIG, provenance={})
    w.append_history({"time_s": np.zeros(3)})
    w.abort()
    assert list(tmp_path.iterdir()) == []
    with pytest.raises(ZeroDivisionError):
        with ResultWriter(out, config_yaml=CONFIG, provenance={}) as w:
            w.add_frame({"x_m": np.zeros(4)})
            1 / 0
    assert list(tmp_path.iterdir()) == []


KILL_SCRIPT = textwrap.dedent("""
    import sys, numpy as np
    from cfrpcut.results.hdf5 import ResultWriter
    w = ResultWriter(sys.argv[1], config_yaml="a: 1\\n", provenance={"host": "x"})
    i = 0
    while True:
        w.append_history({"time_s": np.arange(1000.0)})
        w.add_frame({"position_m": np.random.default_rng(i).random((20000, 2))})
        w._f.flush()
        if i == 0:
            print("writing", flush=True)
        i += 1
""")


def test_killed_writer_leaves_no_file_under_the_final_name(tmp_path):
    out = tmp_path / "killed.h5"
    env = dict(os.environ, PYTHONPATH=str(REPO), NUMBA_NUM_THREADS="1")
    proc = subprocess.Popen([sys.executable, "-c", KILL_SCRIPT, str(out)], stdout=subprocess.PIPE, env=env)
    try:
        assert proc.stdout.readline().strip() == b"writing"
        time.sleep(0.3)  # let it write a few more frames, then kill it mid-stream
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=30)
    assert proc.returncode == -signal.SIGKILL
    assert not out.exists()
    assert partial_path(out).exists()  # the stale partial is what a resume would find
    with pytest.raises(ResultFileError):
        read_result(partial_path(out))


# --- broken files -------------------------------------------------------------------------
def one_line_error(path, fn=read_result):
    with pytest.raises(ResultFileError) as e:
        fn(path)
    msg = str(e.value)
    assert "\n" not in msg and msg.startswith(str(path) + ": ")
    return e.value.reason


def test_missing_empty_directory_and_not_hdf5(tmp_path):
    assert one_line_error(tmp_path / "nope.h5") == "no such file"
    (tmp_path / "empty.h5").write_bytes(b"")
    assert one_line_error(tmp_path / "empty.h5") == "empty file"
    (tmp_path / "text.h5").write_text("dimension: 2\n")
    assert "not an HDF5 file" in one_line_error(tmp_path / "text.h5")
    assert "directory" in one_line_error(tmp_path)
    with h5py.File(tmp_path / "other.h5", "w") as f:
        f["x"] = 1.0
    assert "not a cfrpcut result" in one_line_error(tmp_path / "other.h5")
    (tmp_path / "a.h5").symlink_to(tmp_path / "b.h5")
    (tmp_path / "b.h5").symlink_to(tmp_path / "a.h5")
    assert one_line_error(tmp_path / "a.h5").startswith("cannot read (Too many levels")


@pytest.mark.parametrize("fraction", [0.9, 0.5, 0.1, 0.001])
def test_truncated_file(tmp_path, fraction):
    good = tmp_path / "good.h5"
    write_sample(good, frames=list(frames(k=3, n=3000)))
    data = good.read_bytes()
    bad = tmp_path / "cut.h5"
    bad.write_bytes(data[: max(8, int(len(data) * fraction))])
    reason = one_line_error(bad, check_result)
    assert "truncated" in reason or "corrupted" in reason


def corrupt_chunk(path, dataset):
    with h5py.File(path, "r") as f:
        info = f[dataset].id.get_chunk_info(0)
    with open(path, "r+b") as fh:
        fh.seek(info.byte_offset + info.size // 2)
        b = fh.read(4)
        fh.seek(info.byte_offset + info.size // 2)
        fh.write(bytes(x ^ 0xFF for x in b))


def test_corrupted_history_is_detected_on_read(tmp_path):
    p = tmp_path / "c.h5"
    write_sample(p)
    corrupt_chunk(p, "history/Fc_N_per_mm")
    assert "corrupted data in /history/Fc_N_per_mm" in one_line_error(p)


def test_corrupted_frame_is_detected_by_check_and_on_access(tmp_path):
    p = tmp_path / "c.h5"
    write_sample(p, frames=list(frames(k=2, n=3000)))
    corrupt_chunk(p, "frames/00001/position_m")
    r = read_result(p)  # frames are lazy
    r.frames[0]
    with pytest.raises(ResultFileError, match="/frames/00001/position_m"):
        r.frames[1]
    assert "corrupted data in /frames/00001/position_m" in one_line_error(p, check_result)


@pytest.mark.parametrize("tamper, expect", [
    (lambda f: f.attrs.__setitem__("schema_version", 99), "schema version 99, this cfrpcut reads version 1"),
    (lambda f: f.attrs.__setitem__("complete", False), "incomplete"),
    (lambda f: f.__delitem__("history"), "missing group /history"),
    (lambda f: f.__delitem__("summary"), "missing group /summary"),
    (lambda f: f.attrs.__setitem__("n_frames", 7), "n_frames says 7"),
    (lambda f: f["config"].attrs.__setitem__("sha256", "0" * 64), "/config does not match its checksum"),
])
def test_schema_problems_give_one_line_reasons(tmp_path, tamper, expect):
    p = tmp_path / "t.h5"
    write_sample(p)
    with h5py.File(p, "r+") as f:
        tamper(f)
    assert expect in one_line_error(p)


def _replace(f, name, value):
    del f[name]
    f[name] = value


@pytest.mark.parametrize("tamper, expect", [
    (lambda f: _replace(f, "scene", np.arange(3)), "/scene is not a group"),
    (lambda f: _replace(f, "history", np.arange(3)), "/history is not a group"),
    (lambda f: f["scene"].create_group("extra"), "corrupted data in file structure"),
    (lambda f: _replace(f, "frames/00001", [1.0]), "frame 00001 is not a group with position_m"),
    (lambda f: f["frames/00000"].__delitem__("position_m"), "frame 00000 is not a group"),
])
def test_another_layout_gives_one_line_reasons(tmp_path, tamper, expect):
    """A file of the right format whose groups and frames have another layout (a dataset
    where a group belongs, a frame without positions): one line, not an AttributeError."""
    p = tmp_path / "t.h5"
    write_sample(p, frames=list(frames(k=2)))
    with h5py.File(p, "r+") as f:
        tamper(f)
    assert expect in one_line_error(p, check_result)


def test_unwritable_or_missing_output_directory(tmp_path):
    with pytest.raises(ResultFileError, match="does not exist"):
        write_sample(tmp_path / "no" / "case.h5")
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o500)
    try:
        if os.access(ro, os.W_OK):  # running as root: permissions are not enforced
            pytest.skip("permissions are not enforced for this user")
        with pytest.raises(ResultFileError, match="not writable"):
            write_sample(ro / "case.h5")
        assert list(ro.iterdir()) == []
    finally:
        ro.chmod(0o700)


def test_unit_of_names():
    assert unit_of("time_s") == "s"
    assert unit_of("Fc_N_per_mm") == "N/mm"
    assert unit_of("position_m") == "m"
    assert unit_of("velocity_m_per_s") == "m/s"
    assert unit_of("box_um") == "um"
    assert unit_of("phase") == "1" and unit_of("eps_pl") == "1" and unit_of("s") == "1"


def test_explicit_unit_overrides_the_suffix(tmp_path):
    p = tmp_path / "u.h5"
    write_sample(p, history={"time_s": np.zeros(3), "damage": (np.ones(3), "J")})
    assert read_result(p).history_units == {"time_s": "s", "damage": "J"}


FSIZE_SCRIPT = textwrap.dedent("""
    import resource, signal, sys, numpy as np
    from cfrpcut.results.hdf5 import ResultFileError, write_result
    signal.signal(signal.SIGXFSZ, signal.SIG_IGN)  # writes past the limit fail with EFBIG instead
    resource.setrlimit(resource.RLIMIT_FSIZE, (200_000, 200_000))
    rng = np.random.default_rng(0)
    frames = ({"position_m": rng.random((20000, 2))} for _ in range(10))
    try:
        write_result(sys.argv[1], config_yaml="a: 1\\n", provenance={}, frames=frames)
    except ResultFileError as e:
        print("ERROR", e)
        sys.exit(3)
    print("written")
""")


def test_disk_full_during_the_write_leaves_nothing(tmp_path):
    # the file-size limit stands in for a full disk: both make write() fail with an OSError
    out = tmp_path / "full.h5"
    env = dict(os.environ, PYTHONPATH=str(REPO), NUMBA_NUM_THREADS="1")
    res = subprocess.run([sys.executable, "-c", FSIZE_SCRIPT, str(out)], capture_output=True, text=True,
                         env=env, timeout=120)
    # exit 3 from the script; HDF5 2.0.0 keeps a file whose writes failed open and crashes
    # in its own clean-up at interpreter exit (SIGSEGV) after our error was reported and the
    # partial file removed — accepted here, since what we guarantee is the file system state
    assert res.returncode in (3, -signal.SIGSEGV), res.stdout + res.stderr
    line = res.stdout.strip()
    assert line.startswith(f"ERROR {out}: write failed, nothing kept") and "\n" not in line
    assert list(tmp_path.iterdir()) == []


def test_size_estimate_bounds_the_real_file_and_space_is_checked(tmp_path):
    n, k = 20000, 4
    rng = np.random.default_rng(0)
    fr = [{"time_s": 0.1 * i, "position_m": rng.random((n, 2)), "velocity_m_per_s": rng.random((n, 2)),
           "phase": np.zeros(n, np.int8), "eps_pl": rng.random(n), "von_mises_Pa": rng.random(n),
           "damage": rng.random(n), "alive": np.ones(n, bool)} for i in range(k)]
    h = {f"e{j}_J": rng.random(5000) for j in range(16)}
    p = write_result(tmp_path / "big.h5", config_yaml=CONFIG, provenance=collect(), history=h, frames=fr,
                     scene=scene_arrays())
    size = p.stat().st_size
    est = estimate_result_bytes(n_nodes=n, n_frames=k, n_history=5000)
    # an upper bound (random data does not compress), and not a wild one: within 2x + overhead
    assert size <= est <= 2 * size + (2 << 20)
    check_disk_space(tmp_path / "x.h5", 1000)
    with pytest.raises(ResultFileError, match="needs about .* MB but only .* MB are free"):
        check_disk_space(tmp_path / "x.h5", 1 << 62)
