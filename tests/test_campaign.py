"""Campaign runner (issue 7): expansion, identity, local pool vs Dask, failures, reruns, kill.

The cases are the quickstart scene run by the real `run_case` with `CFRPCUT_SOLVER=none`
(scene and result file only, well under a second per case; the solvers take minutes), so
these tests exercise the campaign machinery, not the physics.
"""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import typer
from typer.testing import CliRunner

from cfrpcut.campaign.cli import campaign
from cfrpcut.campaign.executors import DaskExecutor, LocalExecutor, plan_threads
from cfrpcut.campaign.expand import load_campaign
from cfrpcut.campaign.naming import make_alias, physics_hash, safe_child, sanitise
from cfrpcut.campaign.run import VOLATILE_COLUMNS, results_table, run_campaign
from cfrpcut.campaign.store import read_status
from cfrpcut.config import ConfigError, load_case
from cfrpcut.runner import run_case

ROOT = Path(__file__).resolve().parents[1]
QUICKSTART = ROOT / "configs" / "quickstart.yaml"
THIS = "test_campaign"  # this module, importable by spawned workers (tests/ is on sys.path)

app = typer.Typer()
app.command("campaign")(campaign)


@app.callback()
def _main() -> None:
    """test app"""


cli = CliRunner()
FAST = {"CFRPCUT_SOLVER": "none", "NUMBA_NUM_THREADS": "1"}


@pytest.fixture(autouse=True)
def _scene_only(monkeypatch):
    """Scene-only runs, inherited by the spawned workers (they copy os.environ)."""
    for k, v in FAST.items():
        monkeypatch.setenv(k, v)


# ---------------------------------------------------------------- runners used by the tests
def failing_at_90(case, out_dir):
    """The real runner, except that θ = 90° raises as an unstable run would."""
    if case.workpiece.fibre_orientation_deg == 90.0:
        raise FloatingPointError("simulated instability: NaN in the velocity at step 123")
    return run_case(case, out_dir)


def slow_at_90(case, out_dir):
    """The real runner; θ ≥ 90° first sleeps, so the campaign can be killed while it runs."""
    if case.workpiece.fibre_orientation_deg >= 90.0:
        time.sleep(120)
    return run_case(case, out_dir)


def reports_progress(case, out_dir, progress):
    """A runner that reports progress the way the solvers' callback does (fraction, state)."""
    class State:
        step = 7
    progress(0.25, State())
    s = read_status(out_dir)
    if not (s.get("state") == "running" and s.get("progress") == 0.25 and s.get("step") == 7):
        raise AssertionError(f"progress not recorded: {s}")
    return run_case(case, out_dir)


def write_campaign(tmp: Path, name: str = "tiny", extra: str = "") -> Path:
    p = tmp / f"{name}.yaml"
    p.write_text(f"""version: 1
name: {name}
base: {QUICKSTART}
sweep:
  grid:
    workpiece.fibre_orientation_deg: [0, 45, 90]
  cases:
    - {{}}
    - {{label: rake20, tool.rake_deg: 20}}
{extra}""", encoding="utf-8")
    return p


def stable(df):
    """The result table without where/when columns (run time, host, pid, times)."""
    return df.drop(columns=[c for c in VOLATILE_COLUMNS if c in df.columns]).reset_index(drop=True)


# ------------------------------------------------------------------------ identity, aliases
def test_hash_is_of_the_validated_physics_only():
    a = load_case(QUICKSTART)
    # 1 vs 1.0, runtime, output and the name do not change the identity
    b = load_case(QUICKSTART, {"tool.rake_deg": 25, "runtime.threads": 7, "name": "other",
                               "output.n_frames": 3, "output.directory": "/elsewhere"})
    assert physics_hash(a) == physics_hash(b)
    # an explicit derived default is the same physics as the null it replaces
    c = load_case(QUICKSTART, {"workpiece.micro_zone_depth_um": a.workpiece.micro_zone_depth_um})
    assert physics_hash(a) == physics_hash(c)
    # any physics change does
    d = load_case(QUICKSTART, {"tool.rake_deg": 25.000001})
    assert physics_hash(a) != physics_hash(d)


