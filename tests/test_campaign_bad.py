"""Every bad campaign file in tests/data/bad/campaign/ gives one line naming the field (or
the phrase on its first line, ``# expect: a, b``), exit 2, and nothing written (issue 8)."""

from __future__ import annotations

from pathlib import Path

import pytest
import typer
from typer.testing import CliRunner

from cfrpcut.campaign.cli import campaign

BAD = Path(__file__).resolve().parent / "data" / "bad" / "campaign"
FILES = sorted(p for p in BAD.iterdir() if p.is_file())

app = typer.Typer()
app.command("campaign")(campaign)


@app.callback()
def _main() -> None:
    """test app"""


runner = CliRunner()


def expected(path: Path) -> list[str]:
    first = path.read_text(encoding="utf-8").split("\n", 1)[0]
    assert first.startswith("# expect: "), f"{path.name}: first line must be '# expect: ...'"
    return [s.strip() for s in first.removeprefix("# expect: ").split(",")]


def test_at_least_eight_distinct_bad_campaign_files():
    assert len(FILES) >= 8
    assert len({p.read_bytes() for p in FILES}) == len(FILES)


@pytest.mark.parametrize("dry_run", [True, False], ids=["dry-run", "run"])
@pytest.mark.parametrize("path", FILES, ids=lambda p: p.name)
def test_bad_campaign_file(path, dry_run, tmp_path):
    out = tmp_path / "out"
    args = ["campaign", str(path), "--out", str(out)] + (["--dry-run"] if dry_run else [])
    r = runner.invoke(app, args)
    assert r.exit_code == 2, r.output
    lines = r.output.splitlines()
    assert len(lines) == 1, r.output
    assert lines[0].startswith("error: ") and "Traceback" not in r.output
    for want in expected(path):
        assert want in lines[0], (want, lines[0])
    assert not out.exists()  # nothing written
