"""Expand a campaign into validated cases, before anything runs.

Order: the grid's cartesian product in the order the file lists its paths and values, each
grid point combined with every explicit case (grid × cases; either may be absent). Every
override goes through `cfrpcut.config.apply_overrides` (merge semantics of docs/config.md:
`method.kind` replaces the whole method block) and every case through `validate_case`, so a
wrong path, a value out of range or an impossible combination stops the campaign with one
line naming the field before any case runs. Two entries that validate to the same physics
config (same hash) are an error.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from cfrpcut.campaign.naming import case_dir_name, make_alias, physics_hash
from cfrpcut.campaign.spec import LABEL_KEY, CampaignSpec, parse_campaign_text
from cfrpcut.config import Case, ConfigError, apply_overrides, case_to_yaml, validate_case
from cfrpcut.config.loading import read_text, read_yaml_file

__all__ = ["ExpandedCase", "Campaign", "load_campaign", "expand", "resolved_yaml"]


@dataclass(frozen=True)
class ExpandedCase:
    index: int                      # position in the expansion (display only)
    alias: str                      # readable, sanitised
    digest: str                     # sha256 of the physics config (identity)
    dir_name: str                   # alias-<hash prefix>
    overrides: dict[str, Any]       # the swept values of this case, dotted paths
    where: str                      # where it comes from in the file, for messages
    case: Case = field(repr=False)  # validated; name = alias
    label: str | None = None        # the explicit case's label, if any


@dataclass(frozen=True)
class Campaign:
    spec: CampaignSpec
    source: Path | None             # the campaign file (None for text)
    text: str                       # its text, copied into the campaign directory
    base: dict[str, Any]            # the raw base case
    cases: list[ExpandedCase]

    @property
    def swept_paths(self) -> list[str]:
        paths: list[str] = []
        for c in self.cases:
            for p in c.overrides:
                if p not in paths:
                    paths.append(p)
        return paths


def _fix_message(msg: str, where: str) -> str:
    """apply_overrides speaks of '--set path=value: ...'; say where in the campaign instead."""
    if msg.startswith("--set "):
        msg = msg.split(": ", 1)[1] if ": " in msg else msg
    return f"{where}: {msg}"


def _load_base(spec: CampaignSpec, source: Path | None) -> dict[str, Any]:
    if isinstance(spec.base, dict):
        return dict(spec.base)
    p = Path(spec.base)
    if not p.is_absolute():
        p = (source.parent if source is not None else Path.cwd()) / p
    try:
        return read_yaml_file(p)
    except ConfigError as e:
        raise ConfigError(f"base = {spec.base!r}: {e}") from None


def _base_or(base: dict[str, Any], message: str, where: str) -> str:
    """'base' when the base case alone fails with the same error (not the sweep's fault)."""
    try:
        validate_case({**base, "name": "base"})
    except ConfigError as e:
        if str(e) == message:
            return "base"
    return where


def resolved_yaml(case: Case, threads: int | None = None) -> str:
    """The case's full validated YAML with the campaign's runtime settings (not in the hash)."""
    rt = case.runtime.model_copy(update={"threads": threads, "progress": False})
    return case_to_yaml(case.model_copy(update={"runtime": rt}))


def expand(spec: CampaignSpec, base: dict[str, Any]) -> list[ExpandedCase]:
    """Every case of the campaign, validated; ConfigError (one line) on the first bad one."""
    grid_paths = list(spec.sweep.grid)
    grid_points = [dict(zip(grid_paths, vals))
                   for vals in itertools.product(*(spec.sweep.grid[p] for p in grid_paths))]
    explicit = spec.sweep.cases or [{}]
    out: list[ExpandedCase] = []
    seen: dict[str, ExpandedCase] = {}
    named: dict[str, ExpandedCase] = {}
    for gi, gp in enumerate(grid_points):
        for ci, entry in enumerate(explicit):
            entry = dict(entry)
            label = entry.pop(LABEL_KEY, None)
            values = {**gp, **entry}
            if spec.sweep.cases and spec.sweep.grid:
                where = f"sweep.cases[{ci}] at grid point {gi} ({make_alias(gp)})"
            elif spec.sweep.cases:
                where = f"sweep.cases[{ci}]"
            else:
                where = f"sweep.grid point {gi} ({make_alias(gp)})"
            try:
                raw = apply_overrides(base, values)
            except ConfigError as e:
                raise ConfigError(_fix_message(str(e), where)) from None
            if label is not None and gp:
                alias = make_alias({}, make_alias(gp) + "_" + label)
            else:
                alias = make_alias(values, label)
            raw["name"] = alias
            try:
                case = validate_case(raw)
            except ConfigError as e:
                raise ConfigError(f"{_base_or(base, str(e), where)}: {e}") from None
            digest = physics_hash(case)
            if digest in seen:
                first = seen[digest]
                raise ConfigError(
                    f"{where}: duplicate case: the same physics config as {first.where} "
                    f"(hash {digest[:12]}); remove one")
            if alias in named:  # results, tables and status are keyed by the alias
                raise ConfigError(
                    f"{where}: the case alias {alias!r} is also that of {named[alias].where} "
                    f"(values that print alike, or the same label); give one a distinct "
                    f"'{LABEL_KEY}'")
            ec = ExpandedCase(index=len(out), alias=alias, digest=digest,
                              dir_name=case_dir_name(alias, digest), overrides=values,
                              where=where, case=case, label=label)
            seen[digest] = named[alias] = ec
            out.append(ec)
    return out


def load_campaign(path: str | Path, origin: str | Path | None = None) -> Campaign:
    """Read, validate and expand a campaign file; ConfigError('one line') on any error.
    A relative `base:` is read from the directory of `origin` (the file the campaign was
    first read from, for the copy in a campaign directory), else of `path`."""
    p = Path(path)
    text = read_text(p, "campaign file")
    spec = parse_campaign_text(text, source=str(p))
    base = _load_base(spec, Path(origin) if origin is not None else p)
    try:
        cases = expand(spec, base)
    except ConfigError as e:
        raise ConfigError(f"{p}: {e}") from None
    return Campaign(spec=spec, source=p, text=text, base=base, cases=cases)
