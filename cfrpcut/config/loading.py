"""Reading cases: YAML text → dict → overrides → validated `Case`, with one-line errors.

Every failure raises `ConfigError` whose message is one line naming the field path, the value
and what is allowed, e.g. ``tool.rake_deg = 95: must be between -45 and 60 (degrees)``.
The CLI prints it as ``error: <message>`` and exits with code 2.

Merge semantics of overrides (``--set path=value``, campaign sweeps): values are YAML-parsed
and set into the raw input before validation, so derived defaults are recomputed. A change
of ``method.kind`` (applied before every other override) replaces the whole ``method`` block
with that method's defaults; overrides of ``method.*`` given with it then apply on top.
"""

from __future__ import annotations

import copy
import re
import types
import typing
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

import yaml
from annotated_types import Ge, Gt, Le, Lt
from pydantic import BaseModel, ValidationError

from cfrpcut.config.case import METHOD_MODELS, SCHEMA_VERSION, Case

__all__ = [
    "ConfigError", "load_case", "load_case_text", "parse_yaml_text", "read_yaml_file",
    "parse_set_options", "apply_overrides", "validate_case", "case_to_yaml",
    "format_validation_error",
]


class ConfigError(ValueError):
    """A user error in a case: the message is one line, without the leading 'error: '."""


# ------------------------------------------------------------------------------------- YAML
class StrictYamlLoader(yaml.SafeLoader):
    """SafeLoader that rejects duplicate keys (PyYAML silently keeps the last one) and reads
    every exponent float (3e8, 3.0e8, 1e-3) as a number, as YAML 1.2 does (PyYAML follows
    YAML 1.1, which wants a dot and a signed exponent and reads 3e8 and 3.0e8 as strings)."""


def _construct_mapping(loader: StrictYamlLoader, node: yaml.MappingNode, deep: bool = False):
    loader.flatten_mapping(node)
    out: dict[Any, Any] = {}
    for key_node, value_node in node.value:
        key = loader.construct_object(key_node, deep=deep)
        try:
            hash(key)
        except TypeError:
            raise ConfigError(f"line {key_node.start_mark.line + 1}: a mapping key must be a "
                              f"plain value") from None
        if key in out:
            raise ConfigError(f"line {key_node.start_mark.line + 1}: duplicate key '{key}'")
        out[key] = loader.construct_object(value_node, deep=deep)
    return out


StrictYamlLoader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG, _construct_mapping)


_NOT_DECIMAL = [  # (pattern, how YAML 1.1 reads it); a reader and YAML 1.2 read them otherwise
    (re.compile(r".*:.*"), "a base-60 number (1:30 is 90)"),
    (re.compile(r"[-+]?0[0-7_]+"), "an octal number (010 is 8)"),
    (re.compile(r"[-+]?0[xXbB].*"), "a hexadecimal or binary number"),
]


def _decimal_only(construct):
    """Numbers that YAML 1.1 reads in another base are refused (a physical input would change
    silently): base 60, a leading zero (octal), 0x and 0b."""
    def checked(loader, node):
        for pattern, reads_as in _NOT_DECIMAL:
            if pattern.fullmatch(str(node.value)):
                raise ConfigError(f"line {node.start_mark.line + 1}: {node.value!r} reads as "
                                  f"{reads_as} in YAML 1.1; write the number in decimal, or "
                                  f"quote it")
        return construct(loader, node)
    return checked


StrictYamlLoader.add_constructor("tag:yaml.org,2002:int", _decimal_only(yaml.SafeLoader.construct_yaml_int))
StrictYamlLoader.add_constructor("tag:yaml.org,2002:float", _decimal_only(yaml.SafeLoader.construct_yaml_float))
StrictYamlLoader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"^[-+]?(?:[0-9][0-9_]*(?:\.[0-9_]*)?|\.[0-9_]+)[eE][-+]?[0-9]+$"),
    list("-+0123456789."))


def one_line(text: object) -> str:
    """Collapse any text to one line (messages are one line)."""
    return " ".join(str(text).split())


def load_yaml(text: str, source: str) -> Any:
    """Strict YAML (duplicate keys rejected) with one-line errors naming the source and line."""
    try:
        return yaml.load(text, Loader=StrictYamlLoader)  # noqa: S506 (a SafeLoader subclass)
    except ConfigError as e:
        raise ConfigError(f"{source}: {e}") from None
    except yaml.MarkedYAMLError as e:
        mark = e.problem_mark or e.context_mark
        where = f"line {mark.line + 1}, column {mark.column + 1}" if mark else "?"
        what = one_line(e.problem or e.context or "invalid YAML")
        raise ConfigError(f"{source}: YAML syntax error at {where}: {what}") from None
    except yaml.YAMLError as e:
        raise ConfigError(f"{source}: YAML error: {one_line(e)}") from None
    except RecursionError:
        raise ConfigError(f"{source}: YAML nested too deeply (a config has a few levels)") \
            from None


