"""`reproduce figure-3.3` / `figure-3.8`: the office explored with the 3D laser and the Hokuyo;
the visit log agrees with the map and the metrics."""

import json

import pytest
from bubble_explore.cli import app
from typer.testing import CliRunner


@pytest.mark.parametrize("figure", ["figure-3.3", "figure-3.8"])
def test_indoor_figures_write_a_consistent_visit_log(tmp_path, figure):
    res = CliRunner().invoke(app, ["reproduce", figure, "--out", str(tmp_path)])
    assert res.exit_code == 0, res.output
    for name in ("paths.png", "graph.png", "visits.md", "metrics.json"):
        assert (tmp_path / name).stat().st_size > 0, name
    m = json.loads((tmp_path / "metrics.json").read_text())
    rows = [r for r in (tmp_path / "visits.md").read_text().splitlines() if r.startswith("| ")]
    rows = [r.strip("| ").split(" | ") for r in rows[1:]]
    assert len(rows) == m["visits"]
    assert rows[0][1:3] == ["1", "start"]
    nodes = {int(r[1]) for r in rows}
    # every place of the map was a base, numbered 1..places in order of first visit
    assert nodes == set(range(1, m["places"] + 1))
    order = list(dict.fromkeys(int(r[1]) for r in rows))
    assert order == sorted(order)
    assert all(r[2] in {"start", "explore", "backtrack", "goto"} for r in rows)
    assert m["places"] >= 5 and m["covered_fraction"] > 0.2