@pytest.mark.parametrize("hostile", ["../../x", "/etc/passwd", "..", ".", "a/../../b", "~root",
                                     "x\0y", "C:\\evil", "$(rm -rf ~)", "-rf", "." * 300, ""])
def test_alias_from_hostile_value_stays_inside(tmp_path, hostile):
    root = tmp_path / "camp"
    root.mkdir()
    for alias in (make_alias({"name": hostile}), make_alias({}, hostile), sanitise(hostile)):
        assert alias and "/" not in alias and "\\" not in alias and ".." not in alias
        d = safe_child(root, f"{alias}-0123456789ab")
        assert d.parent == root.resolve()


@pytest.mark.parametrize("cases, first", [
    ('[{label: a, cut.length_um: 4}, {label: a, cut.length_um: 5}]', "sweep.cases[0]"),
    ('[{cut.length_um: 3.0000001}, {cut.length_um: 3.0000002}]', "sweep.cases[0]")])
def test_two_cases_with_one_alias_are_refused(tmp_path, cases, first):
    """Results, status and tables are keyed by the alias: two physics configs that would share
    one (the same label, or values that print alike at %g) are a one-line error naming both."""
    f = tmp_path / "dup.yaml"
    f.write_text(f"version: 1\nname: dup\nbase: {QUICKSTART}\nsweep:\n  cases: {cases}\n",
                 encoding="utf-8")
    with pytest.raises(ConfigError, match=r"sweep.cases\[1\]: the case alias .* is also that of "
                                          + re.escape(first)):
        load_campaign(f)


def test_the_report_expands_a_campaign_whose_base_is_relative(tmp_path):
    """The campaign directory keeps the file as given and where it was read from
    (`campaign.origin`), so the report can expand a relative `base:` (the shipped campaigns'
    `../configs/...`) from there and evaluate the sensitivity."""
    import shutil

    from cfrpcut.report.build import campaign_changes

    src = tmp_path / "project" / "campaigns"
    (src.parent / "configs").mkdir(parents=True)
    src.mkdir()
    shutil.copy(QUICKSTART, src.parent / "configs" / "base.yaml")
    f = src / "sens.yaml"
    f.write_text("version: 1\nname: sens\nbase: ../configs/base.yaml\nsweep:\n"
                 "  cases: [{label: base}, {label: rake20, tool.rake_deg: 20}]\n", encoding="utf-8")
    out = tmp_path / "elsewhere" / "sens"
    res = run_campaign(load_campaign(f), out, executor=LocalExecutor(1, 1), live=False,
                       echo=lambda s: None)
    assert res.ok
    changes, note = campaign_changes(out)
    assert note is None
    assert sorted(changes.values()) == ["", "rake20"]


def test_hostile_label_in_a_campaign_stays_inside(tmp_path):
    camp_file = tmp_path / "h.yaml"
    camp_file.write_text(f"""version: 1
name: hostile
base: {QUICKSTART}
sweep:
  cases:
    - {{label: "../../x", tool.rake_deg: 20}}
    - {{label: "../../../etc/y", tool.rake_deg: 21}}
""", encoding="utf-8")
    camp = load_campaign(camp_file)
    out = tmp_path / "out" / "camp"
    res = run_campaign(camp, out, executor=LocalExecutor(1, 1), live=False, echo=lambda s: None)
    assert res.ok
    made = [p for p in tmp_path.rglob("*.h5")]
    assert len(made) == 2
    for p in made:
        assert p.resolve().parent.parent == out.resolve()
    assert not (tmp_path / "x").exists() and not (tmp_path / "out" / "x").exists()


