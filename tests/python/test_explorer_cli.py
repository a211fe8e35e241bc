"""`bubble-explore explore`, `dump-config`: files written, errors clear, config round trip."""

import json

import yaml
from bubble_explore.cli import app
from bubble_explore.config import ExploreConfig, dump_config, load_config
from bubble_explore.topomap import TopoMap
from typer.testing import CliRunner

runner = CliRunner()


def test_dump_config_round_trips(tmp_path):
    r = runner.invoke(app, ["dump-config"])
    assert r.exit_code == 0, r.output
    cfg = load_config(yaml.safe_load(r.output))
    assert cfg == ExploreConfig()
    c = ExploreConfig()
    c.explorer.step_m = 20.0
    c.map.use_descriptor = False
    p = tmp_path / "c.yaml"
    p.write_text(dump_config(c))
    assert load_config(p) == c


def test_bad_config_names_the_key(tmp_path):
    p = tmp_path / "c.yaml"
    p.write_text("explorer:\n  stepp_m: 3\n")
    try:
        load_config(p)
    except ValueError as err:
        assert "stepp_m" in str(err)
    else:
        raise AssertionError("a misspelt key was accepted")
    p.write_text("explorer: [1, 2\n")
    try:
        load_config(p)
    except ValueError as err:
        assert "YAML" in str(err)
    else:
        raise AssertionError("broken YAML was accepted")


def test_explore_writes_map_metrics_and_figures_and_resumes(tmp_path):
    out = tmp_path / "run"
    args = ["explore", "--world", "office", "--out", str(out), "--max-moves", "4", "--seed", "1"]
    r = runner.invoke(app, args)
    assert r.exit_code == 0, r.output
    m = json.loads((out / "metrics.json").read_text())
    assert m["moves"] <= 4 and m["places"] >= 2 and m["path_length_m"] > 0
    assert 0 < m["covered_fraction"] <= 1
    assert (out / "paths.png").stat().st_size > 0 and (out / "graph.png").stat().st_size > 0
    tmap, extra = TopoMap.load(out / "map")
    assert len(tmap) == m["places"] and extra["explorer"]["moves"] == m["moves"]
    r = runner.invoke(app, args[:-4] + ["--max-moves", "8", "--seed", "1", "--resume"])
    assert r.exit_code == 0, r.output
    m2 = json.loads((out / "metrics.json").read_text())
    assert m2["moves"] > m["moves"]
    tmap2, _ = TopoMap.load(out / "map")
    for p in tmap.places():  # resuming kept every place as it was
        assert (tmap2.place(p.id).pose == p.pose).all()


def test_explore_bad_world_and_bad_start(tmp_path):
    r = runner.invoke(app, ["explore", "--world", "no_such_world", "--out", str(tmp_path)])
    assert r.exit_code != 0 and "unknown world" in r.output
    bad = tmp_path / "w.yaml"
    bad.write_text("this: is: not: a world\n")
    r = runner.invoke(app, ["explore", "--world", str(bad), "--out", str(tmp_path)])
    assert r.exit_code != 0 and "w.yaml:1" in r.output
    r = runner.invoke(app, ["explore", "--world", "office", "--start", "5,3", "--out",
                            str(tmp_path)])  # fmt: skip
    assert r.exit_code != 0 and "inside an obstacle" in r.output
    r = runner.invoke(app, ["explore", "--world", "office", "--start", "500,0", "--out",
                            str(tmp_path)])  # fmt: skip
    assert r.exit_code != 0 and "outside the world" in r.output
    r = runner.invoke(app, ["explore", "--world", "office", "--start", "1,0,x", "--out",
                            str(tmp_path)])  # fmt: skip
    assert r.exit_code != 0 and "x,y" in r.output