def read_text(path: str | Path, what: str = "case file") -> str:
    """A UTF-8 text file, or a one-line ConfigError saying why it cannot be read."""
    p = Path(path)
    try:
        if p.exists() and not (p.is_file() or p.is_dir()):  # a FIFO would block, /dev/zero fill memory
            raise ConfigError(f"{p}: not a regular file")
        return p.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ConfigError(f"{p}: no such file") from None
    except IsADirectoryError:
        raise ConfigError(f"{p}: is a directory, not a {what}") from None
    except UnicodeDecodeError:
        raise ConfigError(f"{p}: not a UTF-8 text file") from None
    except OSError as e:
        raise ConfigError(f"{p}: cannot read ({e.strerror})") from None


def parse_yaml_text(text: str, source: str = "<text>") -> dict[str, Any]:
    """Parse a case document; it must be a non-empty mapping."""
    doc = load_yaml(text, source)
    if doc is None:
        raise ConfigError(f"{source}: the file is empty; a case is a mapping with at least "
                          f"'version: {SCHEMA_VERSION}' (try: cfrpcut init > case.yaml)")
    if not isinstance(doc, dict):
        raise ConfigError(f"{source}: a case must be a mapping of fields (name: value), "
                          f"not a {_kind(doc)}")
    return doc


def read_yaml_file(path: str | Path) -> dict[str, Any]:
    return parse_yaml_text(read_text(path), source=str(path))


def _kind(v: Any) -> str:
    if isinstance(v, bool):
        return "boolean"
    if isinstance(v, (int, float)):
        return "number"
    if isinstance(v, str):
        return "string"
    if isinstance(v, list):
        return "list"
    if isinstance(v, dict):
        return "mapping"
    return type(v).__name__


# -------------------------------------------------------------------------------- overrides
def parse_set_options(items: Iterable[str]) -> list[tuple[str, Any]]:
    """``["tool.rake_deg=20", ...]`` → ``[("tool.rake_deg", 20), ...]``; values YAML-parsed."""
    out = []
    for item in items:
        if "=" not in item:
            raise ConfigError(f"--set {item}: expected path.to.field=value")
        path, _, raw = item.partition("=")
        path = path.strip()
        if not path:
            raise ConfigError(f"--set {item}: the field path is empty")
        try:
            value = yaml.load(raw, Loader=StrictYamlLoader) if raw.strip() else None
        except (yaml.YAMLError, ConfigError) as e:
            raise ConfigError(f"--set {item}: the value is not valid YAML "
                              f"({one_line(getattr(e, 'problem', None) or e)})") from None
        except RecursionError:
            raise ConfigError(f"--set {path}=...: the value is nested too deeply") from None
        out.append((path, value))
    return out


def _model_of(annotation: Any) -> type[BaseModel] | None:
    """The BaseModel class of a field annotation (unwrapping Optional), if any."""
    if isinstance(annotation, type) and issubclass(annotation, BaseModel):
        return annotation
    origin = typing.get_origin(annotation)
    if origin in (typing.Union, types.UnionType):
        for a in typing.get_args(annotation):
            m = _model_of(a)
            if m is not None:
                return m
    if origin is typing.Annotated:
        return _model_of(typing.get_args(annotation)[0])
    return None


def _method_kind(data: Mapping[str, Any]) -> str:
    m = data.get("method")
    kind = m.get("kind", "sph") if isinstance(m, dict) else "sph"
    return kind if kind in METHOD_MODELS else "sph"


def _check_path(parts: list[str], data: Mapping[str, Any], shown: str) -> None:
    """Raise ConfigError unless `parts` names a field of the schema."""
    model: type[BaseModel] = Case
    for i, part in enumerate(parts):
        here = ".".join(parts[:i]) or "the case"
        fields = model.model_fields
        if part not in fields:
            raise ConfigError(f"--set {shown}: unknown field '{'.'.join(parts[:i + 1])}' "
                              f"({here} has: {', '.join(fields)})")
        if i == len(parts) - 1:
            return
        if model is Case and part == "method":
            model = METHOD_MODELS[_method_kind(data)]
            continue
        sub = _model_of(fields[part].annotation)
        if sub is None:
            raise ConfigError(f"--set {shown}: '{'.'.join(parts[:i + 1])}' is a value, "
                              f"not a section")
        model = sub


