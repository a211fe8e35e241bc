"""The complete strategy ends only when nothing reachable is left unseen: small walled worlds
whose answer is known (a room behind a door seen at an angle, a dead-end corridor, a loop, an
alcove behind a pillar, a room reached only through a room seen through its door), each
explored with the shipped defaults (3D laser, slip, pose correction) and judged by the
reachable ground the true poses saw (``metrics.reachable_ground`` and the simulator's line of
sight); and a direction onto a slope steeper than the robot climbs is not taken (the bubble's
slope map, thesis 2.3, in the loop of 3.2.1)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from bubble_explore import metrics
from bubble_explore.config import ExploreConfig
from bubble_explore.explorer import Explorer, Observation, explore_single
from bubble_explore.explorer.components import default_slope_fn
from bubble_explore.sim import worlds as W
from bubble_explore.sim.generate import flat_floor, wall_with_doors
from shapely.geometry import box


def _walled(name, sx, sy, inner, start, region=None):
    """A flat sx x sy floor with outer walls and ``inner`` walls ((p, q, doors) each)."""
    g = flat_floor(0, sx, 0, sy)
    walls = []
    for p, q, doors in [((0, 0), (sx, 0), []), ((sx, 0), (sx, sy), []),
                        ((sx, sy), (0, sy), []), ((0, sy), (0, 0), [])] + inner:  # fmt: skip
        wall_with_doors(g, p, q, doors, walls)
    return g, walls, W.World(name, g, walls, region=region or box(0, 0, sx, sy), starts=[start])


def room_behind_oblique_door():
    """A 14 m x 2.4 m corridor (start at its west end) and a 5 m x 5 m room south of its east
    end through a 1.0 m door: from the start the door is seen at a grazing angle."""
    _, _, w = _walled(
        "oblique_door",
        14.0,
        7.4,
        [((0, 5.0), (14.0, 5.0), [(11.5, 1.0)]), ((9.0, 0), (9.0, 5.0), [])],
        (1.0, 6.2, 0.0),
    )
    return w, box(9.1, 0.1, 13.9, 4.9)


def dead_end_corridor():
    """A 6 m x 6 m room and a 1.6 m wide corridor, 9 m long, leaving it east and ending blind."""
    g, walls, _ = _walled(
        "dead_end",
        15.0,
        6.0,
        [
            ((6.0, 0), (6.0, 6.0), [(3.0, 1.6)]),
            ((6.0, 2.2), (15.0, 2.2), []),
            ((6.0, 3.8), (15.0, 3.8), []),
        ],
        (1.5, 1.5, 0.0),
    )
    region = box(0, 0, 6, 6).union(box(6, 2.2, 15, 3.8))
    return W.World("dead_end", g, walls, region=region, starts=[(1.5, 1.5, 0.0)]), box(
        10.0, 2.3, 14.9, 3.7
    )


def loop():
    """A 2.5 m wide corridor round a 7 m x 7 m block (a loop); start in the south-west corner."""
    g, walls, _ = _walled("loop", 12.0, 12.0, [], (1.2, 1.2, 0.0))
    walls.append(W.make_box(g, (6.0, 6.0), (7.0, 7.0, 2.5)))
    return W.World("loop", g, walls, region=box(0, 0, 12, 12), starts=[(1.2, 1.2, 0.0)]), box(
        9.6, 9.6, 11.9, 11.9
    )


def alcove_behind_pillar():
    """An 8 m x 8 m room with a 2.4 m x 2.4 m alcove off its north wall, a 1.2 m square pillar
    in front of the alcove's mouth; start in the south-west corner (the alcove's back is hidden
    from there)."""
    g, walls, _ = _walled(
        "alcove",
        8.0,
        10.4,
        [
            ((0, 8.0), (8.0, 8.0), [(5.8, 2.4)]),
            ((4.5, 8.0), (4.5, 10.4), []),
            ((7.1, 8.0), (7.1, 10.4), []),
        ],
        (1.0, 1.0, 0.0),
    )
    walls.append(W.make_box(g, (5.8, 6.6), (1.2, 1.2, 2.5)))
    region = box(0, 0, 8, 8).union(box(4.5, 8, 7.1, 10.4))
    return W.World("alcove", g, walls, region=region, starts=[(1.0, 1.0, 0.0)]), box(
        4.7, 8.6, 6.9, 10.3
    )


def room_beyond_a_room_seen_through_its_door():
    """A 12 m x 2.5 m corridor (start at its west end) north of two 7.5 m deep rooms: the west
    room opens onto it through a 1.0 m door 5.5 m along, the east room only onto the west room,
    through a 1.0 m door at the south end of their shared wall. From the corridor the west room
    is seen through its door (little of it unseen) and the east room's door not at all: the
    explorer must cross the first door, seen obliquely, to find the second room."""
    _, _, w = _walled(
        "door_chain",
        12.0,
        10.0,
        [((0, 7.5), (12.0, 7.5), [(5.5, 1.0)]), ((6.5, 0), (6.5, 7.5), [(1.2, 1.0)])],
        (1.0, 8.75, 0.0),
    )
    return w, box(6.6, 0.1, 11.9, 7.4)


def _explore(world, strategy="complete", max_moves=80):
    cfg = ExploreConfig()
    cfg.explorer.max_moves = max_moves
    cfg.explorer.strategy = strategy
    start = world.starts[0]
    res = explore_single(world, starts=[start], seed=1, config=cfg)
    poses = list(res.paths[0])
    rg = metrics.reachable_ground(world, start)
    seen = metrics.seen_record(world, poses, cfg)
    return res, rg, seen


def _region_seen(world, rg, seen, region, resolution=0.5):
    """Fraction of the reachable ``resolution`` cells whose centres lie in ``region`` that
    were seen."""
    from shapely import contains_xy

    cells = rg.on_grid(resolution)
    gx, gy = np.meshgrid(*world.cell_centers(resolution))  # (ny, nx), as the record
    inside = contains_xy(region, gx, gy) & cells
    assert inside.sum() >= 4, "region too small for the test"
    return float((seen & inside).sum() / inside.sum())


@pytest.mark.parametrize(
    "make",
    [
        room_behind_oblique_door,
        dead_end_corridor,
        loop,
        alcove_behind_pillar,
        room_beyond_a_room_seen_through_its_door,
    ],
)
def test_complete_explorer_sees_everything_reachable(make):
    world, region = make()
    res, rg, seen = _explore(world)
    assert res.metrics["moves"] < 80, "ran into the move limit instead of finishing"
    frac = rg.fraction(seen, 0.5)
    part = _region_seen(world, rg, seen, region)
    assert part >= 0.95, f"{world.name}: the hidden region is {part:.0%} seen"
    assert frac >= 0.95, f"{world.name}: {frac:.1%} of the reachable ground seen"


def test_strategy_is_validated():
    cfg = ExploreConfig()
    with pytest.raises(ValueError):
        cfg.explorer.strategy = "greedy"
    assert ExploreConfig().explorer.strategy == "thesis"  # the default, for now


# ---- the slope map in the loop (3.2.1) ----


def _ramp_obs(theta_deg: float, lambda1: float = 2.0):
    """A bubble (720 x 31, -30..0 deg) 0.6 m above flat ground that rises at ``theta_deg``
    beyond ``lambda1`` m straight ahead (pan 0), by exact ray casting."""
    from bubble_explore import terrain
    from bubble_explore.bubble import BubbleGrid

    grid = BubbleGrid(720, math.radians(-30.0), 0.0, 31)
    r = terrain.two_plane_world_ranges(grid, math.radians(theta_deg), lambda1, 0.6, max_range=30)
    pans = np.arange(720) * 2 * math.pi / 720
    return Observation(r, pans, np.radians(np.linspace(-30.0, 0.0, 31)), max_range=30.0)


def _first_move(theta_deg: float, lambda1: float):
    cfg = ExploreConfig()
    cfg.explorer.openings = False
    cfg.explorer.pose_correction = "none"
    cfg.explorer.strategy = "thesis"  # the slope stops alone, no pruning
    cfg.explorer.prune_seen = None
    ex = Explorer(cfg, directions=lambda obs: [(0.0, 1.0)], slope_fn=default_slope_fn(cfg))
    ex.start(_ramp_obs(theta_deg, lambda1))
    return ex, ex.decide()


@pytest.mark.parametrize("lambda1", [2.0, 4.0])
def test_direction_onto_too_steep_slope_is_not_taken(lambda1):
    limit = ExploreConfig().robot.max_slope_deg
    margin = ExploreConfig().explorer.margin_m
    ex, act = _first_move(limit + 8.0, lambda1)
    # the stored slope map (72 pans) sees the slope ahead: steeper than the limit from lambda1
    sl = ex.map.place(0).slope
    assert len(sl["theta"]) == ExploreConfig().map.slope_pans
    assert float(sl["theta"][0]) > math.radians(limit)
    assert abs(float(sl["lambda1"][0]) - lambda1) < 0.2
    # nothing drives onto the slope: a move up it stops before its start, and one that would
    # be too short for a move is refused
    up = [a for a in [act] if a is not None and abs(a.heading) < 0.5]
    assert all(a.distance < lambda1 for a in up)
    if lambda1 - margin < max(ExploreConfig().explorer.min_step_m, 1.05 * ex.map.tau_p):
        assert not up and ex.map.place(0).candidates[0].status.value == "failed"
    else:
        assert up, "the flat ground before the slope is explored"


def test_direction_up_a_climbable_slope_is_taken():
    limit = ExploreConfig().robot.max_slope_deg
    _, act = _first_move(limit - 10.0, 2.0)
    assert act is not None and abs(act.heading) < 1e-6 and act.distance > 2.0


# ---- a gap direction clears the occluder's edge (a door jamb with a corridor beyond) ----


def test_gap_directions_clear_the_occluders_edges_by_half_the_robots_width():
    cfg = ExploreConfig()
    cfg.explorer.strategy = "complete"
    ex = Explorer(cfg)
    # a ring round the origin (1 deg pans): a wall 1.5 m away, but 8 m through a gap from
    # bearing 1 to 40 deg; its edges (the jambs) at 0 and 41 deg, 1.5 m away
    ang = np.radians(np.arange(0.0, 360.0, 1.0))
    r = np.where((ang > 1e-9) & (ang <= np.radians(40.0)), 8.0, 1.5)
    fp = np.column_stack([r * np.cos(ang), r * np.sin(ang)])
    p = ex.map.place(ex.map.add_place(np.zeros(3)))
    assert ex._add_gaps(p, fp, 0) == 2  # one direction past each edge
    need = 0.5 * cfg.robot.width_m + cfg.explorer.opening_clearance_m
    for edge, c in zip((0.0, 41.0), sorted(p.candidates, key=lambda c: c.heading)):
        # the robot's body on that heading passes the edge with the clearance an opening
        # asks for on each side (on the ray just past the edge it would hit it)
        assert 0.0 < c.heading < math.radians(40.0)
        assert 1.5 * abs(math.sin(c.heading - math.radians(edge))) >= need - 1e-9
