"""Checkpoints of a single run: naming, schedule, write/restore, stale-output detection
and SIGINT/SIGTERM handling (docs/checkpoints.md; issue 8 "nothing lost").

Layout, next to the result `OUT/NAME.h5` (a hidden directory, never a `.h5`, so nobody takes
it for a result)::

    OUT/.NAME.ckpt/state.npz        every engine and method array and the history
                                    (`EngineState.save`) plus `meta` (JSON, see below);
                                    replaced atomically, the last one is always whole
    OUT/.NAME.ckpt/checkpoint.json  the same meta for people and tools (written after state.npz;
                                    the copy inside state.npz is the one that counts)
    OUT/.NAME.ckpt/frame-00000.npz  the field frames written so far, one file each, written
                                    when the frame is written to the result

meta: physics hash (`Case.physics_hash()`), the output settings that shape the result, step,
time, number of frames written, package version, UTC time. A resume replays the frames and
the full history into a fresh result file, so the result is still written atomically at the
end and its history is bit-identical to an uninterrupted run (the engine's arithmetic does
not depend on where blocks end, docs/engine.md).

Schedule: after a block (≤ 2 s of stepping) once FIRST_CHECKPOINT_S seconds of stepping have
passed, then every `runtime.checkpoint_every_s` seconds (default CHECKPOINT_EVERY_S); in
addition every `runtime.checkpoint_every_steps` steps if > 0. The environment variables
CFRPCUT_CHECKPOINT_SECONDS=M and CFRPCUT_CHECKPOINT_STEPS=N override them (tests); the first
wall-time checkpoint comes after min(M, FIRST_CHECKPOINT_S); M = 0 switches wall-time
checkpoints off.
"""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import signal
import sys
import threading
import time
import types
import zipfile
from pathlib import Path

import numpy as np

# the first checkpoint within a minute of the start of stepping (issue 8)
FIRST_CHECKPOINT_S = 60.0
# then one every 10 minutes: writing a state costs well under a second for 1e5 particles
CHECKPOINT_EVERY_S = 600.0
ENV_STEPS = "CFRPCUT_CHECKPOINT_STEPS"
ENV_SECONDS = "CFRPCUT_CHECKPOINT_SECONDS"
FORMAT = "cfrpcut-checkpoint-1"
# output settings that shape the result file: a resume with other values is refused too
OUTPUT_FIELDS = ("n_frames", "history_interval_steps", "frames_float32")

EXIT_SIGINT = 130
EXIT_SIGTERM = 143


class CheckpointError(Exception):
    """A checkpoint that cannot be used (other config, unreadable); one line."""


class RunInterrupted(KeyboardInterrupt):
    """SIGINT/SIGTERM during a run: a checkpoint was written (if stepping had started).

    A KeyboardInterrupt, so callers that record interruptions (campaigns) see one."""

    def __init__(self, signum: int, checkpoint: "Path | None", step: int | None):
        self.signum, self.checkpoint, self.step = signum, checkpoint, step
        name = signal.Signals(signum).name
        where = (f"checkpoint at step {step} written to {checkpoint}" if checkpoint is not None
                 else "stopped before stepping started, no checkpoint")
        super().__init__(f"interrupted by {name}: {where}")

    def __reduce__(self):  # picklable across worker processes (campaigns)
        return (type(self), (self.signum, self.checkpoint, self.step))

    @property
    def exit_code(self) -> int:
        return EXIT_SIGTERM if self.signum == signal.SIGTERM else EXIT_SIGINT


def checkpoint_dir(out_dir, name: str) -> Path:
    return Path(out_dir) / f".{name}.ckpt"


def _env_number(name: str, default, kind=float):
    raw = os.environ.get(name, "").strip()
    if not raw:
        return default
    try:
        value = kind(raw)
    except ValueError:
        raise CheckpointError(f"{name} = {raw!r}: must be a number") from None
    if value < 0:
        raise CheckpointError(f"{name} = {raw!r}: must be >= 0")
    return value


def output_settings(case) -> dict:
    return {k: getattr(case.output, k) for k in OUTPUT_FIELDS}


# ---------------------------------------------------------------------------- reading
def read_meta(ckdir: Path) -> dict:
    """The meta stored inside `ckdir/state.npz` (raises CheckpointError if unreadable)."""
    path = Path(ckdir) / "state.npz"
    try:
        with np.load(path, allow_pickle=False) as z:
            meta = json.loads(str(z["meta"][()]))
    except (OSError, KeyError, ValueError, zipfile.BadZipFile) as e:
        raise CheckpointError(f"{path}: unreadable checkpoint ({type(e).__name__}: "
                              f"{' '.join(str(e).split())}); delete it or run without --resume") from None
    if meta.get("format") != FORMAT:
        raise CheckpointError(f"{path}: not a {FORMAT} checkpoint")
    return meta


