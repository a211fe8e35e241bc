"""Ground the robot cannot climb decides where a move stops (thesis 2.3 in the loop of 3.2.1), as
the simulator's base judges it (``sim.Robot``: the ground's full gradient under its centre, at
most ``robot.max_slope_deg``): a slope across the heading stops a move as one along it does, the
slope map is levelled by the base's attitude (on a ramp the limit is on the ground's slope, not
on its slope relative to the tilted base), and a move that failed is not tried again into what
stopped it."""

from __future__ import annotations

import math

import numpy as np
import pytest
from bubble_explore.config import ExploreConfig
from bubble_explore.explorer import Explorer
from bubble_explore.explorer.backends.sim import SimBackend
from bubble_explore.explorer.components import default_slope_fn
from bubble_explore.explorer.pipeline import run
from bubble_explore.sim import worlds as W

LIMIT = ExploreConfig().robot.max_slope_deg


def _config(strategy="thesis"):
    """The slope stops alone (the thesis' rules, no pruning, no openings) unless ``strategy``."""
    cfg = ExploreConfig()
    cfg.explorer.strategy = strategy
    cfg.explorer.prune_seen = None
    cfg.explorer.openings = False
    cfg.explorer.pose_correction = "none"
    cfg.explorer.max_moves = 1
    return cfg


def _world(height, name):
    """A 40 m square of ground ``height(x, y)`` on a 0.1 m grid."""
    xs = np.arange(-20.0, 20.0 + 1e-9, 0.1)
    gx, gy = np.meshgrid(xs, xs)
    return W.World(name, W.HeightField(xs, xs, height(gx, gy)), starts=[(0.0, 0.0, 0.0)])


def _first_move(world, cfg=None):
    """The first move of an explorer whose only direction is straight ahead (pan 0), driven by
    the simulator: (action, motion's ok)."""
    cfg = cfg or _config()
    cfg.robot.slip = cfg.robot.encoder_noise = 0.0
    backend = SimBackend(world, (0.0, 0.0, 0.0), cfg)
    ex = Explorer(cfg, (0.0, 0.0, 0.0), directions=lambda obs: [(0.0, 1.0)],
                  slope_fn=default_slope_fn(cfg))  # fmt: skip
    backend.reseed(0, 0, 1)
    ex.start(backend.sense())
    act = ex.decide()
    if act is None or abs(act.heading) > 0.3:
        return act, None
    return act, backend.drive(act.heading, act.distance).ok


def _side_slope(deg, start=3.0):
    """Flat ground, then from x = ``start`` m a plane rising at ``deg`` across the heading (+y):
    straight ahead along y = 0 the ground stays level."""
    t = math.tan(math.radians(deg))
    return _world(lambda x, y: t * y * np.clip((x - start) / 0.3, 0.0, 1.0), f"side_{deg}")


def test_a_side_slope_steeper_than_the_robot_climbs_stops_the_move_before_it():
    act, ok = _first_move(_side_slope(LIMIT + 7.0))
    # the slope along the heading is 0: only the ground's full gradient shows it too steep;
    # on the line ahead it passes the limit between x = 3.0 and 3.3 m
    assert act is None or act.distance < 3.3, "the move drives onto the side slope"
    assert ok is not False, "the move failed (too steep)"


def test_a_side_slope_the_robot_climbs_is_driven_over():
    act, ok = _first_move(_side_slope(LIMIT - 7.0))
    assert act is not None and act.distance > 3.5 and ok


def _ramp_then(deg_ahead, ramp_deg=20.0, at=3.0):
    """A ramp rising at ``ramp_deg`` along +x under the robot that steepens to ``deg_ahead`` from
    x = ``at`` m: from the tilted base the slope ahead is only their difference."""
    t0, t1 = math.tan(math.radians(ramp_deg)), math.tan(math.radians(deg_ahead))
    return _world(lambda x, y: t0 * x + (t1 - t0) * np.maximum(x - at, 0.0), f"ramp_{deg_ahead}")


def test_the_slope_map_is_levelled_by_the_base_attitude():
    cfg = _config()
    backend = SimBackend(_ramp_then(20.0), (0.0, 0.0, 0.0), cfg)
    backend.reseed(0, 0, 1)
    obs = backend.sense()
    assert abs(math.degrees(obs.attitude[1])) > 15.0  # the base stands tilted on the ramp
    sm = default_slope_fn(cfg)(obs)
    # straight up the ramp the ground's own slope, not its slope relative to the base
    assert abs(abs(math.degrees(sm["theta"][0])) - 20.0) < 2.0


@pytest.mark.parametrize("ahead, stops", [(LIMIT + 7.0, True), (LIMIT - 3.0, False)])
def test_a_ramp_steepening_beyond_the_limit_stops_the_move(ahead, stops):
    act, ok = _first_move(_ramp_then(ahead))
    if stops:
        assert act is None or act.distance < 3.0, "the move drives onto ground too steep"
        assert ok is not False
    else:
        assert act is not None and act.distance > 3.5 and ok


def test_a_failed_move_is_not_tried_again_into_what_stopped_it():
    # a low kerb 0.7 m ahead, under the bubble's lowest ray (the ground within about a metre
    # of the base is not seen): the first move bumps it and backs off
    w = W.flat(40.0)
    w.add_obstacles([W.make_box(w.ground, (0.8, 0.0), (0.2, 3.0, 0.08))])
    cfg = _config("complete")
    cfg.explorer.max_moves = 4
    cfg.robot.slip = cfg.robot.encoder_noise = 0.0
    backend = SimBackend(w, (0.0, 0.0, 0.0), cfg)
    # two directions straight on, 6 degrees apart: the second is as blocked as the first
    ex = Explorer(cfg, (0.0, 0.0, 0.0), directions=lambda obs: [(0.0, 1.0), (0.1, 0.9)],
                  slope_fn=default_slope_fn(cfg))  # fmt: skip
    res = run(ex, backend)
    ahead = [e for e in ex.log[1:] if e["kind"] != "start"]
    assert ahead, "no move was made"
    assert res.failed_moves == 1, f"{res.failed_moves} moves failed: the bump was retried"
