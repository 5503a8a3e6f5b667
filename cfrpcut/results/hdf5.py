"""One HDF5 file per case: writer (one-shot and streaming) and checked reader.

Layout (DESIGN.md "Results"; every dataset and attribute in docs/results-format.md):

    /                 attrs: format = "cfrpcut-result", schema_version, complete, n_frames
    /config           scalar UTF-8 string dataset: the validated config as YAML; attr sha256
    /provenance       attrs only (results/provenance.py)
    /scene            datasets of Scene.to_arrays() (µm), attrs Scene.summary()
    /history          1-D datasets, equal length, each with a `unit` attribute
    /frames/NNNNN     per-node datasets (floats as float32 by default, compressed), each with
                      a `unit` attribute; the frame's scalars (time_s, step, ...) as attrs
    /summary          attrs only

Atomicity: everything is written to `.NAME.partial` in the destination directory (a name
nobody takes for a result), flushed and fsync'ed, and only then `os.replace`d onto NAME.
Any exception — including KeyboardInterrupt — removes the partial file, so nothing exists
under the final name unless the whole file was written; a killed process leaves at most
the `.partial` file (and `complete` = False inside it). Every chunked dataset carries a
Fletcher-32 checksum, so a corrupted byte is detected when it is read.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import h5py
import numpy as np

FORMAT = "cfrpcut-result"
SCHEMA_VERSION = 1
REQUIRED_GROUPS = ("config", "provenance", "scene", "history", "frames", "summary")
_JSON_ATTRS = "__json__"  # attribute listing the attrs stored as JSON text

# Unit of a dataset from the suffix of its name (STYLE.md: a unit in every name that crosses
# a boundary). Longest suffix first; a name without a known suffix is dimensionless ("1").
UNIT_SUFFIXES = (
    ("_N_per_mm", "N/mm"),
    ("_J_per_m", "J/m"),
    ("_m_per_s", "m/s"),
    ("_mm_per_min", "mm/min"),
    ("_kg_per_m3", "kg/m^3"),
    ("_um", "um"),
    ("_mm", "mm"),
    ("_MPa", "MPa"),
    ("_GPa", "GPa"),
    ("_Pa", "Pa"),
    ("_deg", "deg"),
    ("_kg", "kg"),
    ("_J", "J"),
    ("_N", "N"),
    ("_W", "W"),
    ("_s", "s"),
    ("_m", "m"),
)


class ResultFileError(Exception):
    """A result file that cannot be read or written; str() is 'FILE: reason' on one line."""

    def __init__(self, path, reason: str):
        self.path = Path(path)
        self.reason = " ".join(str(reason).split())  # one line, whatever h5py said
        super().__init__(f"{self.path}: {self.reason}")


def unit_of(name: str) -> str:
    """Unit implied by a dataset name's suffix ('1' when none)."""
    for suffix, unit in UNIT_SUFFIXES:
        if name.endswith(suffix) and len(name) > len(suffix):
            return unit
    return "1"


def partial_path(path) -> Path:
    """The temporary name a result is written under: `.NAME.partial` in the same directory."""
    path = Path(path)
    return path.with_name(f".{path.name}.partial")


# --- attributes -----------------------------------------------------------------------
def _write_attrs(obj, attrs: Mapping | None) -> None:
    if not attrs:
        return
    json_keys = []
    for k, v in attrs.items():
        if v is None:
            continue
        if isinstance(v, (str, bool, int, float, np.generic)):
            obj.attrs[k] = v
        elif isinstance(v, np.ndarray) and v.dtype.kind in "biuf":
            obj.attrs[k] = v
        elif isinstance(v, (list, tuple)) and v and all(
            isinstance(e, (int, float, np.integer, np.floating)) and not isinstance(e, bool) for e in v
        ):
            obj.attrs[k] = np.asarray(v)
        else:  # dicts, empty lists, lists of strings: JSON text
            obj.attrs[k] = json.dumps(v, default=_json_default)
            json_keys.append(k)
    if json_keys:
        prev = list(json.loads(obj.attrs[_JSON_ATTRS])) if _JSON_ATTRS in obj.attrs else []
        obj.attrs[_JSON_ATTRS] = json.dumps(sorted(set(prev) | set(json_keys)))


