"""Issue 8 "nothing lost" for single runs: checkpoints, --resume, SIGINT/SIGTERM, SIGKILL.

Real `python -m cfrpcut.cli run` subprocesses on a very small SPH case (the quickstart with a
4 µm cut, 646 particles, ~4600 steps, a few seconds). Checkpoints every 300 steps
(CFRPCUT_CHECKPOINT_STEPS) so that the first one exists long before the run ends. The
comparisons are exact (bit for bit): the engine's arithmetic does not depend on where blocks
end (docs/engine.md), so any difference means state, history or frames were lost or mixed.
"""

from __future__ import annotations

import json
import os
import re
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import h5py
import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
CONFIG = ROOT / "configs" / "quickstart.yaml"
SETS = ["--set", "cut.length_um=4", "--set", "output.n_frames=3", "--set", "runtime.progress=false"]
NAME = "quickstart"
RESULT_FILES = [f"{NAME}.h5", f"{NAME}.xdmf", f"{NAME}.xdmf.h5"]  # the result and its ParaView index
TIMEOUT_S = 600  # generous: a cold Numba cache compiles the SPH kernels first (about 2 min)


def _env(**extra) -> dict:
    env = dict(os.environ, NUMBA_NUM_THREADS="1", PYTHONUNBUFFERED="1")
    env.pop("CFRPCUT_SOLVER", None)
    env.pop("CFRPCUT_CHECKPOINT_SECONDS", None)
    env.pop("CFRPCUT_CHECKPOINT_STEPS", None)
    env.update(extra)
    return env


def _cmd(out: Path, *more: str) -> list[str]:
    return [sys.executable, "-m", "cfrpcut.cli", "run", str(CONFIG), "--out", str(out), *SETS, *more]


def _run(out: Path, *more: str, **env) -> subprocess.CompletedProcess:
    return subprocess.run(_cmd(out, *more), capture_output=True, text=True, cwd=ROOT,
                          env=_env(**env), timeout=TIMEOUT_S)


def _ckdir(out: Path) -> Path:
    return out / f".{NAME}.ckpt"


def _start_and_wait_for_checkpoint(out: Path, cmd=None, ckdir=None) -> subprocess.Popen:
    """Start a run (default: the quickstart's) checkpointing every 300 steps; return once its
    first checkpoint exists (in ckdir, default the quickstart's)."""
    p = subprocess.Popen(cmd or _cmd(out), stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                         text=True, cwd=ROOT, env=_env(CFRPCUT_CHECKPOINT_STEPS="300"))
    ckdir = ckdir or _ckdir(out)
    deadline = time.monotonic() + TIMEOUT_S
    while not (ckdir / "checkpoint.json").exists():
        if p.poll() is not None:
            out_, err = p.communicate()
            pytest.fail(f"the run ended (rc {p.returncode}) before its first checkpoint:\n{out_}\n{err}")
        if time.monotonic() > deadline:
            p.kill()
            pytest.fail("no checkpoint within the time limit")
        time.sleep(0.02)
    return p


def _history(path: Path) -> dict:
    with h5py.File(path, "r") as f:
        return {k: f["history"][k][()] for k in f["history"]}


def _frames(path: Path) -> dict:
    with h5py.File(path, "r") as f:
        return {(g, k): f["frames"][g][k][()] for g in f["frames"] for k in f["frames"][g]}


def _assert_same_result(a: Path, b: Path) -> None:
    ha, hb = _history(a), _history(b)
    assert sorted(ha) == sorted(hb)
    assert ha["step"].size > 100
    for k in ha:  # bit for bit: no tolerance (see the module docstring)
        assert ha[k].shape == hb[k].shape and np.array_equal(ha[k], hb[k], equal_nan=True), k
    fa, fb = _frames(a), _frames(b)
    assert sorted(fa) == sorted(fb) and len({g for g, _ in fa}) == 3
    for k in fa:
        assert np.array_equal(fa[k], fb[k], equal_nan=True), k