def _set_path(data: dict[str, Any], parts: list[str], value: Any, shown: str) -> None:
    node = data
    for i, part in enumerate(parts[:-1]):
        nxt = node.get(part)
        if nxt is None:
            nxt = node[part] = {}
        if not isinstance(nxt, dict):
            raise ConfigError(f"--set {shown}: '{'.'.join(parts[:i + 1])}' in the file is a "
                              f"{_kind(nxt)}, not a mapping")
        node = nxt
    node[parts[-1]] = value


def apply_overrides(data: Mapping[str, Any],
                    overrides: Mapping[str, Any] | Iterable[tuple[str, Any]]) -> dict[str, Any]:
    """A copy of the raw case `data` with dotted-path overrides applied (merge semantics above).

    >>> apply_overrides({"version": 1}, {"method.kind": "fem", "method.seed_um": 0.5})["method"]
    {'kind': 'fem', 'seed_um': 0.5}
    """
    out = copy.deepcopy(dict(data))
    items = list(overrides.items() if isinstance(overrides, Mapping) else overrides)
    # a method switch first: it replaces the block, the other method.* overrides apply on top
    items.sort(key=lambda kv: 0 if kv[0].strip() in ("method.kind", "method") else 1)
    for path, value in items:
        path = path.strip()
        shown = f"{path}={value!r}" if not isinstance(value, str) else f"{path}={value}"
        parts = path.split(".")
        if any(not p for p in parts):
            raise ConfigError(f"--set {shown}: malformed field path '{path}'")
        _check_path(parts, out, shown)
        if parts == ["method", "kind"]:
            old = out.get("method")
            old_kind = old.get("kind", "sph") if isinstance(old, dict) else None
            if value != old_kind:
                out["method"] = {"kind": value}
            continue
        _set_path(out, parts, value, shown)
    return out


# ------------------------------------------------------------------------------ validation
_UNITS = (
    ("_um", "µm"), ("_deg", "degrees"), ("_GPa", "GPa"), ("_MPa", "MPa"),
    ("_mm_per_min", "mm/min"), ("_kg_per_m3", "kg/m³"), ("_N_per_mm", "N/mm"),
    ("_steps", "steps"), ("_m_per_s", "m/s"),
)


def _unit(name: str) -> str:
    for suffix, unit in _UNITS:
        if name.endswith(suffix):
            return unit
    return ""


def _display_loc(loc: tuple) -> tuple[list[str | int], type[BaseModel] | None, str | None]:
    """Field path without union tags; the model holding the last field and its name."""
    parts: list[str | int] = []
    model: type[BaseModel] | None = Case
    last_model: type[BaseModel] | None = None
    last_name: str | None = None
    skip_tag = False
    for item in loc:
        if skip_tag:
            skip_tag = False
            if isinstance(item, str) and item in METHOD_MODELS:
                model = METHOD_MODELS[item]
                continue
        if isinstance(item, int):
            parts.append(item)
            continue
        parts.append(item)
        if model is not None and item in model.model_fields:
            last_model, last_name = model, item
            if model is Case and item == "method":
                skip_tag = True
                model = None
                continue
            model = _model_of(model.model_fields[item].annotation)
        else:
            last_model, last_name = model, None
            model = None
    return parts, last_model, last_name


def _path_str(parts: list[str | int]) -> str:
    s = ""
    for p in parts:
        s += f"[{p}]" if isinstance(p, int) else (f".{p}" if s else p)
    return s


def _bounds_text(model: type[BaseModel] | None, name: str | None) -> str | None:
    if model is None or name is None or name not in model.model_fields:
        return None
    lo = hi = None
    lo_incl = hi_incl = True
    for m in model.model_fields[name].metadata:
        if isinstance(m, Ge):
            lo, lo_incl = m.ge, True
        elif isinstance(m, Gt):
            lo, lo_incl = m.gt, False
        elif isinstance(m, Le):
            hi, hi_incl = m.le, True
        elif isinstance(m, Lt):
            hi, hi_incl = m.lt, False
    unit = _unit(name)
    u = f" ({unit})" if unit else ""
    if lo is not None and hi is not None:
        if lo_incl and hi_incl:
            return f"must be between {lo:g} and {hi:g}{u}"
        return f"must be {'>=' if lo_incl else '>'} {lo:g} and {'<=' if hi_incl else '<'} {hi:g}{u}"
    if lo is not None:
        return f"must be {'>=' if lo_incl else '>'} {lo:g}{u}"
    if hi is not None:
        return f"must be {'<=' if hi_incl else '<'} {hi:g}{u}"
    return None