def has_checkpoint(ckdir: Path) -> bool:
    return (Path(ckdir) / "state.npz").is_file()


def check_compatible(case, meta: dict, ckdir: Path) -> None:
    """Refuse a checkpoint written for another config (physics hash, output settings)."""
    if meta.get("physics_hash") != case.physics_hash():
        raise CheckpointError(
            f"--resume refused: the checkpoint {ckdir} was written for a different config "
            f"(physics hash {str(meta.get('physics_hash'))[:12]}, this config "
            f"{case.physics_hash()[:12]}); run without --resume to start again")
    mine = output_settings(case)
    theirs = meta.get("output", {})
    diff = [f"output.{k}" for k in OUTPUT_FIELDS if theirs.get(k) != mine[k]]
    if diff:
        raise CheckpointError(f"--resume refused: {', '.join(diff)} differ from the checkpoint "
                              f"{ckdir} ({', '.join(f'{k} = {theirs.get(k)!r}' for k in OUTPUT_FIELDS if f'output.{k}' in diff)})")


# ---------------------------------------------------------------------------- stale output
def clean_stale(case, out_dir, result_path: Path, partial: Path, resume: bool, say) -> dict | None:
    """Detect what an interrupted or killed run left behind and act on it; returns the meta
    of the checkpoint to resume from, or None (start at step 0). Never mixes the two: the
    stale partial result is always removed (a resume rebuilds the result from the checkpoint)."""
    ckdir = checkpoint_dir(out_dir, case.name)
    if partial.exists():
        say(f"found a stale partial result {partial} of an interrupted run: removed it")
        partial.unlink()
    for tmp in (ckdir.glob("*.tmp*") if ckdir.is_dir() else ()):
        tmp.unlink()  # a checkpoint write killed half-way; the previous state.npz is whole
    if not resume:
        if ckdir.exists():
            step = None
            with contextlib.suppress(CheckpointError):
                step = read_meta(ckdir).get("step")
            at = f" at step {step}" if step is not None else ""
            say(f"found a checkpoint{at} of an earlier run in {ckdir}; not resuming (no --resume): "
                f"removed it, restarting from step 0")
            shutil.rmtree(ckdir)
        return None
    if not has_checkpoint(ckdir):
        if ckdir.exists():  # frames only: the run stopped before its first checkpoint
            shutil.rmtree(ckdir)
            say(f"--resume: {ckdir} holds frames but no state (the run stopped before its "
                f"first checkpoint): removed it, starting from step 0")
        else:
            say(f"--resume: no checkpoint in {ckdir}; starting from step 0")
        return None
    meta = read_meta(ckdir)
    check_compatible(case, meta, ckdir)
    if result_path.exists():
        say(f"--resume: replacing the existing result {result_path} when the run completes")
    return meta


# ---------------------------------------------------------------------------- writing
class FrameRecorder:
    """Wraps a `ResultWriter`: every frame written to the result is also kept in the
    checkpoint directory (one npz per frame); everything else is passed through."""

    def __init__(self, writer, ckpt: "Checkpointer"):
        self._w, self._ck = writer, ckpt

    def add_frame(self, frame) -> int:
        i = self._w.add_frame(frame)
        self._ck.record_frame(i, frame)
        return i

    def __getattr__(self, name):
        return getattr(self._w, name)


def _atomic_savez(path: Path, arrays: dict) -> None:
    tmp = path.with_name(path.name + ".tmp.npz")
    np.savez(tmp, **arrays)
    os.replace(tmp, path)