def test_unsafe_directory_names_are_refused(tmp_path):
    for bad in ("..", "../x", "a/b", ""):
        with pytest.raises(ValueError):
            safe_child(tmp_path, bad)


def test_threads_never_oversubscribe():
    for cores in (1, 2, 16, 64):
        for jobs in (None, 1, 2, 3, 8):
            n, t = plan_threads(jobs, None, cores)
            assert n * t <= max(cores, n) and t >= 1


# ------------------------------------------------------------------------------- expansion
def test_expansion_order_merge_and_validation(tmp_path):
    camp = load_campaign(write_campaign(tmp_path))
    assert [c.alias for c in camp.cases] == [
        "theta-0", "theta-0_rake20", "theta-45", "theta-45_rake20", "theta-90", "theta-90_rake20"]
    assert camp.cases[1].case.tool.rake_deg == 20.0
    assert camp.cases[4].case.workpiece.fibre_orientation_deg == 90.0
    assert len({c.digest for c in camp.cases}) == 6


def test_sweeping_method_kind_replaces_the_block(tmp_path):
    p = tmp_path / "m.yaml"
    p.write_text(f"""version: 1
name: methods
base: {QUICKSTART}
sweep:
  grid:
    method.kind: [sph, fem]
""", encoding="utf-8")
    sph, fem = load_campaign(p).cases
    assert sph.case.method.kind == "sph" and sph.case.method.spacing_um == 2.0  # the file's
    assert fem.case.method.kind == "fem" and fem.case.method.seed_um == 1.0     # FEM default


def test_dry_run_prints_the_table_and_writes_nothing(tmp_path):
    out = tmp_path / "out"
    r = cli.invoke(app, ["campaign", str(write_campaign(tmp_path)), "--dry-run", "--out", str(out)])
    assert r.exit_code == 0, r.output
    assert "theta-45_rake20" in r.output and "6 cases: 0 complete, 6 to run" in r.output
    assert not out.exists()


def test_shipped_campaigns_validate():
    for f in sorted((ROOT / "campaigns").glob("*.yaml")):
        camp = load_campaign(f)
        # a sweep: the crack-band experiment has the 3 seeds an observed order needs, the
        # plane-offsets one the 5 offsets of its table (docs/fem.md)
        least = {"fem-crack-band.yaml": 3, "fem-plane-offsets.yaml": 5}.get(f.name, 8)
        assert len(camp.cases) >= least, f.name
    # the crack-band experiment is the FEM resolution study's 90° physics but for the band
    band = {c.case.method.seed_um: c.case for c in load_campaign(ROOT / "campaigns" / "fem-crack-band.yaml").cases}
    plain = {c.case.method.seed_um: c.case for c in load_campaign(ROOT / "campaigns" / "fem-resolution.yaml").cases
             if c.case.workpiece.fibre_orientation_deg == 90}
    for seed in (1.0, 0.75):
        b = band[seed].model_copy(deep=True)
        assert b.damage.fem.crack_band_um == 1.0
        b.damage.fem.crack_band_um = 0.0
        assert b.physics_dict() == {**plain[seed].physics_dict(), "name": b.name}, seed
    # the paper-2d campaign runs the shipped configs' physics
    for c in load_campaign(ROOT / "campaigns" / "paper-2d.yaml").cases:
        m, t = c.case.method.kind, int(c.case.workpiece.fibre_orientation_deg)
        own = load_case(ROOT / "configs" / f"{m}-2d-{t}deg.yaml").physics_dict()
        assert {**c.case.physics_dict(), "name": own["name"]} == own, c.alias
    # the resolution studies' 1 µm cases are the shipped FEM and SPH configs
    for m, size in (("fem", "seed_um"), ("sph", "spacing_um")):
        res = [c for c in load_campaign(ROOT / "campaigns" / f"{m}-resolution.yaml").cases
               if getattr(c.case.method, size) == 1.0]
        assert len(res) == 2, m
        for c in res:
            t = int(c.case.workpiece.fibre_orientation_deg)
            own = load_case(ROOT / "configs" / f"{m}-2d-{t}deg.yaml")
            assert {**c.case.physics_dict(), "name": own.name} == own.physics_dict(), c.alias
    sens = load_campaign(ROOT / "campaigns" / "sensitivity-2d.yaml")
    ult = {c.alias: c.case.materials.matrix.ultimate_MPa for c in sens.cases}
    # ±20 % of the 120 MPa ultimate stress of the default curve
    assert ult["theta-0_sph_ultimate-minus20pc"] == pytest.approx(96.0)
    assert ult["theta-0_sph_ultimate-plus20pc"] == pytest.approx(144.0)
    assert ult["theta-90_fem_base"] == pytest.approx(120.0)
    rho = {c.alias: c.case.materials.matrix.density_kg_per_m3 for c in sens.cases}
    assert rho["theta-90_fem_density-plus5pc"] == pytest.approx(1.05 * rho["theta-90_fem_base"])


