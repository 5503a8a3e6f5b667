"""Where the cases run: a local process pool (default) or Dask distributed.

Both executors run the same picklable worker function, `execute_case(task)`, which never
raises: a case that fails (any exception of the runner, an instability) is written to its
status as `failed` with a one-line error and its traceback goes to its `log.txt`; the other
cases go on.

Threads. Numba threads are fixed per worker so that workers × threads ≤ cores and Numba's
pool is never nested inside a multi-threaded worker (dask/dask#5132). Local workers are
fresh *spawned* interpreters whose `NUMBA_NUM_THREADS` is set before numba is imported;
when numba is already loaded (a Dask worker) `numba.set_num_threads` is used instead.
Dask jobqueue workers advertise one `case` resource each, and every case asks for it, so
a worker process runs one case at a time with cores/processes Numba threads.

This module imports no numba and nothing heavy at import time (spawned workers import it
before their thread count is set).
"""

from __future__ import annotations

import contextlib
import importlib
import os
import shutil
import socket
import sys
import time
import traceback
import uuid
from collections.abc import Callable
from pathlib import Path
from typing import Any

from cfrpcut.campaign.store import LOG, now_iso, read_status, write_status

__all__ = ["execute_case", "LocalExecutor", "DaskExecutor", "available_cores", "plan_threads",
           "jobqueue_cluster", "job_script", "DEFAULT_RUNNER"]

DEFAULT_RUNNER = "cfrpcut.runner:run_case"
Task = dict[str, Any]
OnDone = Callable[[Task, dict[str, Any]], None]


def available_cores() -> int:
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not Linux
        return max(1, os.cpu_count() or 1)


