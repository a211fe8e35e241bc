"""YAML world files: every shipped file loads, obstacles and starts apply, bad files name the
file, the line and the key."""

import math
from pathlib import Path

import numpy as np
import pytest
from bubble_explore import sim

WORLDS = Path(__file__).resolve().parents[2] / "worlds"


@pytest.mark.parametrize("path", sorted(WORLDS.glob("*.yaml")), ids=lambda p: p.stem)
def test_shipped_world_files_load(path):
    w = sim.load_world(path)
    assert w.name == path.stem
    assert w.mesh.n_triangles > 0
    for s in w.starts:
        assert w.is_free(s[0], s[1], radius=0.3)


def test_every_generator_has_a_world_file():
    text = "".join(p.read_text() for p in WORLDS.glob("*.yaml"))
    for name in sim.GENERATORS:
        assert f"generator: {name}\n" in text


def test_file_matches_generator_and_degrees(tmp_path):
    f = tmp_path / "r.yaml"
    f.write_text(
        "generator: ramp\nparams:\n  theta_deg: 8.58\n  start: 0.5\nmax_slope_deg: 20\n"
        "starts:\n  - [1.0, 2.0, 90]\n"
        "obstacles:\n  - {type: wall, start: [-3, -1], end: [-3, 1], height: 2.0}\n"
        "  - {type: box, center: [-5, 5], size: [1, 1, 1]}\n"
    )
    w = sim.load_world(f)
    ref = sim.ramp(math.radians(8.58), 0.5)
    assert np.array_equal(w.ground.z, ref.ground.z)
    assert w.max_slope == pytest.approx(math.radians(20))
    assert w.starts == [(1.0, 2.0, pytest.approx(math.pi / 2))]
    assert [o.kind for o in w.obstacles] == ["wall", "box"]
    assert w.raycast([0, 0, 1], [-1, 0, 0], 10.0)[0] == pytest.approx(3.0 - 0.075, abs=1e-4)
    assert w.name == "r"


@pytest.mark.parametrize(
    "text, message",
    [
        ("generator: nowhere\n", r"w\.yaml:1: generator"),
        ("generator: flat\nparams:\n  size: -1\n", r"w\.yaml:2: params: size must be > 0"),
        (
            "generator: flat\nobstacles:\n  - {type: box, center: [1, 2]}\n",
            r"w\.yaml:3: obstacles\.0\.size: Field required",
        ),
        (
            "generator: flat\nobstacles:\n  - {type: box, center: [1, 2], size: [1, 1, 1], c: 1}\n",
            r"w\.yaml:3: obstacles\.0\.c: unknown key",
        ),
        ("generator: flat\n  bad: [\n", r"w\.yaml:2: not valid YAML"),
        ("generator: ramp\nparams: {theta_deg: 5, wobble: 2}\n", r"w\.yaml:2: params: .*wobble"),
        ("- 1\n", r"w\.yaml:1: a world file must be a mapping"),
        ("generator: flat\ncolour: red\n", r"w\.yaml:2: colour: unknown key"),
        ("generator: flat\nmax_slope_deg: 120\n", r"w\.yaml:2: max_slope_deg"),
    ],
)
def test_bad_world_files_give_clear_errors(tmp_path, text, message):
    f = tmp_path / "w.yaml"
    f.write_text(text)
    with pytest.raises(sim.WorldFileError, match=message):
        sim.load_world(f)
    assert issubclass(sim.WorldFileError, ValueError)


def test_missing_world_file():
    with pytest.raises(ValueError, match="no such world file"):
        sim.load_world("/nonexistent/w.yaml")
