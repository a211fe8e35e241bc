"""The command line starts, proves the compiled core imports, and lists its commands."""

import subprocess
import sys

from bubble_explore import __version__
from bubble_explore.cli import app
from typer.testing import CliRunner


def test_version_reports_package_version():
    result = CliRunner().invoke(app, ["--version"])
    assert result.exit_code == 0
    assert result.stdout.strip() == f"bubble-explore {__version__}"


def test_module_entry_point_runs():
    out = subprocess.run(
        [sys.executable, "-m", "bubble_explore.cli", "--help"],
        capture_output=True,
        text=True,
        check=True,
    )
    assert "reproduce" in out.stdout


def test_unknown_command_fails():
    result = CliRunner().invoke(app, ["no-such-command"])
    assert result.exit_code != 0


def test_demo_writes_team_figures_and_bubble(tmp_path):
    import json

    result = CliRunner().invoke(app, ["demo", "--out", str(tmp_path)])
    assert result.exit_code == 0, result.output
    for name in ("team/paths.png", "team/coverage.png", "team/metrics.md", "bubble_surface.png"):
        assert (tmp_path / name).stat().st_size > 0, name
    metrics = json.loads((tmp_path / "team" / "metrics.json").read_text())
    assert metrics["robots"] == 3
    assert len(metrics["per_robot"]) == 3
    # the default world is small and open: the team must see most of its traversable ground
    assert metrics["covered_fraction"] > 0.9
    assert metrics["places"] == sum(r["places"] for r in metrics["per_robot"])