def _value_text(v: Any) -> str:
    if isinstance(v, str):
        s = repr(v)
    elif isinstance(v, bool) or v is None:
        s = {True: "true", False: "false", None: "null"}[v]
    elif isinstance(v, float):
        s = f"{v:g}"
    elif isinstance(v, (dict, list)):
        s = one_line(yaml.safe_dump(v, default_flow_style=True, width=10_000)).strip()
    else:
        s = repr(v)
    return s if len(s) <= 60 else s[:57] + "..."


def _one_error(err: dict[str, Any]) -> str:
    typ = err["type"]
    ctx = err.get("ctx") or {}
    if typ == "conflict":  # cross-field: the message names every field
        return one_line(err["msg"])
    parts, model, name = _display_loc(tuple(err["loc"]))
    path = _path_str(parts) or "the case"
    value = err.get("input")
    if typ == "invalid_key":
        parent = _path_str(parts[:-1]) or "the case"
        return f"{parent}: field name {_value_text(value)} is not a string"
    if typ == "missing":
        if path == "version":
            return f"version: missing; add 'version: {SCHEMA_VERSION}' (the schema this program reads)"
        return f"{path}: required field missing"
    if typ == "extra_forbidden":
        allowed = ", ".join(model.model_fields) if model is not None else ""
        parent = _path_str(parts[:-1]) or "the case"
        return f"{path}: unknown field ({parent} has: {allowed})"
    if typ in ("union_tag_invalid", "union_tag_not_found"):
        kinds = ", ".join(repr(k) for k in METHOD_MODELS)
        if typ == "union_tag_not_found":
            return f"{path}.kind: missing; must be one of {kinds}"
        return f"{path}.kind = {_value_text(ctx.get('tag'))}: must be one of {kinds}"
    shown = f"{path} = {_value_text(value)}"
    if typ in ("greater_than", "greater_than_equal", "less_than", "less_than_equal"):
        return f"{shown}: {_bounds_text(model, name) or one_line(err['msg']).lower()}"
    if path == "version" and typ == "literal_error":
        return f"{shown}: this program reads schema version {SCHEMA_VERSION} only"
    unit = _unit(name or "")
    u = f" ({unit})" if unit else ""
    simple = {
        "float_type": f"must be a number{u}", "float_parsing": f"must be a number{u}",
        "int_type": "must be an integer", "int_parsing": "must be an integer",
        "int_from_float": "must be an integer",
        "bool_type": "must be true or false", "bool_parsing": "must be true or false",
        "string_type": "must be a string", "finite_number": f"must be a finite number{u}",
        "list_type": "must be a list", "model_type": "must be a mapping of fields",
        "dict_type": "must be a mapping of fields", "model_attributes_type": "must be a mapping of fields",
        "string_pattern_mismatch": "may contain only letters, digits, '.', '_' and '-' and "
                                   "must start with a letter or digit",
    }
    if typ in simple:
        return f"{shown}: {simple[typ]}"
    if typ == "literal_error":
        return f"{shown}: must be one of {ctx.get('expected', '?')}"
    if typ in ("too_short", "too_long"):
        return f"{shown}: {one_line(err['msg']).lower()}"
    if typ == "string_too_short":
        return f"{path}: must not be empty"
    return f"{shown}: {one_line(err['msg'])}"


def format_validation_error(exc: ValidationError) -> str:
    """The first error of a ValidationError as one line (with a count of the others)."""
    errs = exc.errors(include_url=False)
    if not errs:
        return "invalid case"
    first = _one_error(errs[0])
    if len(errs) > 1:
        first += f" (and {len(errs) - 1} more error{'s' if len(errs) > 2 else ''})"
    return first


def validate_case(data: Mapping[str, Any]) -> Case:
    """Validate a raw case mapping; raise ConfigError with a one-line message."""
    if not isinstance(data, Mapping):
        raise ConfigError(f"a case must be a mapping of fields, not a {_kind(data)}")
    try:
        return Case.model_validate(dict(data))
    except ValidationError as e:
        raise ConfigError(format_validation_error(e)) from None


def load_case(path: str | Path,
              overrides: Iterable[str] | Mapping[str, Any] | None = None) -> Case:
    """Read, override (``["a.b=v"]`` strings or a ``{path: value}`` mapping) and validate."""
    data = read_yaml_file(path)
    if overrides:
        items = (overrides.items() if isinstance(overrides, Mapping)
                 else parse_set_options(overrides))
        data = apply_overrides(data, items)
    return validate_case(data)


def load_case_text(text: str, source: str = "<text>") -> Case:
    return validate_case(parse_yaml_text(text, source))


def case_to_yaml(case: Case) -> str:
    """The validated case as YAML (every field, derived values filled in)."""
    return yaml.safe_dump(case.model_dump(mode="json"), sort_keys=False, allow_unicode=True,
                          default_flow_style=None, width=100)
