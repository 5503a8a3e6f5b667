"""Every bad case file in tests/data/bad/ gives one line naming the field(s), exit 2, nothing
written (issue 2 item 6, issue 8). The expected field paths are on each file's first line:
``# expect: a.b, c.d``."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest
from typer.testing import CliRunner

from cfrpcut.cli import app

BAD = Path(__file__).resolve().parent / "data" / "bad"
FILES = sorted(p for p in BAD.iterdir() if p.is_file())
runner = CliRunner()


def expected(path: Path) -> list[str]:
    first = path.read_bytes().split(b"\n", 1)[0].decode("utf-8")
    assert first.startswith("# expect: "), f"{path.name}: first line must be '# expect: ...'"
    return [s.strip() for s in first.removeprefix("# expect: ").split(",")]


def test_there_are_at_least_30_distinct_bad_files():
    assert len(FILES) >= 30
    assert len({p.read_bytes() for p in FILES}) == len(FILES)


@pytest.mark.parametrize("path", FILES, ids=lambda p: p.name)
def test_validate_bad_file(path):
    r = runner.invoke(app, ["validate", str(path)])
    assert r.exit_code == 2, r.output
    lines = r.output.splitlines()
    assert len(lines) == 1, r.output
    assert lines[0].startswith("error: ")
    assert "Traceback" not in r.output
    for field in expected(path):
        assert field in lines[0], f"{field!r} not named in {lines[0]!r}"


@pytest.mark.parametrize("path", FILES, ids=lambda p: p.name)
def test_run_bad_file_writes_nothing(path, tmp_path):
    out = tmp_path / "out"
    r = runner.invoke(app, ["run", str(path), "--out", str(out)])
    assert r.exit_code == 2
    assert len(r.output.splitlines()) == 1
    assert not out.exists()


@pytest.mark.parametrize("name", ["yaml_syntax_error.yaml", "wedge_too_small.yaml",
                                  "unknown_method_kind.yaml", "not_utf8.yaml"])
def test_real_process(name, tmp_path):
    """A real subprocess: stderr is one line, stdout empty, exit 2, no traceback."""
    path = BAD / name
    r = subprocess.run([sys.executable, "-m", "cfrpcut.cli", "run", str(path), "--out",
                        str(tmp_path / "o")], capture_output=True, text=True, timeout=120,
                       env={**os.environ, "NUMBA_NUM_THREADS": "1"})
    assert r.returncode == 2
    assert r.stdout == ""
    assert len(r.stderr.splitlines()) == 1 and r.stderr.startswith("error: ")
    assert all(f in r.stderr for f in expected(path))
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("args, field", [
    (["--set", "tool.rake_deg=95"], "tool.rake_deg"),
    (["--set", "tool.rake=1"], "tool.rake"),
    (["--set", "method.seed_um=0.5"], "method.seed_um"),
    (["--set", "method.kind=bem"], "method.kind"),
    (["--set", "cut.depth_um"], "cut.depth_um"),
    (["--set", "cut.depth_um=[1"], "cut.depth_um"),
    (["--set", "workpiece.fibre_volume_fraction=0.9"], "workpiece.fibre_volume_fraction"),
])
def test_bad_overrides(args, field, tmp_path):
    good = Path(__file__).resolve().parents[1] / "configs" / "quickstart.yaml"
    for cmd in ("validate", "run"):
        extra = ["--out", str(tmp_path / "o")] if cmd == "run" else []
        r = runner.invoke(app, [cmd, str(good), *args, *extra])
        assert r.exit_code == 2, r.output
        assert len(r.output.splitlines()) == 1 and field in r.output
    assert not (tmp_path / "o").exists()


def test_missing_file_and_directory(tmp_path):
    r = runner.invoke(app, ["validate", str(tmp_path / "nope.yaml")])
    assert r.exit_code == 2 and r.output == f"error: {tmp_path / 'nope.yaml'}: no such file\n"
    r = runner.invoke(app, ["validate", str(tmp_path)])
    assert r.exit_code == 2 and "is a directory" in r.output and len(r.output.splitlines()) == 1


def test_a_fifo_is_refused_not_waited_on(tmp_path):
    # reading a FIFO blocks until a writer comes (forever); /dev/zero never ends
    import os

    fifo = tmp_path / "case.yaml"
    os.mkfifo(fifo)
    for f in (fifo, "/dev/zero"):
        r = runner.invoke(app, ["validate", str(f)])
        assert r.exit_code == 2 and r.output == f"error: {f}: not a regular file\n"
