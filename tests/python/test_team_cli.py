"""`bubble-explore team` runs a team, writes its metrics and figures, and rejects bad input."""

import json

from bubble_explore.cli import app
from typer.testing import CliRunner


def test_team_command_writes_metrics_and_figures(tmp_path):
    res = CliRunner().invoke(
        app, ["team", "--world", "webots_outdoor", "--seed", "1", "--loss", "0.3", "--out",
              str(tmp_path)],
    )  # fmt: skip
    assert res.exit_code == 0, res.output
    m = json.loads((tmp_path / "metrics.json").read_text())
    assert m["robots"] == 3 and m["messages_lost"] > 0
    assert 0.5 < m["covered_fraction"] <= 1.0
    assert (tmp_path / "paths.png").stat().st_size > 0
    assert (tmp_path / "coverage.png").stat().st_size > 0


def test_team_command_rejects_a_start_inside_an_obstacle(tmp_path):
    res = CliRunner().invoke(
        app, ["team", "--world", "webots_outdoor", "--start", "-8,8", "--out", str(tmp_path)]
    )
    assert res.exit_code == 2
    assert "not free ground" in res.output