@pytest.fixture(scope="module")
def reference(tmp_path_factory) -> Path:
    """An uninterrupted run (default schedule: no checkpoint within its few seconds)."""
    out = tmp_path_factory.mktemp("reference")
    r = _run(out)
    assert r.returncode == 0, r.stderr
    assert not _ckdir(out).exists()  # a completed run leaves no checkpoint behind
    return out / f"{NAME}.h5"


@pytest.fixture(scope="module")
def killed(tmp_path_factory) -> Path:
    """A run killed with SIGKILL right after its first checkpoint."""
    out = tmp_path_factory.mktemp("killed")
    p = _start_and_wait_for_checkpoint(out)
    p.send_signal(signal.SIGKILL)
    p.communicate(timeout=60)
    assert p.returncode == -signal.SIGKILL
    assert not (out / f"{NAME}.h5").exists()
    assert (out / f".{NAME}.h5.partial").exists()  # what a killed run leaves
    return out


def test_sigkill_then_resume_is_bit_identical(reference, killed, tmp_path):
    out = tmp_path / "resumed"
    shutil.copytree(killed, out)
    meta = json.loads((_ckdir(out) / "checkpoint.json").read_text())
    r = _run(out, "--resume")
    assert r.returncode == 0, r.stderr
    m = re.search(r"resumed from step (\d+)", r.stdout)
    assert m and int(m.group(1)) > 0, r.stdout
    assert int(m.group(1)) == meta["step"]
    assert "stale partial result" in r.stdout  # the killed run's .partial, reported and removed
    _assert_same_result(reference, out / f"{NAME}.h5")
    with h5py.File(out / f"{NAME}.h5", "r") as f:
        assert f.attrs["complete"]
        assert int(f["provenance"].attrs["resumed_from_step"]) == meta["step"]
    assert sorted(p.name for p in out.iterdir()) == RESULT_FILES  # no partial, no checkpoint


def test_stale_output_without_resume_restarts_cleanly(reference, killed, tmp_path):
    out = tmp_path / "restarted"
    shutil.copytree(killed, out)
    r = _run(out)
    assert r.returncode == 0, r.stderr
    assert re.search(r"stale partial result .*\.quickstart\.h5\.partial.*removed", r.stdout), r.stdout
    assert re.search(r"found a checkpoint at step \d+ .*restarting from step 0", r.stdout), r.stdout
    assert "resumed from" not in r.stdout
    _assert_same_result(reference, out / f"{NAME}.h5")  # a clean restart, nothing mixed in
    assert sorted(p.name for p in out.iterdir()) == RESULT_FILES


