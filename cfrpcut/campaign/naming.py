"""Case identity: a readable, sanitised alias plus a hash of the validated physics config.

The hash is the identity (signac-style): sha256 of the canonical JSON (sorted keys, no
whitespace) of `Case.physics_dict()` *after* validation — so `1` and `1.0`, or an explicit
derived default and a `null`, give the same case — without `output`, `runtime` (paths,
threads) and `name` (the campaign sets it to the alias). The alias is for people only; it
is built from the swept values and can never form a path outside the campaign folder.
"""

from __future__ import annotations

import hashlib
import json
import re
from pathlib import Path
from typing import Any

from cfrpcut.config import Case

__all__ = ["physics_hash", "make_alias", "sanitise", "case_dir_name", "safe_child", "HASH_CHARS"]

#: hex characters of the sha256 kept in directory names (48 bits: collisions need ~10^7 cases)
HASH_CHARS = 12
_ALIAS_MAX = 60
# short names of the usual sweep paths in aliases ("" = the value alone)
_SHORT = {"workpiece.fibre_orientation_deg": "theta", "method.kind": ""}
_UNSAFE = re.compile(r"[^A-Za-z0-9.-]+")


def physics_hash(case: Case) -> str:
    """sha256 (hex) of the canonical JSON of the validated physics config, name left out."""
    d = case.physics_dict()
    d.pop("name", None)
    text = json.dumps(_no_negative_zero(d), sort_keys=True, separators=(",", ":"),
                      ensure_ascii=True, allow_nan=False)
    return hashlib.sha256(text.encode("ascii")).hexdigest()


def _no_negative_zero(v: Any) -> Any:
    """−0.0 → 0.0 throughout (the same physics; JSON would print them apart)."""
    if isinstance(v, dict):
        return {k: _no_negative_zero(x) for k, x in v.items()}
    if isinstance(v, list):
        return [_no_negative_zero(x) for x in v]
    return 0.0 if isinstance(v, float) and v == 0.0 else v


def sanitise(text: str, max_len: int = _ALIAS_MAX) -> str:
    """Letters, digits, '.', '-' and '_' (a valid case name); no leading '.', '-', '_'; never empty.

    >>> sanitise("../../x")
    'x'
    >>> sanitise("a b/c")
    'a_b_c'
    """
    s = _UNSAFE.sub("_", str(text))
    s = re.sub(r"\.{2,}", ".", s)            # no '..' anywhere
    s = s.strip("._-")[:max_len].strip("._-")
    return s or "case"


def _value_text(v: Any) -> str:
    if v is None:
        return "null"
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return f"{v:g}"
    if isinstance(v, (dict, list)):
        return json.dumps(v, sort_keys=True, separators=(",", ":"))
    return str(v)


def make_alias(values: dict[str, Any], label: str | None = None) -> str:
    """Readable alias from the swept `{dotted.path: value}` (short names: the last path part).

    >>> make_alias({"workpiece.fibre_orientation_deg": 45, "method.kind": "fem"})
    'theta-45_fem'
    >>> make_alias({"tool.rake_deg": 20.0})
    'rake_deg-20'
    """
    if label is not None:
        return sanitise(label)
    if not values:
        return "base"
    leaves = [_SHORT.get(p, p.split(".")[-1]) for p in values]
    parts = []
    for (path, v), leaf in zip(values.items(), leaves):
        if leaf == "":
            parts.append(_value_text(v))
            continue
        key = leaf if leaves.count(leaf) == 1 else path
        parts.append(f"{key}-{_value_text(v)}")
    return sanitise("_".join(parts))


def case_dir_name(alias: str, digest: str) -> str:
    """`<alias>-<hash prefix>`: readable, and unique per physics config."""
    return f"{sanitise(alias)}-{digest[:HASH_CHARS]}"


def safe_child(root: str | Path, name: str) -> Path:
    """`root/name`, refusing any name that is not one plain path component inside root."""
    root_r = Path(root).resolve()
    if not name or name in (".", "..") or "/" in name or "\\" in name or "\0" in name:
        raise ValueError(f"unsafe case directory name {name!r}")
    p = (root_r / name).resolve()
    if p.parent != root_r:
        raise ValueError(f"case directory {name!r} would leave {root_r}")
    return p