# ---------------------------------------------------------- running: local pool and Dask
def test_local_pool_failure_rerun_and_dask_identical(tmp_path):
    camp = load_campaign(write_campaign(tmp_path))
    lines: list[str] = []
    local = tmp_path / "local"
    res = run_campaign(camp, local, executor=LocalExecutor(2, 1), runner=f"{THIS}:failing_at_90",
                       live=False, echo=lines.append)
    # the two θ = 90° cases fail with their error; the other four complete
    assert sorted(res.failed) == ["theta-90", "theta-90_rake20"] and res.done == 4
    for c in camp.cases:
        s = read_status(local / c.dir_name)
        assert s["state"] == ("failed" if "theta-90" in c.alias else "done")
        assert (local / c.dir_name / "config.yaml").is_file()
        assert (local / c.dir_name / "log.txt").is_file()
    s = read_status(local / camp.cases[4].dir_name)
    assert s["error"].startswith("FloatingPointError: simulated instability")
    assert "Traceback" in (local / camp.cases[4].dir_name / "log.txt").read_text()
    assert "\n" not in s["error"]
    # the resolved config is the validated case with its alias as name
    cfg = load_case(local / camp.cases[1].dir_name / "config.yaml")
    assert physics_hash(cfg) == camp.cases[1].digest and cfg.name == "theta-0_rake20"

    # rerun: the done cases are skipped, the failed ones retried (and now succeed)
    mtimes = {c.alias: (local / c.dir_name / f"{c.alias}.h5").stat().st_mtime_ns
              for c in camp.cases if "theta-90" not in c.alias}
    lines.clear()
    res = run_campaign(camp, local, executor=LocalExecutor(2, 1), live=False, echo=lines.append)
    assert res.ok and res.skipped == 4 and res.done == 2
    assert "2 retried" in lines[0]
    for a, m in mtimes.items():  # never recomputed
        c = next(c for c in camp.cases if c.alias == a)
        assert (local / c.dir_name / f"{a}.h5").stat().st_mtime_ns == m
    assert read_status(local / camp.cases[4].dir_name)["attempts"] == 2

    # a third run does nothing and says so
    lines.clear()
    res = run_campaign(camp, local, executor=LocalExecutor(2, 1), live=False, echo=lines.append)
    assert lines == ["nothing to do: 6 cases complete"] and res.skipped == 6

    # the same campaign on a real Dask LocalCluster gives the same table
    from distributed import Client, LocalCluster

    with LocalCluster(n_workers=1, threads_per_worker=1, processes=False,
                      dashboard_address=None) as cluster, Client(cluster) as client:
        dres = run_campaign(camp, tmp_path / "dask", executor=DaskExecutor(client, threads=1),
                            live=False, echo=lines.append)
    assert dres.ok and dres.done == 6
    t_local, t_dask = stable(results_table(local)), stable(results_table(tmp_path / "dask"))
    assert list(t_local.columns) == list(t_dask.columns)
    assert "result_digest" in t_local.columns and t_local["result_digest"].notna().all()
    assert t_local.equals(t_dask), (t_local.compare(t_dask) if t_local.shape == t_dask.shape
                                   else (t_local.shape, t_dask.shape))
    assert set(t_local["state"]) == {"done"}


