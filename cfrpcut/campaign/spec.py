"""The campaign file: a base case and a sweep over any dotted config path (pydantic v2).

```yaml
version: 1
name: paper-2d                      # campaign name (letters, digits, . _ -)
base: ../configs/sph-2d-0deg.yaml   # a case file, relative to this file, or an inline mapping
sweep:
  grid:                             # cartesian product, in the order written
    workpiece.fibre_orientation_deg: [0, 45, 90, 135]
    method.kind: [sph, fem]         # switching the method replaces the whole block
  cases:                            # explicit list; combined with every grid point
    - {}                            # the base itself
    - {label: soft, materials.matrix.yield_MPa: 60}
execution:                          # optional; the command line wins
  jobs: 2
  threads_per_case: 1
  dask:
    scheduler: tcp://10.0.0.1:8786  # a running scheduler, or a jobqueue cluster:
    jobqueue: {kind: slurm, cores: 16, memory: 64GB, walltime: "04:00:00", jobs: 4}
```

Unknown fields are errors (extra="forbid"); every message is one line naming the field.
The full description is docs/campaigns.md.
"""

from __future__ import annotations

from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator

from cfrpcut.config import ConfigError
from cfrpcut.config.loading import load_yaml, one_line

__all__ = ["CampaignSpec", "Sweep", "Execution", "DaskSpec", "JobqueueSpec", "parse_campaign_text",
           "CAMPAIGN_VERSION", "LABEL_KEY"]

CAMPAIGN_VERSION = 1
#: key of an explicit case that names it (not a config field)
LABEL_KEY = "label"


class _Block(BaseModel):
    model_config = ConfigDict(extra="forbid", strict=True)


class JobqueueSpec(_Block):
    """A dask-jobqueue cluster: one batch job = one node-sized group of Dask workers."""

    kind: Literal["slurm", "pbs"] = Field(description="batch system")
    cores: int = Field(ge=1, le=4096, description="cores per job (one node or a share of it)")
    memory: str = Field(min_length=1, description="memory per job, e.g. '64GB'")
    processes: int = Field(1, ge=1, le=4096,
                           description="Dask worker processes per job; each runs one case at a "
                                       "time with cores/processes Numba threads")
    walltime: str = Field("04:00:00", min_length=1, description="job wall time, HH:MM:SS")
    queue: str | None = Field(None, description="partition (SLURM) or queue (PBS)")
    account: str | None = Field(None, description="account / project to charge")
    jobs: int = Field(1, ge=1, le=100_000, description="number of batch jobs to start")
    job_extra_directives: list[str] = Field(
        default_factory=list, description="extra #SBATCH / #PBS lines, e.g. '--constraint=cpu'")
    job_script_prologue: list[str] = Field(
        default_factory=list,
        description="shell lines run before the worker starts, e.g. 'source ~/venv/bin/activate'")
    local_directory: str | None = Field(None, description="node-local scratch for Dask")

    @model_validator(mode="after")
    def _divides(self) -> "JobqueueSpec":
        if self.processes > self.cores:
            raise ValueError(f"execution.dask.jobqueue.processes = {self.processes} is more than "
                             f"execution.dask.jobqueue.cores = {self.cores}")
        return self


class DaskSpec(_Block):
    scheduler: str | None = Field(None, min_length=1,
                                  description="address of a running scheduler, tcp://host:8786")
    jobqueue: JobqueueSpec | None = None

    @model_validator(mode="after")
    def _one(self) -> "DaskSpec":
        if (self.scheduler is None) == (self.jobqueue is None):
            raise ValueError("execution.dask: give exactly one of scheduler, jobqueue")
        return self


class Execution(_Block):
    jobs: int | None = Field(None, ge=1, le=4096,
                             description="local worker processes; null = all cores")
    threads_per_case: int | None = Field(
        None, ge=1, le=4096, description="Numba threads per case; null = cores // jobs")
    dask: DaskSpec | None = None


class Sweep(_Block):
    grid: dict[str, list[Any]] = Field(
        default_factory=dict, description="dotted path -> list of values; cartesian product")
    cases: list[dict[str, Any]] = Field(
        default_factory=list,
        description="explicit cases (dotted path -> value, optional 'label'); each is combined "
                    "with every grid point")

    @field_validator("grid")
    @classmethod
    def _grid_lists(cls, v: dict[str, list[Any]]) -> dict[str, list[Any]]:
        for path, values in v.items():
            if not values:
                raise ValueError(f"sweep.grid.{path}: empty list; give at least one value")
        return v

    @field_validator("cases")
    @classmethod
    def _labels(cls, v: list[dict[str, Any]]) -> list[dict[str, Any]]:
        for i, c in enumerate(v):
            if LABEL_KEY in c and not (isinstance(c[LABEL_KEY], str) and c[LABEL_KEY].strip()):
                raise ValueError(f"sweep.cases[{i}].label: must be a non-empty string")
        return v

    @model_validator(mode="after")
    def _not_empty(self) -> "Sweep":
        if not self.grid and not self.cases:
            raise ValueError("sweep: empty; give sweep.grid (path: [values]) and/or sweep.cases "
                             "(a list of {path: value})")
        for i, c in enumerate(self.cases):
            both = sorted(set(c) & set(self.grid))
            if both:
                raise ValueError(f"sweep.cases[{i}].{both[0]}: also swept in sweep.grid; a field "
                                 f"is set by the grid or by the cases, not both")
        return self