def _json_default(o):
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    return str(o)


def _read_attrs(obj) -> dict:
    json_keys = set(json.loads(obj.attrs[_JSON_ATTRS])) if _JSON_ATTRS in obj.attrs else set()
    out = {}
    for k, v in obj.attrs.items():
        if k == _JSON_ATTRS:
            continue
        if isinstance(v, bytes):
            v = v.decode("utf-8")
        if k in json_keys:
            v = json.loads(v)
        elif isinstance(v, np.ndarray):
            v = v.tolist()
        elif isinstance(v, np.generic):
            v = v.item()
        out[k] = v
    return out


# --- datasets -------------------------------------------------------------------------
def _split_unit(name: str, value):
    """(array, unit) from `value` = array-like or (array-like, unit)."""
    if isinstance(value, tuple) and len(value) == 2 and isinstance(value[1], str):
        return np.asarray(value[0]), value[1]
    return np.asarray(value), unit_of(name)


def _filters(compression: str | None, data: np.ndarray) -> dict:
    if data.ndim == 0 or data.size == 0:
        return {}
    f = {"fletcher32": True}
    if compression == "gzip":
        f.update(compression="gzip", compression_opts=4, shuffle=True)
    elif compression == "lzf":
        f.update(compression="lzf", shuffle=True)
    elif compression is not None:
        raise ValueError(f"compression = {compression!r}: must be 'gzip', 'lzf' or None")
    return f


def _create(group, name: str, data: np.ndarray, unit: str, compression: str | None):
    if data.dtype.kind in "OUS":
        raise TypeError(f"dataset {group.name}/{name}: numeric arrays only, got dtype {data.dtype}")
    ds = group.create_dataset(name, data=data, **_filters(compression, data))
    ds.attrs["unit"] = unit
    return ds