def plan_threads(jobs: int | None, threads: int | None, cores: int | None = None) -> tuple[int, int]:
    """(workers, Numba threads per worker) with workers × threads ≤ cores when not forced."""
    cores = cores or available_cores()
    if jobs is None:
        jobs = max(1, cores // threads) if threads else cores
    jobs = max(1, jobs)
    if threads is None:
        threads = max(1, cores // jobs)
    return jobs, threads


# ------------------------------------------------------------------------------ the worker
def set_threads(threads: int) -> None:
    """Numba's thread count for this process: the environment before numba is imported,
    `numba.set_num_threads` (capped at NUMBA_NUM_THREADS) after."""
    if "numba" not in sys.modules:
        os.environ["NUMBA_NUM_THREADS"] = str(threads)
        return
    import numba

    numba.set_num_threads(max(1, min(threads, numba.config.NUMBA_NUM_THREADS)))


_RUNNING = False  # a local worker is inside execute_case
_LOCAL_WORKER = False  # this process is a worker of LocalExecutor's pool


def _on_sigint(signum, frame) -> None:
    """Ctrl-C in a local worker: interrupt the running case (recorded as failed); an idle
    worker just leaves, without a traceback."""
    if _RUNNING:
        raise KeyboardInterrupt
    os._exit(130)


def _init_local_worker(threads: int) -> None:
    import signal

    global _LOCAL_WORKER
    _LOCAL_WORKER = True
    os.environ["NUMBA_NUM_THREADS"] = str(threads)
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    signal.signal(signal.SIGINT, _on_sigint)


def _resolve(spec: str) -> Callable:
    module, _, name = spec.partition(":")
    return getattr(importlib.import_module(module), name)


def _takes(fn: Callable, name: str) -> bool:
    """Whether the runner accepts keyword `name` (progress, resume: optional runner features)."""
    import inspect

    try:
        return name in inspect.signature(fn).parameters
    except (TypeError, ValueError):
        return False


def _progress_reporter(d: Path, every_s: float = 2.0) -> Callable:
    """A runner's progress(fraction, state) callback that records it in the case's status
    (at most every `every_s` seconds) for the campaign's progress display."""
    from cfrpcut.campaign.store import report_progress

    last = [0.0]

    def cb(fraction, state=None):
        now = time.time()
        if now - last[0] >= every_s:
            last[0] = now
            step = getattr(state, "step", None)
            report_progress(d, fraction, **({"step": int(step)} if step is not None else {}))
    return cb


def _one_line(e: BaseException) -> str:
    msg = " ".join(str(e).split())
    return f"{type(e).__name__}: {msg}" if msg else type(e).__name__


def execute_case(task: Task) -> dict[str, Any]:
    """Run one case in `task['dir']`; write its status and log; return the final status."""
    global _RUNNING
    _RUNNING = True
    try:
        return _execute(task)
    finally:
        _RUNNING = False


def _execute(task: Task) -> dict[str, Any]:
    d = Path(task["dir"])
    set_threads(int(task["threads"]))
    t0 = time.time()
    common = {"hash": task["digest"], "alias": task["alias"], "host": socket.gethostname(),
              "pid": os.getpid(), "threads": int(task["threads"]), "started": now_iso(),
              "started_epoch": t0,
              "attempts": int(task.get("attempt", 1))}
    write_status(d, state="running", **common)
    with open(d / LOG, "a", encoding="utf-8") as log:
        log.write(f"== {common['started']} case {task['alias']} hash {task['digest'][:12]} on "
                  f"{common['host']} pid {common['pid']}, {common['threads']} Numba threads, "
                  f"attempt {common['attempts']}\n")
        log.flush()
        try:
            with contextlib.redirect_stdout(log), contextlib.redirect_stderr(log):
                from cfrpcut.config import load_case_text

                case = load_case_text(task["config_yaml"], source=str(d / "config.yaml"))
                stale = d / f"{case.name}.h5"
                if stale.exists():  # a result of a run that never reached 'done': never mix
                    log.write(f"removing a stale result {stale.name} of an unfinished run\n")
                    stale.unlink()
                fn = _resolve(task.get("runner") or DEFAULT_RUNNER)
                kw = {"progress": _progress_reporter(d)} if _takes(fn, "progress") else {}
                if _takes(fn, "resume") and int(task.get("attempt", 1)) > 1:
                    kw["resume"] = True  # continue from the case's last checkpoint, if any
                result = Path(fn(case, d, **kw)).resolve()
            if result.parent != d.resolve() or not result.is_file():
                raise RuntimeError(f"the runner returned {result}, not a file in {d}")
            status = write_status(d, state="done", result=result.name,
                                  result_bytes=result.stat().st_size, finished=now_iso(),
                                  run_time_s=time.time() - t0, **common)
            log.write(f"== {status['finished']} done in {status['run_time_s']:.3g} s: "
                      f"{result.name}\n")
        except Exception as e:  # noqa: BLE001 - recorded, never stops the others
            log.write(traceback.format_exc())
            status = write_status(d, state="failed", error=_one_line(e), finished=now_iso(),
                                  run_time_s=time.time() - t0, **common)
            log.write(f"== {status['finished']} failed: {status['error']}\n")
        except BaseException as e:  # KeyboardInterrupt, SystemExit: recorded, then re-raised
            write_status(d, state="failed", error=f"interrupted ({type(e).__name__})",
                         finished=now_iso(), run_time_s=time.time() - t0, **common)
            if _LOCAL_WORKER:
                # leave the pool: its worker loop catches BaseException and would start the
                # next queued case (which the next signal interrupts in turn, one per signal)
                log.write(f"== {now_iso()} interrupted: worker {os.getpid()} leaves\n")
                log.close()
                os._exit(130)
            raise
    return status


def _lost(task: Task, why: str) -> dict[str, Any]:
    """Record a case whose worker died under it (crash, out of memory, lost node)."""
    s = read_status(task["dir"])
    return write_status(task["dir"], state="failed", hash=task["digest"], alias=task["alias"],
                        error=why, finished=now_iso(), host=s.get("host"), pid=s.get("pid"),
                        started=s.get("started"), attempts=int(task.get("attempt", 1)))


# -------------------------------------------------------------------------- local processes
class LocalExecutor:
    """`jobs` spawned worker processes, each with `threads` Numba threads."""

    name = "local"

    def __init__(self, jobs: int, threads: int):
        self.jobs, self.threads = jobs, threads

    def describe(self) -> str:
        return f"local pool: {self.jobs} worker(s) × {self.threads} Numba thread(s)"

    def run(self, tasks: list[Task], on_done: OnDone) -> None:
        import multiprocessing
        from concurrent.futures import ProcessPoolExecutor, as_completed
        from concurrent.futures.process import BrokenProcessPool

        todo = {t["digest"]: t for t in tasks}
        ctx = multiprocessing.get_context("spawn")
        while todo:
            pool = ProcessPoolExecutor(max_workers=min(self.jobs, len(todo)), mp_context=ctx,
                                       initializer=_init_local_worker, initargs=(self.threads,))
            try:
                futs = {pool.submit(execute_case, {**t, "threads": self.threads}): t
                        for t in todo.values()}
                broken = False
                for f in as_completed(futs):
                    t = futs[f]
                    try:
                        s = f.result()
                    except BrokenProcessPool:
                        broken = True
                        continue
                    del todo[t["digest"]]
                    on_done(t, s)
            except BaseException:
                # Ctrl-C / SIGTERM of the driver: stop the workers now. A running case
                # checkpoints at the end of its block (≤ 2 s) and its worker exits; one that
                # does not within the grace period is killed.
                _stop_workers(pool)
                _mark_interrupted(todo.values())
                raise
            pool.shutdown(wait=True)
            if broken and any(str(read_status(t["dir"]).get("error", "")).startswith("interrupted")
                              for t in todo.values()):
                # the workers left after an interrupt that the driver did not see (it ignores
                # SIGINT as a background job of a shell, or only the workers were signalled):
                # the campaign stops as on Ctrl-C, the interrupted cases are 'failed'
                _mark_interrupted(todo.values())
                raise KeyboardInterrupt
            if broken:
                # a worker died: the cases it was running are failed, the others run again
                n = len(todo)
                for digest, t in list(todo.items()):
                    if read_status(t["dir"]).get("state") == "running" or n == 1:
                        del todo[digest]
                        on_done(t, _lost(t, "the worker process died while running this case "
                                            "(crash, out of memory or killed)"))
                if len(todo) == n:  # died before any case started: give up on all of them
                    for t in todo.values():
                        on_done(t, _lost(t, "the worker processes could not start"))
                    todo.clear()


def _mark_interrupted(tasks) -> None:
    """Cases still `running` after their workers were stopped are failed: interrupted."""
    for t in tasks:
        if read_status(t["dir"]).get("state") == "running":
            _lost(t, "interrupted (the campaign was stopped while this case ran)")


def _stop_workers(pool, grace_s: float = 15.0) -> None:
    """Terminate the pool's processes (SIGTERM: a running case checkpoints and its worker
    exits), wait up to `grace_s` for them, kill what is left, and drop the pool."""
    procs = list((getattr(pool, "_processes", None) or {}).values())
    for p in procs:
        p.terminate()
    end = time.time() + grace_s
    for p in procs:
        p.join(max(0.0, end - time.time()))
        if p.is_alive():
            p.kill()
            p.join(1.0)
    pool.shutdown(wait=False, cancel_futures=True)


# -------------------------------------------------------------------------------- Dask
class DaskExecutor:
    """Cases as tasks of a `distributed.Client` (a scheduler address, a jobqueue cluster or
    a LocalCluster); results are written by the workers to the campaign directory, which
    must be on a file system shared with them."""

    name = "dask"

    def __init__(self, client, threads: int, resources: dict[str, float] | None = None,
                 cluster=None):
        self.client, self.threads, self.resources, self.cluster = client, threads, resources, cluster

    def describe(self) -> str:
        return f"Dask scheduler {self.client.scheduler.address}: {self.threads} Numba thread(s) per case"

    def run(self, tasks: list[Task], on_done: OnDone) -> None:
        from distributed import as_completed

        run_id = uuid.uuid4().hex[:8]
        futs = {}
        for t in tasks:
            f = self.client.submit(execute_case, {**t, "threads": self.threads}, pure=False,
                                   key=f"cfrpcut-{t['alias'][:40]}-{t['digest'][:12]}-{run_id}",
                                   resources=self.resources)
            futs[f] = t
        for f in as_completed(list(futs)):
            t = futs[f]
            try:
                s = f.result()
            except Exception as e:  # noqa: BLE001 - the worker was lost (KilledWorker, ...)
                s = _lost(t, f"the Dask worker was lost while running this case ({_one_line(e)})")
            on_done(t, s)

    def close(self) -> None:
        self.client.close()
        if self.cluster is not None:
            self.cluster.close()


def jobqueue_cluster(spec, *, scale: bool = True):
    """A dask-jobqueue SLURMCluster / PBSCluster from `execution.dask.jobqueue` of a campaign.

    Each batch job starts `spec.processes` Dask workers; each worker runs one case at a time
    (resource `case=1`) with cores/processes Numba threads (`NUMBA_NUM_THREADS` exported in
    the job script before Python starts).
    """
    try:
        from dask_jobqueue import PBSCluster, SLURMCluster
    except ImportError:
        raise RuntimeError("Dask campaigns need the optional extra: pip install "
                           "'cfrpcut[dask]' (distributed, dask-jobqueue)") from None
    threads = max(1, spec.cores // spec.processes)
    cls = SLURMCluster if spec.kind == "slurm" else PBSCluster
    kw: dict[str, Any] = dict(
        cores=spec.cores, memory=spec.memory, processes=spec.processes, walltime=spec.walltime,
        job_extra_directives=list(spec.job_extra_directives),
        job_script_prologue=[f"export NUMBA_NUM_THREADS={threads}", "export OMP_NUM_THREADS=1",
                             *spec.job_script_prologue],
        worker_extra_args=["--resources", "case=1"],
        job_name="cfrpcut",
    )
    if spec.queue:
        kw["queue"] = spec.queue
    if spec.account:
        kw["account"] = spec.account
    if spec.local_directory:
        kw["local_directory"] = spec.local_directory
    cluster = cls(**kw)
    if scale:
        submit = "sbatch" if spec.kind == "slurm" else "qsub"
        if shutil.which(submit) is None:  # else the cluster retries the submission forever
            cluster.close()
            raise RuntimeError(f"execution.dask.jobqueue.kind = {spec.kind}: its submit command "
                               f"{submit!r} is not on this machine's PATH; run the campaign on a "
                               f"login node of the cluster, or without execution.dask")
        cluster.scale(jobs=spec.jobs)
    return cluster, threads


def job_script(spec) -> str:
    """The batch script one job of the jobqueue cluster would be submitted with (no job is
    submitted: the scheduler starts locally and is closed again)."""
    cluster, _ = jobqueue_cluster(spec, scale=False)
    try:
        return cluster.job_script()
    finally:
        cluster.close()


def dask_executor(scheduler: str | None, dask_spec, threads: int | None) -> DaskExecutor:
    """Connect to `scheduler` (the command line's --scheduler wins) or start the jobqueue
    cluster of the campaign file."""
    try:
        from distributed import Client
    except ImportError:
        raise RuntimeError("Dask campaigns need the optional extra: pip install "
                           "'cfrpcut[dask]' (distributed, dask-jobqueue)") from None
    address = scheduler or (dask_spec.scheduler if dask_spec is not None else None)
    if address:
        try:
            client = Client(address, timeout="20s")
        except (OSError, TimeoutError, ValueError, TypeError) as e:  # ValueError: a bad address
            raise RuntimeError(f"cannot connect to the Dask scheduler {address} ({_one_line(e)})") from None
        return DaskExecutor(client, threads or 1)
    cluster, t = jobqueue_cluster(dask_spec.jobqueue)
    return DaskExecutor(Client(cluster), threads or t, resources={"case": 1}, cluster=cluster)
