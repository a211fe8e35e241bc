"""The simulator's commands: world show / list, scan, dataset info; bad input exits non-zero."""

import numpy as np
from bubble_explore import datasets
from bubble_explore.cli import app
from typer.testing import CliRunner


def test_world_show_draws_a_named_world_and_a_file(tmp_path):
    runner = CliRunner()
    out = tmp_path / "office.png"
    res = runner.invoke(app, ["world", "show", "office", "--out", str(out)])
    assert res.exit_code == 0, res.output
    assert out.stat().st_size > 10_000
    f = tmp_path / "mine.yaml"
    f.write_text("generator: flat\nobstacles:\n  - {type: box, center: [1, 1], size: [1, 1, 1]}\n")
    res = runner.invoke(app, ["world", "show", str(f), "--out", str(tmp_path / "m.png")])
    assert res.exit_code == 0, res.output
    assert (tmp_path / "m.png").exists()


def test_world_show_bad_world_fails_clearly(tmp_path):
    f = tmp_path / "bad.yaml"
    f.write_text("generator: flat\nwobble: 1\n")
    res = CliRunner().invoke(app, ["world", "show", str(f)])
    assert res.exit_code != 0
    assert "unknown key" in res.output
    res = CliRunner().invoke(app, ["world", "show", "nowhere"])
    assert res.exit_code != 0


def test_world_list_names_every_generator():
    res = CliRunner().invoke(app, ["world", "list"])
    assert res.exit_code == 0
    for name in ("ramp", "incline", "dome", "planetary", "dem", "office", "webots_outdoor"):
        assert name in res.output


def test_scan_draws_a_bubble(tmp_path):
    out = tmp_path / "scan.png"
    res = CliRunner().invoke(
        app, ["scan", "ramp", "--x", "0", "--y", "0", "--pan-step-deg", "2", "--out", str(out)]
    )
    assert res.exit_code == 0, res.output
    assert "55 x 180 bubble" in res.output
    assert out.exists()
    res = CliRunner().invoke(app, ["scan", "flat", "--tilt-min-deg", "10", "--tilt-max-deg", "5"])
    assert res.exit_code != 0


def test_dataset_info(tmp_path):
    rng = np.random.default_rng(0)
    pose = np.eye(4)
    pose[:3, 3] = (1.0, 2.0, 0.5)
    folder = datasets.write_cpet3dm(tmp_path, "tiny", [(rng.normal(size=(7, 3)), pose)])
    res = CliRunner().invoke(app, ["dataset", "info", str(folder)])
    assert res.exit_code == 0, res.output
    assert "tiny: 1 scans" in res.output and "7 points" in res.output
