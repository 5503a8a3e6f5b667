"""Provenance (results/provenance.py): versions, host, times, git revision without git."""

import datetime as dt
import platform
import socket

import numba
import numpy as np

from cfrpcut import __version__
from cfrpcut.results.provenance import collect, git_revision

SHA = "0123456789abcdef0123456789abcdef01234567"


def test_collect_has_versions_host_and_time():
    p = collect(case="c1", steps=10)
    assert p["package"] == "cfrpcut" and p["package_version"] == __version__
    assert p["numpy_version"] == np.__version__ and p["numba_version"] == numba.__version__
    assert p["python_version"] == platform.python_version()
    assert p["host"] == socket.gethostname()
    assert p["case"] == "c1" and p["steps"] == 10
    t = dt.datetime.strptime(p["created_utc"], "%Y-%m-%dT%H:%M:%S.%fZ").replace(tzinfo=dt.timezone.utc)
    assert abs((dt.datetime.now(dt.timezone.utc) - t).total_seconds()) < 60
    assert isinstance(p["git_revision"], str)


def test_git_revision_outside_a_git_tree_is_empty(tmp_path):
    assert git_revision(tmp_path) == ""


def test_git_revision_from_loose_ref_packed_refs_and_detached_head(tmp_path):
    g = tmp_path / "repo" / ".git"
    (g / "refs" / "heads").mkdir(parents=True)
    (g / "HEAD").write_text("ref: refs/heads/main\n")
    (g / "refs" / "heads" / "main").write_text(SHA + "\n")
    sub = tmp_path / "repo" / "pkg" / "deep"
    sub.mkdir(parents=True)
    assert git_revision(sub) == SHA
    (g / "refs" / "heads" / "main").unlink()
    (g / "packed-refs").write_text(f"# pack-refs with: peeled\n{SHA[::-1]} refs/heads/main\n")
    assert git_revision(sub) == SHA[::-1]
    (g / "HEAD").write_text(SHA + "\n")
    assert git_revision(sub) == SHA
    # a worktree: .git is a file pointing at the git dir
    wt = tmp_path / "wt"
    wt.mkdir()
    (wt / ".git").write_text(f"gitdir: {g}\n")
    assert git_revision(wt) == SHA