class ResultWriter:
    """Streaming writer for long runs: open, append history chunks and frames, finalize.

    >>> import tempfile, pathlib
    >>> d = pathlib.Path(tempfile.mkdtemp())
    >>> with ResultWriter(d / "case.h5", config_yaml="a: 1\\n", provenance={"host": "x"}) as w:
    ...     w.append_history({"time_s": [0.0, 1e-9], "Fc_N_per_mm": [0.0, 0.1]})
    ...     _ = w.add_frame({"step": 0, "position_m": np.zeros((4, 2))})
    >>> sorted(p.name for p in d.iterdir())
    ['case.h5']

    Leaving the `with` block normally finalizes (atomic rename); an exception aborts (the
    partial file is removed and the exception propagates).
    """

    def __init__(self, path, *, config_yaml: str, provenance: Mapping, scene=None,
                 compression: str | None = "gzip", frame_dtype=np.float32):
        self.path = Path(path)
        self.tmp = partial_path(self.path)
        self.compression = compression
        _filters(compression, np.zeros(1))  # validate the option before touching the disk
        self.frame_dtype = None if frame_dtype is None else np.dtype(frame_dtype)
        self._history_names: list[str] | None = None
        self._n_history = 0
        self._n_frames = 0
        self._done = False
        directory = self.path.parent if str(self.path.parent) else Path(".")
        if not directory.is_dir():
            raise ResultFileError(self.path, f"output directory {directory} does not exist")
        if not os.access(directory, os.W_OK | os.X_OK):
            raise ResultFileError(self.path, f"output directory {directory} is not writable")
        try:
            self._f = h5py.File(self.tmp, "w")
        except OSError as e:
            self._remove_tmp()
            raise ResultFileError(self.path, f"cannot create {self.tmp.name}: {e}") from e
        try:
            self._guard(self._write_head, config_yaml, provenance, scene)
        except BaseException:
            self.abort()
            raise

    # --- writing --------------------------------------------------------------------
    def _write_head(self, config_yaml, provenance, scene):
        f = self._f
        f.attrs["format"] = FORMAT
        f.attrs["schema_version"] = SCHEMA_VERSION
        f.attrs["complete"] = False
        f.attrs["n_frames"] = 0
        if not isinstance(config_yaml, str):
            raise TypeError("config_yaml must be the YAML text (str)")
        ds = f.create_dataset("config", data=config_yaml, dtype=h5py.string_dtype("utf-8"))
        ds.attrs["sha256"] = hashlib.sha256(config_yaml.encode("utf-8")).hexdigest()
        _write_attrs(f.create_group("provenance"), dict(provenance))
        g = f.create_group("scene")
        if scene is not None:
            arrays = scene.to_arrays() if hasattr(scene, "to_arrays") else dict(scene)
            for name, value in arrays.items():
                data, unit = _split_unit(name, value)
                _create(g, name, data, unit, self.compression)
            if hasattr(scene, "summary"):
                _write_attrs(g, scene.summary())
        h = f.create_group("history")
        h.attrs["n_samples"] = 0
        f.create_group("frames")
        f.create_group("summary")

    def _guard(self, fn, *args):
        """Run a write; an OS error (disk full, file too large, I/O) aborts the file and
        becomes a one-line ResultFileError. Other errors propagate and leave the file open:
        the caller's `with` block (or write_result) aborts it."""
        try:
            return fn(*args)
        except (OSError, RuntimeError) as e:  # h5py reports failed flushes as RuntimeError
            self.abort()
            msg = str(e).splitlines()[0] if str(e) else type(e).__name__
            raise ResultFileError(self.path, f"write failed, nothing kept ({msg})") from e

    def append_history(self, chunk: Mapping) -> None:
        """Append samples: {name: 1-D array or (array, unit)}; every call gives the same
        names and all arrays of a call the same length."""
        self._check_open()
        self._guard(self._append_history, chunk)

    def _append_history(self, chunk: Mapping) -> None:
        items = {k: _split_unit(k, v) for k, v in chunk.items()}
        lengths = {k: a.shape for k, (a, _) in items.items()}
        if any(len(s) != 1 for s in lengths.values()):
            raise ValueError(f"history arrays must be 1-D, got shapes {lengths}")
        if len({s[0] for s in lengths.values()}) > 1:
            raise ValueError(f"history arrays of one chunk must have equal lengths, got {lengths}")
        names = sorted(items)
        h = self._f["history"]
        if self._history_names is None:
            self._history_names = names
            for k, (a, unit) in items.items():
                dtype = np.float64 if a.dtype.kind == "f" else a.dtype
                ds = h.create_dataset(k, shape=(0,), maxshape=(None,), chunks=(4096,), dtype=dtype,
                                      **_filters(self.compression, np.zeros(1)))
                ds.attrs["unit"] = unit
        elif names != self._history_names:
            raise ValueError(f"history names changed: first {self._history_names}, now {names}")
        n = next(iter(lengths.values()))[0] if lengths else 0
        for k, (a, _) in items.items():
            ds = h[k]
            ds.resize((self._n_history + n,))
            ds[self._n_history:] = a
        self._n_history += n
        h.attrs["n_samples"] = self._n_history

    def add_frame(self, frame: Mapping) -> int:
        """Write one field frame: arrays become datasets (floats cast to `frame_dtype`),
        scalars (time_s, step, ...) attributes. Returns the frame's index."""
        self._check_open()
        return self._guard(self._add_frame, frame)

    def _add_frame(self, frame: Mapping) -> int:
        i = self._n_frames
        g = self._f["frames"].create_group(f"{i:05d}")
        attrs = {}
        for name, value in frame.items():
            if np.ndim(value) == 0 and not isinstance(value, tuple):
                attrs[name] = value.item() if isinstance(value, np.ndarray) else value
                continue
            data, unit = _split_unit(name, value)
            if self.frame_dtype is not None and data.dtype.kind == "f":
                data = data.astype(self.frame_dtype)
            _create(g, name, data, unit, self.compression)
        _write_attrs(g, attrs)
        self._n_frames = i + 1
        self._f.attrs["n_frames"] = self._n_frames
        self._f.flush()  # a full disk shows at this frame, not at the end
        return i

    def set_summary(self, summary: Mapping) -> None:
        self._check_open()
        _write_attrs(self._f["summary"], dict(summary))

    def update_provenance(self, **items) -> None:
        self._check_open()
        _write_attrs(self._f["provenance"], items)

    def finalize(self, summary: Mapping | None = None, **provenance_items) -> Path:
        """Write the summary, mark the file complete and rename it onto its final name."""
        self._check_open()
        try:
            if summary:
                self.set_summary(summary)
            from cfrpcut.results.provenance import utc_now_iso

            self.update_provenance(finished_utc=utc_now_iso(), **provenance_items)
            self._f.attrs["complete"] = True
            self._f.flush()
            self._f.close()
            _fsync(self.tmp)
            os.replace(self.tmp, self.path)
            _fsync_dir(self.path.parent)
        except (OSError, RuntimeError) as e:  # h5py reports failed flushes as RuntimeError
            self.abort()
            msg = str(e).splitlines()[0] if str(e) else type(e).__name__
            raise ResultFileError(self.path, f"write failed, nothing kept ({msg})") from e
        except BaseException:
            self.abort()
            raise
        self._done = True
        return self.path

    def abort(self) -> None:
        """Close and remove the partial file; nothing is left under the final name."""
        f = getattr(self, "_f", None)
        if f is not None:
            try:
                if f.id.valid:
                    f.close()
            except Exception:  # noqa: BLE001 - the file is being thrown away
                # after a failed write (disk full) HDF5 cannot close the file; it stays open
                # inside the library (HDF5 2.0.0 then crashes at interpreter exit; the
                # partial file is unlinked here first, so nothing is left behind)
                pass
        self._remove_tmp()
        self._done = True

    def _remove_tmp(self):
        try:
            self.tmp.unlink()
        except FileNotFoundError:
            pass

    def _check_open(self):
        if self._done:
            raise RuntimeError(f"{self.path}: writer already finalized or aborted")

    def __enter__(self):
        return self

    def __exit__(self, exc_type, exc, tb):
        if self._done:
            return False
        if exc_type is None:
            self.finalize()
        else:
            self.abort()
        return False


