"""Team robots in the office: a robot whose back-track stops on a door's frame (near enough to
its place to be there, yet beside the wall) first moves back onto its place, so it does not
detour round the room along the wall while its teammates wait; the thesis' strategy and a team
of one keep the single robot's explorer."""

import numpy as np
from bubble_explore import team
from bubble_explore.config import ExploreConfig
from bubble_explore.explorer import explore_single, resolve_world
from bubble_explore.metrics import reachable_coverage


def _longest_stay(log, radius=2.0):
    """The most back-track moves in a row that all end within ``radius`` m of where the run
    began (true poses): a robot turning round a spot it cannot leave."""
    best = run = 0
    anchor = None
    for e in log:
        p = np.asarray(e["true_pose"][:2])
        if e["kind"] == "backtrack" and anchor is not None and np.hypot(*(p - anchor)) < radius:
            run += 1
        else:
            run, anchor = 0, p
        best = max(best, run)
    return best


def test_three_robots_in_the_office_finish_sooner_than_one_and_see_as_much():
    cfg = ExploreConfig()
    cfg.explorer.max_moves = 120
    w = resolve_world("office", cfg, 0)
    start = w.default_start()
    one = explore_single(w, starts=[start], seed=0, config=cfg)
    tm = team.explore(w, starts=[start], robots=3, seed=0, config=cfg)
    f1 = reachable_coverage(w, [e["true_pose"] for e in one.runs[0].explorer.log], cfg,
                            start=start)[1]  # fmt: skip
    poses = [e["true_pose"] for r in tm.run.records for e in r.robot.ex.log]
    f3 = reachable_coverage(w, poses, cfg, start=start)[1]
    assert all(r.robot.finished and r.stopped_at is not None for r in tm.run.records)
    # no robot turns round a door for long (before: 27 back-tracks within 2 m, robot 0 in the
    # office south of x = 12.5 m, the others idle meanwhile)
    assert max(_longest_stay(r.robot.ex.log) for r in tm.run.records) <= 4
    assert f3 >= 0.98 * f1
    assert tm.metrics["time_s"] < one.metrics["time_s"]


def test_the_thesis_strategy_and_a_team_of_one_keep_the_single_explorer():
    cfg = ExploreConfig()
    cfg.explorer.max_moves = 2
    w = resolve_world("office", cfg, 0)
    start = w.default_start()
    runs = {
        "team of one": team.explore(w, starts=[start], robots=1, seed=0, config=cfg),
        "thesis": team.explore(
            w, starts=[start], robots=2, seed=0, config=cfg, strategy="thesis"
        ),  # fmt: skip
        "coverage": team.explore(w, starts=[start], robots=2, seed=0, config=cfg),
    }
    got = {k: [r.robot.ex.backtrack.recentring for r in v.run.records] for k, v in runs.items()}
    assert got == {"team of one": [False], "thesis": [False, False], "coverage": [True, True]}
