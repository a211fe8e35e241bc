"""`bubble-explore directions` draws the Figure 3.1 steps and writes a JSON summary."""

import json
import math

from bubble_explore.cli import app
from typer.testing import CliRunner


def test_directions_command(tmp_path):
    out = tmp_path / "fig.png"
    r = CliRunner().invoke(
        app,
        ["directions", "--world", "office", "--pose", "12,0,20", "--pan-step-deg", "1.0",
         "--tilt-step-deg", "2.0", "--out", str(out)],
    )  # fmt: skip
    assert r.exit_code == 0, r.output
    assert out.stat().st_size > 10_000
    summary = json.loads(out.with_suffix(".json").read_text())
    assert len(summary["directions"]) >= 2
    assert summary["pose"][2] == math.radians(20)


def test_directions_command_bad_pose(tmp_path):
    r = CliRunner().invoke(app, ["directions", "--pose", "1,2", "--out", str(tmp_path / "x.png")])
    assert r.exit_code != 0
    assert "--pose" in r.output