@pytest.mark.parametrize("sig, code", [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_signal_writes_checkpoint_and_resume_hint(tmp_path, sig, code):
    out = tmp_path / "interrupted"
    p = _start_and_wait_for_checkpoint(out)
    first = json.loads((_ckdir(out) / "checkpoint.json").read_text())["step"]
    p.send_signal(sig)
    stdout, stderr = p.communicate(timeout=120)
    assert p.returncode == code, stderr
    assert not (out / f"{NAME}.h5").exists() and not (out / f".{NAME}.h5.partial").exists()
    meta = json.loads((_ckdir(out) / "checkpoint.json").read_text())
    assert meta["step"] > first  # the signal wrote a fresh checkpoint, later than the first
    assert f"interrupted by {signal.Signals(sig).name}: checkpoint at step {meta['step']}" in stderr
    assert "resume with: cfrpcut run" in stderr and stderr.rstrip().endswith("--resume")
    assert "--set cut.length_um=4" in stderr  # the hint repeats the overrides
    assert "Traceback" not in stderr

    if sig == signal.SIGINT:
        # --resume with another physics config is refused: one line, exit 2, nothing touched
        before = sorted(x.name for x in _ckdir(out).iterdir())
        r = _run(out, "--set", "cut.length_um=5", "--resume")
        assert r.returncode == 2
        lines = r.stderr.strip().splitlines()
        assert len(lines) == 1 and "different config" in lines[0] and "physics hash" in lines[0]
        assert not (out / f"{NAME}.h5").exists()
        assert sorted(x.name for x in _ckdir(out).iterdir()) == before
        # other output settings than the checkpoint's: refused, naming the field
        r = _run(out, "--set", "output.history_interval_steps=20", "--resume")
        assert r.returncode == 2 and "output.history_interval_steps" in r.stderr
        assert len(r.stderr.strip().splitlines()) == 1


_GMSH_SIGTERM = """
import os, signal, sys, time
got = []
signal.signal(signal.SIGTERM, lambda s, f: got.append(s))
import gmsh
if sys.argv[1] == "kept":
    from cfrpcut.fem.mesh import _initialize_gmsh
    _initialize_gmsh(gmsh)
else:
    gmsh.initialize(["-noenv"], readConfigFiles=False, interruptible=False)
gmsh.finalize()
os.kill(os.getpid(), signal.SIGTERM)
time.sleep(0.5)
print("handled" if got == [signal.SIGTERM] else "not handled")
"""


@pytest.mark.parametrize("how, handled", [("kept", True), ("raw", False)])
def test_the_mesher_keeps_the_sigterm_handler(how, handled):
    """Gmsh's initialize installs its own C handler for SIGTERM, under which SIGTERM ends the
    process at once (control: "raw"); `fem.mesh._initialize_gmsh` puts Python's back."""
    r = subprocess.run([sys.executable, "-c", _GMSH_SIGTERM, how], capture_output=True, text=True,
                       cwd=ROOT, timeout=120)
    assert ("handled" == r.stdout.strip()) is handled, (r.returncode, r.stdout, r.stderr)


def test_sigterm_checkpoints_a_fem_run(tmp_path):
    """SIGTERM while a FEM case steps writes a checkpoint and exits 143, as for SPH (it ended
    the run at once, with no checkpoint, while Gmsh's handler was in place: found when a
    campaign was stopped and its FEM worker lost 4 minutes of a run)."""
    name = "fem-2d-90deg"
    out = tmp_path / "fem"
    cmd = [sys.executable, "-m", "cfrpcut.cli", "run", str(ROOT / "configs" / f"{name}.yaml"),
           "--out", str(out), "--set", "cut.length_um=10", "--set", "output.n_frames=3",
           "--set", "runtime.progress=false"]
    p = _start_and_wait_for_checkpoint(out, cmd, out / f".{name}.ckpt")
    ck = out / f".{name}.ckpt" / "checkpoint.json"
    first = json.loads(ck.read_text())["step"]
    p.send_signal(signal.SIGTERM)
    stdout, stderr = p.communicate(timeout=120)
    assert p.returncode == 143, (stdout, stderr)
    meta = json.loads(ck.read_text())
    assert meta["step"] > first  # the signal wrote a fresh checkpoint
    assert f"interrupted by SIGTERM: checkpoint at step {meta['step']}" in stderr
    assert not (out / f"{name}.h5").exists()


def test_resume_without_checkpoint_starts_at_step_zero(tmp_path):
    # the scene-only path (fast): --resume with nothing to resume says so and runs
    r = _run(tmp_path, "--resume", CFRPCUT_SOLVER="none")
    assert r.returncode == 0, r.stderr
    assert "no checkpoint" in r.stdout and "starting from step 0" in r.stdout
    assert (tmp_path / f"{NAME}.h5").exists()


@pytest.mark.solver
def test_a_run_that_compiles_its_kernels_equals_one_that_loads_them(tmp_path):
    """The 12 µm quickstart on two threads, first with an empty Numba cache (the run compiles
    every kernel and fills the cache), then again on that cache: the same result, bit for bit.
    With fused multiply–adds allowed (`contract` in the kernels' fast-math flags,
    cfrpcut.numerics) the two parted at round-off at step 3506 of 7512 and then diverged."""
    cache = tmp_path / "numba-cache"
    results = []
    for name in ("compiled", "cached"):
        out = tmp_path / name
        cmd = [sys.executable, "-m", "cfrpcut.cli", "run", str(CONFIG), "--out", str(out),
               "--set", "cut.length_um=12", "--set", "output.n_frames=3",
               "--set", "runtime.progress=false"]
        r = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT, timeout=TIMEOUT_S,
                           env=_env(NUMBA_CACHE_DIR=str(cache), NUMBA_NUM_THREADS="2"))
        assert r.returncode == 0, r.stderr
        results.append(out / f"{NAME}.h5")
    assert any(cache.rglob("*.nbi"))  # the second run had a cache to load
    _assert_same_result(*results)


def test_run_case_resume_keyword_and_progress(reference, killed, tmp_path, capsys):
    """The library path a campaign uses: run_case(..., resume=True, progress=cb)."""
    from cfrpcut.config import load_case
    from cfrpcut.runner import run_case

    out = tmp_path / "library"
    shutil.copytree(killed, out)
    step0 = json.loads((_ckdir(out) / "checkpoint.json").read_text())["step"]
    case = load_case(CONFIG, [s for s in SETS if s != "--set"])
    calls = []
    path = run_case(case, out, resume=True, progress=lambda f, st: calls.append((f, st.step)))
    assert f"resumed from step {step0} " in capsys.readouterr().out
    assert calls and calls[0][1] > step0 and calls[-1][0] == pytest.approx(1.0, abs=1e-3)
    _assert_same_result(reference, path)


def test_campaign_runner_takes_resume_and_progress():
    from cfrpcut.campaign.executors import _takes
    from cfrpcut.runner import run_case

    assert _takes(run_case, "resume") and _takes(run_case, "progress")


def test_checkpoint_names_are_not_results(tmp_path):
    from cfrpcut.checkpoint import checkpoint_dir

    d = checkpoint_dir(tmp_path, NAME)
    assert d.name.startswith(".") and not d.name.endswith(".h5")


def test_interruption_pickles_for_worker_processes():
    import pickle

    from cfrpcut.checkpoint import RunInterrupted

    e = pickle.loads(pickle.dumps(RunInterrupted(signal.SIGTERM, Path("/x/.c.ckpt"), 7)))
    assert isinstance(e, KeyboardInterrupt) and e.exit_code == 143 and e.step == 7


def test_schedule_first_within_a_minute_then_every_interval(monkeypatch):
    from types import SimpleNamespace

    from cfrpcut import checkpoint as C
    from cfrpcut.config.case import Runtime

    monkeypatch.delenv(C.ENV_SECONDS, raising=False)
    monkeypatch.setenv(C.ENV_STEPS, "100")
    case = SimpleNamespace(name=NAME, runtime=Runtime())  # the default schedule
    ck = C.Checkpointer(case, "/nonexistent")
    clock = [1000.0]
    monkeypatch.setattr(C.time, "perf_counter", lambda: clock[0])
    ck.restore(SimpleNamespace(step=1))  # not resuming: starts the clocks
    assert not ck.due(SimpleNamespace(step=100))      # 99 steps, 0 s
    assert ck.due(SimpleNamespace(step=101))          # 100 steps
    clock[0] += C.FIRST_CHECKPOINT_S - 1
    assert not ck.due(SimpleNamespace(step=50))
    clock[0] += 1
    assert ck.due(SimpleNamespace(step=50))           # the first within a minute
    ck.n_saved, ck.last_wall, ck.last_step = 1, clock[0], 50
    clock[0] += C.FIRST_CHECKPOINT_S
    assert not ck.due(SimpleNamespace(step=60))       # later ones: every CHECKPOINT_EVERY_S
    clock[0] += C.CHECKPOINT_EVERY_S - C.FIRST_CHECKPOINT_S
    assert ck.due(SimpleNamespace(step=60))


def test_schedule_from_the_config_runtime_block(monkeypatch):
    """runtime.checkpoint_every_steps / _every_s set the schedule when no override is set."""
    from types import SimpleNamespace

    from cfrpcut import checkpoint as C
    from cfrpcut.config.case import Runtime

    monkeypatch.delenv(C.ENV_SECONDS, raising=False)
    monkeypatch.delenv(C.ENV_STEPS, raising=False)
    rt = Runtime(checkpoint_every_steps=50, checkpoint_every_s=0.0)
    ck = C.Checkpointer(SimpleNamespace(name=NAME, runtime=rt), "/nonexistent")
    assert ck.every_steps == 50 and ck.every_s == 0.0
    monkeypatch.setenv(C.ENV_STEPS, "7")  # the environment wins
    ck = C.Checkpointer(SimpleNamespace(name=NAME, runtime=rt), "/nonexistent")
    assert ck.every_steps == 7


def test_a_signal_before_stepping_is_reported_whatever_it_surfaces_as():
    """A signal that lands inside a compiled function or the JIT compiler surfaces as another
    exception (numba raises SystemError or RuntimeError): `on_signals` reports it as the
    interruption, with no checkpoint; an error without a signal passes through as it is."""
    from cfrpcut.checkpoint import RunInterrupted, on_signals

    before = signal.getsignal(signal.SIGINT)  # whatever the session has (a library may set one)
    with pytest.raises(RunInterrupted) as e:
        with on_signals():
            try:
                os.kill(os.getpid(), signal.SIGINT)
                time.sleep(5)                       # the handler raises at once
            except RunInterrupted:
                raise SystemError("returned a result with an exception set") from None
    assert e.value.checkpoint is None and e.value.exit_code == 130
    assert "stopped before stepping started" in str(e.value)
    with pytest.raises(SystemError):
        with on_signals():
            raise SystemError("a genuine error")
    assert signal.getsignal(signal.SIGINT) is before  # restored


_AFTERMATH = """
import ctypes, signal, sys
from llvmlite.binding.ffi import ObjectRef
from cfrpcut.checkpoint import RunInterrupted, quiet_signal_aftermath
class Mine:
    def __del__(self):
        raise AttributeError("not llvmlite's")
def callback():
    raise RunInterrupted(signal.SIGINT, None, None)
if sys.argv[1] == "quiet":
    quiet_signal_aftermath()
    quiet_signal_aftermath()  # installed once
if sys.argv[2] == "half-built":
    ref = ObjectRef.__new__(ObjectRef)  # a constructor that a signal cut short: no pointer set
    del ref
elif sys.argv[2] == "callback":
    ctypes.CFUNCTYPE(None)(callback)()  # ctypes swallows what a callback raises
else:
    m = Mine()
    del m
"""


@pytest.mark.parametrize("mode, what, printed", [
    ("quiet", "half-built", False),  # the half-built llvmlite object: silenced
    ("quiet", "callback", False),    # the RunInterrupted a ctypes callback swallowed: silenced
    ("none", "half-built", True),    # controls: Python prints both when nothing filters
    ("none", "callback", True),
    ("quiet", "mine", True),         # any other failing __del__ is still printed
])
def test_the_aftermath_of_a_signal_in_the_jit_compiler_prints_nothing(mode, what, printed):
    """SIGINT while the kernels compile can land inside llvmlite: in an object's constructor
    (its `__del__` then fails) or in a ctypes callback (which swallows the interruption and
    prints it). After an interruption both are silenced, so the CLI's error stays one line;
    nothing else is."""
    r = subprocess.run([sys.executable, "-c", _AFTERMATH, mode, what], capture_output=True,
                       text=True, cwd=ROOT, timeout=120)
    assert r.returncode == 0, r.stderr
    assert ("Exception ignored" in r.stderr) is printed, r.stderr
    if what == "mine":
        assert "not llvmlite's" in r.stderr


def test_a_swallowed_signal_before_stepping_still_stops_the_run():
    """The interruption raised inside a ctypes callback never reaches the run: the block under
    `on_signals` ends normally and raises it then; a Checkpointer that got it before stepping
    refuses to start stepping."""
    from types import SimpleNamespace

    from cfrpcut.checkpoint import Checkpointer, RunInterrupted, on_signals
    from cfrpcut.config.case import Runtime

    with pytest.raises(RunInterrupted) as e:
        with on_signals():
            try:
                os.kill(os.getpid(), signal.SIGINT)
                time.sleep(5)
            except RunInterrupted:
                pass  # what llvmlite's callback does
    assert e.value.checkpoint is None and e.value.exit_code == 130
    # a second Ctrl-C after a swallowed one stops the run at once, not at the block's end
    slept = False
    with pytest.raises(RunInterrupted):
        with on_signals():
            try:
                os.kill(os.getpid(), signal.SIGINT)
                time.sleep(5)
            except RunInterrupted:
                pass
            os.kill(os.getpid(), signal.SIGINT)
            time.sleep(5)
            slept = True
    assert not slept
    ck = Checkpointer(SimpleNamespace(name=NAME, runtime=Runtime()), "/nonexistent")
    ck.signum = signal.SIGTERM
    with pytest.raises(RunInterrupted) as e:
        ck.restore(None)
    assert e.value.checkpoint is None and e.value.exit_code == 143


def test_sigint_while_the_kernels_compile_exits_130_in_one_line(tmp_path):
    """With an empty Numba cache the first ~90 s of a run build the scene and compile: SIGINT
    there stops the run at once, in one line, exit 130, with nothing left in the output but
    an earlier run's result, untouched, which a second line names as not this run's."""
    out = tmp_path / "compiling"
    out.mkdir()
    earlier = out / f"{NAME}.h5"
    earlier.write_bytes(b"an earlier run's result")
    p = subprocess.Popen(_cmd(out), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                         cwd=ROOT, env=_env(NUMBA_CACHE_DIR=str(tmp_path / "empty-cache")))
    assert p.stdout.readline().startswith("case ")  # the CLI has loaded the case
    time.sleep(1.0)
    p.send_signal(signal.SIGINT)
    stdout, stderr = p.communicate(timeout=120)
    assert p.returncode == 130, stderr
    lines = stderr.strip().splitlines()
    assert len(lines) == 2 and "interrupted by SIGINT: stopped before stepping started" in lines[0], stderr
    assert lines[1] == f"note: {earlier} is the result of an earlier run, not of this one"
    assert list(out.iterdir()) == [earlier] and earlier.read_bytes() == b"an earlier run's result"


def test_a_second_run_into_the_same_output_is_refused(tmp_path, monkeypatch):
    """One run per result name and directory: while one holds `.NAME.lock`, another stops
    before any work with a one-line RunError, leaving the first's files alone; the lock file
    goes with the run that held it."""
    from cfrpcut.config import load_case
    from cfrpcut.locks import exclusive
    from cfrpcut.runner import RunError, run_case

    monkeypatch.setenv("CFRPCUT_SOLVER", "none")
    case = load_case(CONFIG, [s for s in SETS if s != "--set"])
    partial = tmp_path / f".{NAME}.h5.partial"
    partial.write_bytes(b"the first run's partial result")
    with exclusive(tmp_path / f".{NAME}.lock", "held by the test", RuntimeError):
        with pytest.raises(RunError, match="another run is writing quickstart.h5 here"):
            run_case(case, tmp_path)
        assert partial.read_bytes() == b"the first run's partial result"
    partial.unlink()
    assert run_case(case, tmp_path).is_file()
    assert sorted(p.name for p in tmp_path.iterdir()) == [f"{NAME}.h5"]


def test_a_result_name_taken_by_a_directory_is_refused_up_front(tmp_path):
    (tmp_path / f"{NAME}.h5" / "sub").mkdir(parents=True)
    r = _run(tmp_path, CFRPCUT_SOLVER="none")
    assert r.returncode == 2
    assert r.stderr.strip().splitlines() == [
        f"error: {tmp_path / (NAME + '.h5')}: the result's name is taken by something that is not "
        f"a file; move it or use another --out"]


def test_a_damaged_checkpoint_frame_is_a_one_line_error(killed, tmp_path):
    out = tmp_path / "badframe"
    shutil.copytree(killed, out)
    frame = _ckdir(out) / "frame-00000.npz"
    assert frame.is_file()
    frame.write_bytes(frame.read_bytes()[:100])          # truncated
    r = _run(out, "--resume")
    assert r.returncode == 2, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "frame-00000.npz: cannot resume from it" in lines[0], r.stderr
    assert not (out / f"{NAME}.h5").exists() and not (out / f".{NAME}.h5.partial").exists()