def test_cli_exit_codes_and_nothing_to_do(tmp_path):
    out = tmp_path / "out"
    f = write_campaign(tmp_path, extra="execution: {jobs: 1}\n")
    r = cli.invoke(app, ["campaign", str(f), "--out", str(out), "--jobs", "2"])
    assert r.exit_code == 0, r.output
    assert "6 cases: 6 done" in r.output
    index = (out / "cases.csv").read_text()
    assert index.count("\n") == 7 and "theta-90_rake20" in index
    r = cli.invoke(app, ["campaign", str(f), "--out", str(out)])
    assert r.exit_code == 0 and "nothing to do: 6 cases complete" in r.output
    r = cli.invoke(app, ["campaign", str(f), "--out", str(out), "--dry-run"])
    assert "6 cases: 6 complete, 0 to run" in r.output


def test_killed_campaign_completes_only_the_missing_cases(tmp_path):
    """A real campaign process killed (SIGKILL, workers too) while θ = 90° runs; the rerun
    runs only the cases that were not done ('running' counts as not done)."""
    f = write_campaign(tmp_path)
    out = tmp_path / "out"
    code = ("import sys, typer; sys.path.insert(0, %r); "
            "from cfrpcut.campaign.expand import load_campaign; "
            "from cfrpcut.campaign.run import run_campaign; "
            "from cfrpcut.campaign.executors import LocalExecutor; "
            "run_campaign(load_campaign(%r), %r, executor=LocalExecutor(1, 1), "
            "runner='test_campaign:slow_at_90', live=False)") % (str(Path(__file__).parent),
                                                                  str(f), str(out))
    env = {**os.environ, **FAST}
    proc = subprocess.Popen([sys.executable, "-c", code], start_new_session=True, env=env,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    camp = load_campaign(f)
    slow = camp.cases[4]  # theta-90, fourth in the queue of a one-worker pool
    try:
        deadline = time.time() + 120
        while read_status(out / slow.dir_name).get("state") != "running":
            assert time.time() < deadline, "the campaign never reached the slow case"
            assert proc.poll() is None, "the campaign process ended early"
            time.sleep(0.2)
    finally:
        os.killpg(proc.pid, signal.SIGKILL)  # the driver and its worker, as a kill -9 would
        proc.wait()
    done_before = {c.alias for c in camp.cases if read_status(out / c.dir_name).get("state") == "done"}
    assert done_before == {"theta-0", "theta-0_rake20", "theta-45", "theta-45_rake20"}
    assert read_status(out / slow.dir_name)["state"] == "running"  # left by the killed worker
    mtimes = {c.alias: (out / c.dir_name / "status.json").stat().st_mtime_ns
              for c in camp.cases if c.alias in done_before}
    lines: list[str] = []
    res = run_campaign(camp, out, executor=LocalExecutor(1, 1), live=False, echo=lines.append)
    assert res.ok and res.skipped == 4 and res.done == 2
    assert lines[0].startswith("campaign tiny: 2 of 6 cases to run (4 complete")
    for c in camp.cases:
        if c.alias in done_before:
            assert (out / c.dir_name / "status.json").stat().st_mtime_ns == mtimes[c.alias]


def test_truncated_result_is_not_complete(tmp_path):
    camp = load_campaign(write_campaign(tmp_path))
    out = tmp_path / "out"
    assert run_campaign(camp, out, executor=LocalExecutor(2, 1), live=False,
                        echo=lambda s: None).ok
    c = camp.cases[2]
    h5 = out / c.dir_name / f"{c.alias}.h5"
    h5.write_bytes(h5.read_bytes()[:1000])
    lines: list[str] = []
    res = run_campaign(camp, out, executor=LocalExecutor(1, 1), live=False, echo=lines.append)
    assert res.ok and res.skipped == 5 and res.done == 1


def test_a_second_driver_on_the_same_directory_is_refused(tmp_path):
    from cfrpcut.campaign.store import CampaignLocked, campaign_lock

    with campaign_lock(tmp_path):
        with pytest.raises(CampaignLocked):
            with campaign_lock(tmp_path):
                pass


# ------------------------------------------------------------------------------- jobqueue
@pytest.mark.parametrize("kind", ["slurm", "pbs"])
def test_jobqueue_job_script(kind):
    from cfrpcut.campaign.executors import job_script
    from cfrpcut.campaign.spec import JobqueueSpec

    spec = JobqueueSpec(kind=kind, cores=8, memory="16GB", processes=2, walltime="01:30:00",
                        queue="compute", account="proj42",
                        job_script_prologue=["source ~/venvs/cfrpcut/bin/activate"])
    s = job_script(spec)
    lines = s.splitlines()
    if kind == "slurm":
        for d in ("#SBATCH -p compute", "#SBATCH -A proj42", "#SBATCH --cpus-per-task=8",
                  "#SBATCH -t 01:30:00"):
            assert d in lines, (d, s)
    else:
        for d in ("#PBS -q compute", "#PBS -A proj42", "#PBS -l walltime=01:30:00"):
            assert d in lines, (d, s)
        assert any(l.startswith("#PBS -l select=1:ncpus=8") for l in lines), s
    # 2 workers per job, 4 Numba threads each (8 cores / 2), one case per worker at a time
    assert "export NUMBA_NUM_THREADS=4" in lines
    assert lines.index("export NUMBA_NUM_THREADS=4") < lines.index(
        "source ~/venvs/cfrpcut/bin/activate")
    worker = next(l for l in lines if "dask_worker" in l or "dask-worker" in l)
    assert "--resources case=1" in worker and "--nworkers 2" in worker


def test_a_batch_system_that_is_not_there_is_one_line(monkeypatch):
    """Without the submit command on PATH the jobqueue cluster would retry its submission
    forever: refused at once, naming the field and the command."""
    import shutil

    from cfrpcut.campaign.executors import jobqueue_cluster
    from cfrpcut.campaign.spec import JobqueueSpec

    monkeypatch.setattr(shutil, "which", lambda cmd: None)
    spec = JobqueueSpec(kind="slurm", cores=2, memory="4GB", walltime="00:10:00")
    with pytest.raises(RuntimeError, match=r"jobqueue.kind = slurm: its submit command 'sbatch'"):
        jobqueue_cluster(spec)


@pytest.mark.parametrize("address", ["not a url", "tcp://"])
def test_a_bad_scheduler_address_is_one_line(address):
    from cfrpcut.campaign.executors import dask_executor

    with pytest.raises(RuntimeError, match="cannot connect to the Dask scheduler"):
        dask_executor(address, None, 1)


def test_no_scheduler_at_the_address_leaves_no_new_directory(tmp_path):
    camp = load_campaign(write_campaign(tmp_path))
    new, old = tmp_path / "new", tmp_path / "old"
    old.mkdir()
    for d in (new, old):
        with pytest.raises(RuntimeError, match="cannot connect to the Dask scheduler"):
            run_campaign(camp, d, scheduler="not a url", live=False, echo=lambda s: None)
    assert not new.exists() and old.is_dir()


def test_jobqueue_in_the_campaign_file(tmp_path):
    f = write_campaign(tmp_path, extra="""execution:
  dask:
    jobqueue: {kind: slurm, cores: 16, memory: 64GB, processes: 4, jobs: 3}
""")
    camp = load_campaign(f)
    jq = camp.spec.execution.dask.jobqueue
    assert (jq.cores, jq.processes, jq.jobs) == (16, 4, 3)
    with pytest.raises(ConfigError, match="execution.dask.jobqueue.processes"):
        load_campaign(write_campaign(tmp_path, name="bad", extra="""execution:
  dask:
    jobqueue: {kind: pbs, cores: 2, memory: 4GB, processes: 4}
"""))


@pytest.mark.parametrize("bad", ['{"state": "done", "result": 5}',
                                 '{"state": "failed", "error": {"x": 1}}',
                                 '{"state": "done", "alias": ["a"], "result": "a.h5"}'])
def test_a_status_with_fields_of_the_wrong_type_reads_as_pending(tmp_path, bad):
    """A status.json that write_status could not have written (a text field that is not
    text) is as unreadable: the case is pending, to be run again, never a traceback."""
    (tmp_path / "status.json").write_text(bad, encoding="utf-8")
    assert read_status(tmp_path) == {"state": "pending"}


def test_status_files_are_json_with_times(tmp_path):
    camp = load_campaign(write_campaign(tmp_path))
    out = tmp_path / "o"
    run_campaign(camp, out, executor=LocalExecutor(1, 1), live=False, echo=lambda s: None)
    s = json.loads((out / camp.cases[0].dir_name / "status.json").read_text())
    assert s["state"] == "done" and s["hash"] == camp.cases[0].digest
    assert s["run_time_s"] > 0 and s["started"] and s["finished"] and s["host"]
    assert not list(out.rglob("*.tmp"))


def test_editing_the_campaign_runs_only_the_new_cases(tmp_path):
    f = tmp_path / "e.yaml"
    text = f"""version: 1
name: edit
base: {QUICKSTART}
sweep:
  grid:
    workpiece.fibre_orientation_deg: [0]
"""
    f.write_text(text, encoding="utf-8")
    out = tmp_path / "out"
    assert run_campaign(load_campaign(f), out, executor=LocalExecutor(1, 1), live=False,
                        echo=lambda s: None).done == 1
    first = next(out.glob("theta-0-*/theta-0.h5")).stat().st_mtime_ns
    f.write_text(text.replace("[0]", "[0, 90]"), encoding="utf-8")
    res = run_campaign(load_campaign(f), out, executor=LocalExecutor(1, 1), live=False,
                       echo=lambda s: None)
    assert (res.skipped, res.done) == (1, 1)
    assert next(out.glob("theta-0-*/theta-0.h5")).stat().st_mtime_ns == first


def test_cli_scheduler_option_runs_on_dask(tmp_path):
    from distributed import LocalCluster

    from cfrpcut.campaign.store import report_progress

    f = tmp_path / "d.yaml"
    f.write_text(f"""version: 1
name: dask
base: {QUICKSTART}
sweep:
  grid:
    workpiece.fibre_orientation_deg: [0, 90]
""", encoding="utf-8")
    out = tmp_path / "out"
    with LocalCluster(n_workers=1, threads_per_worker=1, processes=False,
                      dashboard_address=None) as cluster:
        r = cli.invoke(app, ["campaign", str(f), "--out", str(out),
                             "--scheduler", cluster.scheduler_address])
    assert r.exit_code == 0, r.output
    assert "Dask scheduler" in r.output and "2 cases: 2 done" in r.output
    # progress reports are taken only while a case runs
    d = next(out.glob("theta-0-*"))
    report_progress(d, 0.5, step=10)
    assert read_status(d)["state"] == "done" and "progress" not in read_status(d)
    from cfrpcut.campaign.store import write_status
    write_status(d, state="running", hash="x")
    report_progress(d, 0.5, step=10)
    assert read_status(d)["progress"] == 0.5 and read_status(d)["step"] == 10


@pytest.mark.parametrize("sig, driver_ignores_sigint, exit_code", [
    (signal.SIGINT, False, 130), (signal.SIGINT, True, 130), (signal.SIGTERM, False, 143)])
def test_ctrl_c_stops_the_campaign_and_the_rerun_completes_it(tmp_path, sig,
                                                             driver_ignores_sigint, exit_code):
    """SIGINT to the campaign's process group (what Ctrl-C sends) while both workers run a
    case and a third waits: exit 130, a resume hint, the two running cases recorded as
    interrupted, the waiting one never started (a worker's pool loop would otherwise pick it
    up after the interrupt), no worker left behind; the rerun completes only the missing.
    driver_ignores_sigint: the driver started as a background job of a non-interactive shell
    (SIGINT ignored, only the workers see it) stops all the same. SIGTERM to the driver alone
    (`kill PID`, a batch system's kill) does the same and exits 143, as `cfrpcut run` does."""
    f = tmp_path / "c.yaml"
    f.write_text(f"""version: 1
name: ctrlc
base: {QUICKSTART}
sweep:
  grid:
    workpiece.fibre_orientation_deg: [0, 90, 120, 150]
""", encoding="utf-8")
    out = tmp_path / "out"
    code = ("import sys, typer; sys.path.insert(0, %r); "
            "import cfrpcut.campaign.run as r; orig = r.run_campaign; "
            "r.run_campaign = lambda *a, **k: orig(*a, **{**k, 'runner': 'test_campaign:slow_at_90'}); "
            "from cfrpcut.campaign.cli import campaign; typer.run(campaign)") % str(Path(__file__).parent)
    proc = subprocess.Popen([sys.executable, "-c", code, str(f), "--out", str(out), "--jobs", "2"],
                            start_new_session=True, stdout=subprocess.PIPE,
                            preexec_fn=(lambda: signal.signal(signal.SIGINT, signal.SIG_IGN))
                            if driver_ignores_sigint else None,
                            stderr=subprocess.STDOUT, text=True,
                            env={**os.environ, **FAST})
    camp = load_campaign(f)
    try:
        deadline = time.time() + 120
        states = lambda: [read_status(out / c.dir_name).get("state") for c in camp.cases]  # noqa: E731
        while states()[:3] != ["done", "running", "running"]:
            assert time.time() < deadline and proc.poll() is None
            time.sleep(0.2)
        pids = [read_status(out / c.dir_name)["pid"] for c in camp.cases[1:3]]
        if sig == signal.SIGINT:
            os.killpg(proc.pid, sig)
        else:
            os.kill(proc.pid, sig)
        output, _ = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    assert proc.returncode == exit_code, output
    assert "interrupted" in output and "Traceback" not in output
    assert f"rerun 'cfrpcut campaign {f} --out {out} --jobs 2'" in output, output
    after = [read_status(out / c.dir_name) for c in camp.cases]
    assert [s["state"] for s in after] == ["done", "failed", "failed", "pending"], after
    assert all("interrupted" in s["error"] for s in after[1:3]), after
    for pid in pids:                       # the workers are gone (reaped by the driver)
        with pytest.raises(ProcessLookupError):
            os.kill(pid, 0)
    res = run_campaign(camp, out, executor=LocalExecutor(1, 1), live=False, echo=lambda s: None)
    assert (res.skipped, res.done) == (1, 3)


def test_runner_progress_is_recorded_in_the_status(tmp_path):
    f = tmp_path / "p.yaml"
    f.write_text(f"""version: 1
name: progress
base: {QUICKSTART}
sweep:
  cases: [{{}}]
""", encoding="utf-8")
    camp = load_campaign(f)
    res = run_campaign(camp, tmp_path / "out", executor=LocalExecutor(1, 1),
                       runner=f"{THIS}:reports_progress", live=False, echo=lambda s: None)
    assert res.ok, read_status(tmp_path / "out" / camp.cases[0].dir_name)