def _fsync(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def _fsync_dir(path: Path) -> None:
    try:
        fd = os.open(path if str(path) else ".", os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


# Per-object overhead of HDF5 (headers, chunk index, attributes), bytes: generous, so that
# the estimate is an upper bound for small files too.
_OVERHEAD_PER_DATASET = 4096
_OVERHEAD_FILE = 256 * 1024


def estimate_result_bytes(*, n_nodes: int, n_frames: int, n_history: int, dimension: int = 2,
                          n_history_series: int = 16, frame_vectors: int = 2, frame_scalars: int = 5,
                          frame_itemsize: int = 4, scene_bytes: int = 1 << 20) -> int:
    """Upper bound on a result file's size in bytes, uncompressed (compression only helps).

    Frames: `frame_vectors` fields of (n, dimension) and `frame_scalars` of (n,) at
    `frame_itemsize` bytes; history: `n_history_series` float64 series of `n_history`
    samples; plus the scene (a phase map and boxes, < 1 MiB at 0.5 µm) and HDF5 overhead.
    """
    per_frame = n_nodes * frame_itemsize * (frame_vectors * dimension + frame_scalars)
    per_frame += _OVERHEAD_PER_DATASET * (frame_vectors + frame_scalars + 1)
    history = n_history_series * (8 * n_history + _OVERHEAD_PER_DATASET)
    return int(_OVERHEAD_FILE + scene_bytes + history + n_frames * per_frame)


def check_disk_space(path, needed_bytes: int) -> None:
    """Raise ResultFileError before a run when the result's directory lacks `needed_bytes`
    (twice the estimate is not asked for: the partial file is renamed, not copied)."""
    path = Path(path)
    directory = path.parent if str(path.parent) else Path(".")
    try:
        free = shutil.disk_usage(directory).free
    except OSError as e:
        raise ResultFileError(path, f"cannot check free space in {directory} ({e.strerror})") from e
    if free < needed_bytes:
        raise ResultFileError(
            path, f"needs about {needed_bytes / 1e6:.1f} MB but only {free / 1e6:.1f} MB are free in {directory}; "
                  f"free space or reduce output.n_frames")


def write_result(path, *, config_yaml: str, provenance: Mapping, scene=None,
                 history: Mapping | None = None, frames: Iterable[Mapping] | None = None,
                 summary: Mapping | None = None, compression: str | None = "gzip",
                 frame_dtype=np.float32) -> Path:
    """Write a complete result file atomically; returns its path.

    `scene`: a Scene (its to_arrays() and summary()) or a dict of arrays; `history`:
    {name: 1-D array or (array, unit)}; `frames`: an iterable of {name: array | scalar};
    units come from the name suffixes unless given (docs/results-format.md). On any
    exception nothing is left under `path` (nor the partial file) and the exception propagates.
    """
    w = ResultWriter(path, config_yaml=config_yaml, provenance=provenance, scene=scene,
                     compression=compression, frame_dtype=frame_dtype)
    try:
        if history:
            w.append_history(history)
        for fr in frames or ():  # a generator raising here aborts the file too
            w.add_frame(fr)
    except BaseException:
        w.abort()
        raise
    return w.finalize(summary)


# --- reading --------------------------------------------------------------------------
class FrameSequence(Sequence):
    """Lazy access to `/frames`: `frames[i]` reads frame i ({name: array | scalar})."""

    def __init__(self, path: Path, names: list[str]):
        self._path = path
        self._names = names

    def __len__(self) -> int:
        return len(self._names)

    def __getitem__(self, i):
        if isinstance(i, slice):
            return [self[j] for j in range(*i.indices(len(self)))]
        name = self._names[i]
        with _reading(self._path, f"frame {name}") as f:
            g = f["frames"][name]
            if not isinstance(g, h5py.Group) or "position_m" not in g:
                raise ResultFileError(self._path, f"frame {name} is not a group with position_m")
            out = {k: _read_ds(self._path, g[k]) for k in g}
            out.update(_read_attrs(g))
        return out

    def units(self, i: int) -> dict[str, str]:
        name = self._names[i]
        with _reading(self._path, f"frame {name}") as f:
            g = f["frames"][name]
            return {k: _str(g[k].attrs.get("unit", "1")) for k in g}


def _read_ds(path: Path, ds):
    """Read a whole dataset; a failed read (checksum, filter, I/O) names the dataset."""
    try:
        return ds[()]
    except (OSError, ValueError, RuntimeError) as e:
        msg = str(e).splitlines()[0] if str(e) else type(e).__name__
        if "filter" in msg:
            msg = f"checksum mismatch or damaged compressed data: {msg}"
        raise ResultFileError(path, f"corrupted data in {ds.name} ({msg})") from e


def _str(v) -> str:
    return v.decode("utf-8") if isinstance(v, bytes) else str(v)


@dataclass
class ResultFile:
    """Contents of a result file; frames are read on access."""

    path: Path
    schema_version: int
    config_yaml: str
    provenance: dict
    scene: dict[str, np.ndarray]
    scene_attrs: dict
    history: dict[str, np.ndarray]
    history_units: dict[str, str]
    frames: FrameSequence
    summary: dict
    scene_units: dict[str, str] = field(default_factory=dict)


# what h5py and numpy raise on a damaged file or one of another layout (a dataset where a
# group belongs, a scalar where an array does)
_DAMAGE = (OSError, KeyError, ValueError, RuntimeError, TypeError, AttributeError, IndexError)


class _reading:
    """Open a result for reading, turning every HDF5/IO failure into ResultFileError."""

    def __init__(self, path: Path, what: str = ""):
        self.path = path
        self.what = what

    def __enter__(self):
        try:
            self.f = h5py.File(self.path, "r")
        except OSError as e:
            msg = str(e).splitlines()[0] if str(e) else type(e).__name__
            kind = "truncated HDF5 file" if "truncated" in msg else "unreadable or corrupted HDF5 file"
            raise ResultFileError(self.path, f"{kind} ({msg})") from e
        return self.f

    def __exit__(self, exc_type, exc, tb):
        try:
            self.f.close()
        except Exception:  # noqa: BLE001
            pass
        if exc_type is not None and issubclass(exc_type, _DAMAGE) \
                and not issubclass(exc_type, ResultFileError):
            msg = str(exc).splitlines()[0] if str(exc) else exc_type.__name__
            where = f" in {self.what}" if self.what else ""
            raise ResultFileError(self.path, f"corrupted data{where} ({msg})") from exc
        return False


def read_result(path) -> ResultFile:
    """Read and check a result file; raises ResultFileError('FILE: reason') when it is
    missing, not HDF5, truncated, incomplete, of another schema version, lacks a group,
    or fails a checksum (config, history, scene; frames are checked when read, or all at
    once by `check_result`)."""
    path = Path(path)
    try:
        if path.is_dir():
            raise ResultFileError(path, "is a directory, not a result file")
        with open(path, "rb") as fh:
            head = fh.read(8)
    except FileNotFoundError:
        raise ResultFileError(path, "no such file") from None
    except OSError as e:  # no permission, a symbolic link loop, ...
        raise ResultFileError(path, f"cannot read ({e.strerror})") from e
    if head != b"\x89HDF\r\n\x1a\n":
        raise ResultFileError(path, "not an HDF5 file (bad signature)" if head else "empty file")
    with _reading(path, "file structure") as f:
        attrs = _read_attrs(f)
        if attrs.get("format") != FORMAT:
            raise ResultFileError(path, f"not a cfrpcut result (format attribute {attrs.get('format')!r})")
        version = attrs.get("schema_version")
        if version != SCHEMA_VERSION:
            raise ResultFileError(path, f"schema version {version}, this cfrpcut reads version {SCHEMA_VERSION}")
        for g in REQUIRED_GROUPS:
            if g not in f:
                raise ResultFileError(path, f"missing group /{g}")
            if g != "config" and not isinstance(f[g], h5py.Group):
                raise ResultFileError(path, f"/{g} is not a group")
        if not attrs.get("complete", False):
            raise ResultFileError(path, "incomplete: the writer did not finish (complete = False)")
        cfg = f["config"]
        config_yaml = _str(_read_ds(path, cfg))
        if hashlib.sha256(config_yaml.encode("utf-8")).hexdigest() != _str(cfg.attrs.get("sha256", "")):
            raise ResultFileError(path, "/config does not match its checksum (corrupted)")
        provenance = _read_attrs(f["provenance"])
        scene = {k: _read_ds(path, f["scene"][k]) for k in f["scene"]}
        scene_units = {k: _str(f["scene"][k].attrs.get("unit", "1")) for k in f["scene"]}
        scene_attrs = _read_attrs(f["scene"])
        h = f["history"]
        history = {k: _read_ds(path, h[k]) for k in h}
        history_units = {k: _str(h[k].attrs.get("unit", "1")) for k in h}
        n = {len(v) for v in history.values()}
        if len(n) > 1:
            raise ResultFileError(path, f"/history datasets of unequal lengths {sorted(n)}")
        names = sorted(f["frames"])
        if len(names) != attrs.get("n_frames", -1):
            raise ResultFileError(path, f"/frames holds {len(names)} frames, n_frames says {attrs.get('n_frames')}")
        summary = _read_attrs(f["summary"])
    return ResultFile(
        path=path, schema_version=version, config_yaml=config_yaml, provenance=provenance,
        scene=scene, scene_attrs=scene_attrs, history=history, history_units=history_units,
        frames=FrameSequence(path, names), summary=summary, scene_units=scene_units,
    )


def check_result(path) -> ResultFile:
    """read_result plus reading every frame (all checksums verified)."""
    r = read_result(path)
    for i in range(len(r.frames)):
        r.frames[i]
    return r