class Checkpointer:
    """Schedules and writes the checkpoints of one run and restores a resumed one.

    Used by the solver loop (`cfrpcut.sph.method.run_sph(..., checkpoint=ck)`):
    `restore(state)` after the model is built (returns the index of the frame target to go on
    with, or None for a fresh start), `after_block(state)` from the engine's on_block
    callback (writes a checkpoint when due or when a signal arrived, then raises
    RunInterrupted). The writer given to the solver is `ck.wrap(writer)`.
    """

    def __init__(self, case, out_dir, *, resume_meta: dict | None = None, say=print):
        from cfrpcut import __version__

        self.case, self.say = case, say
        self.dir = checkpoint_dir(out_dir, case.name)
        self.resume_meta = resume_meta
        self.version = __version__
        rt = case.runtime  # the config's schedule; the environment variables override it
        self.every_steps = int(_env_number(ENV_STEPS, rt.checkpoint_every_steps, int))
        self.every_s = float(_env_number(ENV_SECONDS, rt.checkpoint_every_s))
        self.first_s = min(self.every_s, FIRST_CHECKPOINT_S)
        self.frames_written = 0
        self.last_step = None
        self.last_wall = None
        self.t_start = None
        self.n_saved = 0
        self.save_s = 0.0
        self.signum: int | None = None
        self.stepping = False
        self._writer = None

    # -- wiring ----------------------------------------------------------------------------
    def wrap(self, writer) -> FrameRecorder:
        self._writer = writer
        return FrameRecorder(writer, self)

    def record_frame(self, i: int, frame) -> None:
        # float arrays in the result's frame dtype (what ResultWriter stores: the replayed
        # frame is then identical, at half the size); scalars (attributes) as they are
        f32 = bool(self.case.output.frames_float32)
        arrays = {}
        for k, v in frame.items():
            a = np.asarray(v)
            arrays[k] = a.astype(np.float32) if (f32 and a.ndim and a.dtype.kind == "f") else a
        self.dir.mkdir(exist_ok=True)
        _atomic_savez(self.dir / f"frame-{i:05d}.npz", arrays)
        self.frames_written = i + 1

    # -- restore ---------------------------------------------------------------------------
    def restore(self, state) -> int | None:
        """Load the checkpoint into `state` (in place) and replay its frames into the result;
        returns the index of the frame target the run continues with, None if not resuming."""
        if self.signum is not None:  # a signal swallowed where it landed (`on_signals`)
            raise RunInterrupted(self.signum, None, None)
        if self.resume_meta is None:
            self.stepping = True
            self.t_start = self.last_wall = time.perf_counter()
            self.last_step = state.step
            return None
        from cfrpcut.engine.state import EngineState

        meta = self.resume_meta
        path = self.dir / "state.npz"
        try:
            saved = EngineState.load(path)
            if (set(saved.method) != set(state.method) or any(
                    saved.method[k].shape != a.shape or saved.method[k].dtype != a.dtype
                    for k, a in state.method.items())):
                raise ValueError("its method arrays do not match this build of the scene")
            state.assign(saved)
        except (OSError, KeyError, ValueError, zipfile.BadZipFile) as e:
            raise _unusable(path, e, "it") from None
        if meta.get("version") != self.version:
            self.say(f"note: the checkpoint was written by cfrpcut {meta.get('version')}, this is "
                     f"{self.version}: the result may differ from an uninterrupted run")
        n = int(meta["frames_written"])
        for i in range(n):
            fp = self.dir / f"frame-{i:05d}.npz"
            try:
                with np.load(fp, allow_pickle=False) as z:
                    frame = {k: (z[k][()].item() if z[k].ndim == 0 else z[k].copy()) for k in z.files}
            except (OSError, KeyError, ValueError, EOFError, zipfile.BadZipFile) as e:
                raise _unusable(fp, e, str(self.dir)) from None
            self._writer.add_frame(frame)
        self.frames_written = n
        self.stepping = True
        self.t_start = self.last_wall = time.perf_counter()
        self.last_step = state.step
        self.say(f"resumed from step {state.step} (t = {state.time:.6e} s, {n} frames) "
                 f"of the checkpoint {self.dir}")
        return int(meta["target_index"])

    def target_index(self) -> int:
        """The frame target being run to: frame 0 is the start, frame k + 1 ends target k."""
        return max(self.frames_written - 1, 0)

    # -- saving ----------------------------------------------------------------------------
    def due(self, state) -> bool:
        now = time.perf_counter()
        if self.every_steps and state.step - self.last_step >= self.every_steps:
            return True
        if self.every_s > 0:
            wait = self.first_s if self.n_saved == 0 else self.every_s
            if now - self.last_wall >= wait:
                return True
        return False

    def save(self, state) -> Path:
        t0 = time.perf_counter()
        self.dir.mkdir(exist_ok=True)
        case = self.case
        meta = {"format": FORMAT, "case": case.name, "physics_hash": case.physics_hash(),
                "output": output_settings(case), "step": int(state.step),
                "time_s": float(state.time), "frames_written": self.frames_written,
                "target_index": self.target_index(), "version": self.version,
                "written_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())}
        text = json.dumps(meta, sort_keys=True)
        tmp = self.dir / "state.tmp.npz"
        state.save(tmp)  # EngineState.save: every array and the history
        with zipfile.ZipFile(tmp, "a") as zf, zf.open("meta.npy", "w") as fh:
            np.lib.format.write_array(fh, np.array(text))
        os.replace(tmp, self.dir / "state.npz")
        side = self.dir / "checkpoint.json.tmp"
        side.write_text(text + "\n", encoding="utf-8")
        os.replace(side, self.dir / "checkpoint.json")
        self.last_step, self.last_wall = int(state.step), time.perf_counter()
        self.n_saved += 1
        self.save_s += self.last_wall - t0
        return self.dir

    def after_block(self, state) -> None:
        """The engine's on_block hook: checkpoint when due; on a signal, checkpoint and stop."""
        if self.signum is not None:
            self.save(state)
            raise RunInterrupted(self.signum, self.dir, int(state.step))
        if self.due(state):
            self.save(state)

    def discard(self) -> None:
        """The run completed and its result is in place: the checkpoint is not needed."""
        shutil.rmtree(self.dir, ignore_errors=True)

    # -- signals ---------------------------------------------------------------------------
    def signals(self):
        """SIGINT/SIGTERM while stepping: note it; the next block end writes a checkpoint and
        raises RunInterrupted (a block lasts at most 2 s). Before stepping: stop at once
        (`on_signals`)."""
        return on_signals(self)


def _unusable(path: Path, e: Exception, delete: str) -> CheckpointError:
    return CheckpointError(f"{path}: cannot resume from it ({' '.join(str(e).split())}); "
                           f"delete {delete} or run without --resume")


def quiet_signal_aftermath() -> None:
    """Keep the one-line interruption message one line: drop what Python would print as
    "Exception ignored" because a signal stopped the run inside the JIT compiler.

    Two things only: (1) the RunInterrupted itself where the handler raised it inside a ctypes
    callback of llvmlite, which swallows it (`on_signals` raises it again when its block ends,
    so it is not lost); (2) the AttributeError of an llvmlite object whose constructor the
    signal cut short, when its `__del__` runs. Everything else goes to the previous hook.
    Installed once, for the rest of the process."""
    previous = sys.unraisablehook
    if getattr(previous, "_cfrpcut_quiet", False):
        return

    def hook(unraisable):
        exc, where = unraisable.exc_value, getattr(unraisable.object, "__module__", "") or ""
        if isinstance(exc, RunInterrupted) or (
                where.startswith("llvmlite.") and isinstance(exc, AttributeError)
                and getattr(unraisable.object, "__name__", "") == "__del__"
                and "_as_parameter_" in str(exc)):
            return
        previous(unraisable)

    hook._cfrpcut_quiet = True
    sys.unraisablehook = hook


@contextlib.contextmanager
def on_signals(gate=None):
    """SIGINT/SIGTERM in the main thread (Python delivers signals there): the first is noted
    in gate.signum (gate: anything with `signum` and `stepping`, a Checkpointer); while
    gate.stepping is false it stops the run at once with RunInterrupted (no checkpoint).
    Such a signal may land inside a compiled function or the JIT compiler, which then raises
    something else (SystemError, RuntimeError) or, inside a ctypes callback, nothing at all:
    once a signal has stopped the run, whatever is raised is reported as the interruption,
    and a block that ends normally after one raises it then. A second signal while stepping
    (while the checkpoint is written) is ignored; before stepping every signal stops the run
    (the first may have been swallowed). Old handlers are restored. Without a gate (the work
    before a Checkpointer exists: scene, mesh, stale output) every signal stops at once."""
    gate = types.SimpleNamespace(signum=None, stepping=False) if gate is None else gate
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def handler(signum, frame):
        if not gate.stepping:  # every signal, in case an earlier one was swallowed
            gate.signum = signum if gate.signum is None else gate.signum
            quiet_signal_aftermath()
            raise RunInterrupted(gate.signum, None, None)
        if gate.signum is None:
            gate.signum = signum

    old = {s: signal.signal(s, handler) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield
        if gate.signum is not None and not gate.stepping:  # raised where it was swallowed
            raise RunInterrupted(gate.signum, None, None)
    except BaseException as e:
        if gate.signum is not None and not gate.stepping and not isinstance(e, RunInterrupted):
            raise RunInterrupted(gate.signum, None, None) from None
        raise
    finally:
        for s, h in old.items():
            signal.signal(s, h)