class CampaignSpec(_Block):
    version: Literal[1] = Field(description="campaign schema version; this program reads 1")
    name: str = Field(min_length=1, max_length=80, pattern=r"^[A-Za-z0-9][A-Za-z0-9._-]*$",
                      description="campaign name; the default output directory is results/NAME")
    description: str = Field("", description="free text, copied into the campaign directory")
    base: str | dict[str, Any] = Field(
        description="base case: a case file path (relative to the campaign file) or an inline "
                    "case mapping")
    sweep: Sweep
    execution: Execution = Field(default_factory=Execution)

    @field_validator("base")
    @classmethod
    def _base(cls, v: str | dict[str, Any]) -> str | dict[str, Any]:
        if isinstance(v, str) and not v.strip():
            raise ValueError("base: empty path")
        return v


# ------------------------------------------------------------------------------- parsing
def _loc(loc: tuple) -> str:
    s = ""
    for p in loc:
        if isinstance(p, int):
            s += f"[{p}]"
        else:
            s += f".{p}" if s else str(p)
    return s


def _format(e: ValidationError) -> str:
    errs = e.errors(include_url=False)
    # a misspelt field also makes the right one 'missing': name the misspelling first
    errs.sort(key=lambda x: 0 if x["type"] == "extra_forbidden" else 1)
    if errs[0]["loc"][:1] == ("base",):  # str | dict union: one error per member
        errs = [x for x in errs if x["loc"][:1] == ("base",)][:1]
    err = errs[0]
    loc = tuple(x for x in err["loc"] if x not in ("str", "dict[str,any]", "function-after"))
    # a union member tag in the location (base: str | dict) says nothing to the user
    loc = tuple(x for x in loc if not (isinstance(x, str) and x.startswith("dict[")))
    path = _loc(loc)
    typ = err["type"]
    more = f" (and {len(errs) - 1} more error{'s' if len(errs) > 2 else ''})" if len(errs) > 1 else ""
    if typ == "extra_forbidden":
        model = _model_at(loc[:-1])
        has = f" ({_loc(loc[:-1]) or 'the campaign'} has: {', '.join(model.model_fields)})" if model else ""
        return f"{path}: unknown field{has}{more}"
    if typ == "missing":
        return f"{path}: required field missing{more}"
    if typ == "value_error":
        # our validators' messages start with the field path already
        return one_line(err["msg"]).removeprefix("Value error, ") + more
    if path == "version" and typ == "literal_error":
        return f"version = {err.get('input')!r}: this program reads campaign version " \
               f"{CAMPAIGN_VERSION} only{more}"
    if typ == "string_pattern_mismatch":
        return f"{path} = {err.get('input')!r}: may contain only letters, digits, '.', '_' and " \
               f"'-' and must start with a letter or digit{more}"
    if path == "base" and typ in ("string_type", "dict_type"):
        return f"base: must be a case file path or an inline case mapping{more}"
    return f"{path or 'the campaign'} = {one_line(repr(err.get('input')))[:60]}: " \
           f"{one_line(err['msg']).lower()}{more}"


def _model_at(loc: tuple) -> type[BaseModel] | None:
    model: type[BaseModel] | None = CampaignSpec
    for p in loc:
        if model is None or isinstance(p, int) or p not in model.model_fields:
            return None
        ann = model.model_fields[p].annotation
        model = next((a for a in (ann, *getattr(ann, "__args__", ()))
                      if isinstance(a, type) and issubclass(a, BaseModel)), None)
    return model


def parse_campaign_text(text: str, source: str = "<campaign>") -> CampaignSpec:
    """YAML text -> validated CampaignSpec; ConfigError('SOURCE: one line') on any error."""
    doc = load_yaml(text, source)
    if doc is None:
        raise ConfigError(f"{source}: the file is empty; a campaign is a mapping with version, "
                          f"name, base and sweep (see docs/campaigns.md)")
    if not isinstance(doc, dict):
        kind = type(doc).__name__.replace("str", "string").replace("list", "list")
        raise ConfigError(f"{source}: a campaign must be a mapping of fields (version, name, "
                          f"base, sweep), not a {kind}")
    try:
        return CampaignSpec.model_validate(doc)
    except ValidationError as e:
        raise ConfigError(f"{source}: {_format(e)}") from None
