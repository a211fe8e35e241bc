"""A run killed with SIGKILL mid-exploration resumes from its saved map and ends with the same
map as an uninterrupted run of the same seed."""

import json
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

from _explore_fakes import WallBackend, parallel_directions, ring_world
from bubble_explore.config import ExploreConfig
from bubble_explore.explorer import Explorer, run
from bubble_explore.topomap import TopoMap

HERE = Path(__file__).resolve().parent


def _setup(delay_s=0.0):
    cfg = ExploreConfig()
    cfg.explorer.step_m = 10.0
    cfg.explorer.pose_correction = "none"
    cfg.map.tau_p_m = 4.0
    cfg.map.prune_angle_deg = 10.0
    world = ring_world(outer=24.0, inner=16.0)
    be = WallBackend(world, (0, -10, 0), n_pan=360, slip=0.02, encoder_std=0.01, delay_s=delay_s)
    ex = Explorer(cfg, (0, -10, 0), directions=parallel_directions())
    return ex, be


CHILD = textwrap.dedent(
    """
    import sys
    sys.path.insert(0, {here!r})
    from test_explorer_resume import _setup
    from bubble_explore.explorer import run
    ex, be = _setup(delay_s=0.15)
    run(ex, be, seed=7, out={out!r})
    """
)


def _nodes(out):
    try:
        return len(json.loads((out / "map.json").read_text())["nodes"])
    except (FileNotFoundError, json.JSONDecodeError, KeyError):
        return 0


def test_sigkill_mid_run_then_resume_gives_the_uninterrupted_map(tmp_path):
    ref_ex, ref_be = _setup()
    run(ref_ex, ref_be, seed=7, out=tmp_path / "ref")
    assert ref_ex.done and len(ref_ex.map) >= 6

    out = tmp_path / "killed"
    child = subprocess.Popen([sys.executable, "-c", CHILD.format(here=str(HERE), out=str(out))])
    try:
        deadline = time.time() + 60
        while _nodes(out) < 4 and time.time() < deadline and child.poll() is None:
            time.sleep(0.02)
        assert child.poll() is None, "the child finished before it could be killed"
        os.kill(child.pid, signal.SIGKILL)
        child.wait(timeout=10)
    finally:
        if child.poll() is None:
            child.kill()
    assert child.returncode == -signal.SIGKILL
    saved, extra = TopoMap.load(out)  # the map on disk is whole
    n_saved = len(saved)
    assert 4 <= n_saved < len(ref_ex.map)
    # every saved place is in the final map, unchanged in place
    for p in saved.places():
        q = ref_ex.map.place(p.id)
        assert (p.pose == q.pose).all() and (p.descriptor == q.descriptor).all()

    ex, be = _setup()
    run(ex, be, seed=7, out=out, resume=True)
    assert ex.done
    assert ex.map.same_as(ref_ex.map)  # bit for bit: poses compared exactly
    assert ex.log == ref_ex.log
    final, _ = TopoMap.load(out)
    assert final.same_as(ref_ex.map)


def test_stop_and_resume_in_process_repeats_the_run(tmp_path):
    ref_ex, ref_be = _setup()
    run(ref_ex, ref_be, seed=3)
    for cut in (1, 4):
        out = tmp_path / f"cut{cut}"
        ex, be = _setup()
        run(ex, be, seed=3, out=out, stop_after=cut)
        assert not ex.done
        ex2, be2 = _setup()
        run(ex2, be2, seed=3, out=out, resume=True)
        assert ex2.map.same_as(ref_ex.map) and ex2.log == ref_ex.log


def test_resume_refuses_another_seed_or_config(tmp_path):
    import pytest

    ex, be = _setup()
    run(ex, be, seed=3, out=tmp_path, stop_after=2)
    ex2, be2 = _setup()
    with pytest.raises(ValueError, match="seed"):
        run(ex2, be2, seed=4, out=tmp_path, resume=True)
    ex3, be3 = _setup()
    ex3.config.explorer.step_m = 7.0
    with pytest.raises(ValueError, match="config"):
        run(ex3, be3, seed=3, out=tmp_path, resume=True)
