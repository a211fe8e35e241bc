"""Single-robot exploration: the bubble explorer against the nearest-frontier baseline, Table 3.1
on the p2at_met-like set, and loop closure with and without the descriptor check.

All runs in one process, same worlds, same robot and sensor, same starts and seeds. Writes
``bench/results/explore_compare.json`` and ``.md``.

- compare: per world, true coverage (simulator visibility), path length, compute per decision
  (bubble: directions + map update + depth-first decision, pose correction timed apart; frontier:
  grid update + frontier search + Dijkstra), map memory (bubble: places' poses, candidates,
  descriptors, edges; frontier: int8 cells of the known bounding box at 0.1 m).
- loop closure: one drifting run (10 % slip, 5 % encoder noise, no pose correction) recorded
  once; its sequence of bases replayed through the node assigner (3.15) with and without the
  descriptor check; a closure is false when the true distance to the matched place exceeds
  tau_p, missed when a new place is made although a known place lies within tau_p (truth).
"""

from __future__ import annotations

import json
import math
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent


def _worlds():
    from bubble_explore import sim

    return [
        # doors 1.5 m (the default 1 m leaves the 0.52 m Jaguar 24 cm a side with 10 % slip)
        ("office", sim.office(door_width=1.5), {"step_m": 4.0}),
        ("webots_outdoor", sim.webots_outdoor(), {"step_m": 10.0}),
        ("planetary", sim.planetary(), {"step_m": 10.0, "max_moves": 250}),
    ]


def run_compare(seed: int = 0) -> list:
    from bubble_explore.cli.explore import compare_one
    from bubble_explore.config import ExploreConfig

    rows = []
    cache = {}  # the baseline does not depend on the variant: run it once per world
    variants = ("thesis", "short", "short_m0.4")
    for (name, world, opts), variant in [(w, v) for w in _worlds() for v in variants]:
        cfg = ExploreConfig()
        cfg.explorer.step_m = opts["step_m"]
        # thesis: depth-first with the thesis' pruning (3.3.4), skip back-tracking, home at the
        # end; short (beyond the thesis): also prune directions whose target would see ground
        # 80 % seen already, back-track to the nearest node with an open direction, and stop
        # when none is left (as the frontier explorer stops) instead of walking home
        # short_m0.4: the same, stopping 0.4 m before obstacles instead of 0.6 m (doors and
        # gaps next to a corridor become reachable)
        if variant.startswith("short"):
            cfg.explorer.prune_seen = 0.8
            cfg.explorer.backtrack = "nearest"
            cfg.explorer.return_home = False
        if variant == "short_m0.4":
            cfg.explorer.margin_m = 0.4
        cfg.explorer.max_moves = opts.get("max_moves", 400)
        cfg.frontier.max_goals = opts.get("max_moves", 400)
        t0 = time.perf_counter()
        r = compare_one(world, tuple(world.starts[0]), cfg, seed, curve_every=2,
                        frontier_cache=cache)  # fmt: skip
        r["world"] = name
        r["variant"] = variant
        r["step_m"] = opts["step_m"]
        r["bubble_path_to_last_new_place_m"] = _path_to_last_new(r["curves"]["bubble"])
        r["wall_s"] = time.perf_counter() - t0
        target = 0.95 * r["frontier"]["true_coverage_m2"]
        r["bubble_path_to_95pct_of_baseline_m"] = _path_to(r["curves"]["bubble"], target)
        rows.append(r)
        print(f"compare {name}: {r['ratios']}", file=sys.stderr)
    return rows


def _path_to_last_new(curve):
    """Path length when the coverage last grew (before the walk home to the mother node)."""
    best, at = -1.0, 0.0
    for length, m2, _ in curve:
        if m2 > best + 1e-9:
            best, at = m2, length
    return at


def _path_to(curve, area):
    for length, m2, _ in curve:
        if m2 >= area:
            return length
    return None


def run_loop_closure(seed: int = 0) -> dict:
    """Record one drifting run, replay its bases through the node assigner both ways."""
    from bubble_explore import sim
    from bubble_explore.config import ExploreConfig
    from bubble_explore.explorer import Explorer, SimBackend, default_directions, run
    from bubble_explore.topomap import TopoMap, bubble_descriptor

    world = sim.webots_outdoor()
    cfg = ExploreConfig()
    cfg.explorer.step_m = 8.0
    cfg.explorer.pose_correction = "none"
    cfg.robot.slip = 0.1
    cfg.robot.encoder_noise = 0.05
    cfg.explorer.max_moves = 120
    start = tuple(world.starts[0])
    be = SimBackend(world, start, cfg, seed)
    seen = []
    sense = be.sense

    def recording_sense():
        obs = sense()
        seen.append(obs)
        return obs

    be.sense = recording_sense
    ex = Explorer(cfg, start, directions=default_directions(cfg))
    run(ex, be, seed=seed)
    m = cfg.map
    tau = cfg.tau_p()
    out = {"tau_p_m": tau, "bases": len(ex.log), "drift_m": _drift(ex.log)}
    variants = [("position_only", False, m.descriptor_threshold)]
    variants += [(f"descriptor_{t:g}", True, t) for t in (0.25, 0.3, m.descriptor_threshold)]
    for key, use, thr in variants:
        tm = TopoMap(tau_p=tau, use_descriptor=use, descriptor_threshold=thr)
        false = missed = correct_close = new_ok = 0
        for entry, obs in zip(ex.log, seen):
            est = np.asarray(entry["estimate"])
            true = np.asarray(entry["true_pose"])
            d = bubble_descriptor(obs.ranges, m.descriptor_rows, m.descriptor_harmonics,
                                  obs.max_range).astype(np.float16)  # fmt: skip
            a = tm.assign(est, d)
            trues = [np.hypot(*(p.true_pose[:2] - true[:2])) for p in tm.places()]
            near_truth = bool(trues) and min(trues) <= tau
            if a.node is None:
                tm.add_place(est, descriptor=d, true_pose=true)
                missed += int(near_truth)
                new_ok += int(not near_truth)
            else:
                dt = np.hypot(*(tm.place(a.node).true_pose[:2] - true[:2]))
                false += int(dt > tau)
                correct_close += int(dt <= tau)
        out[key] = {
            "false_closures": false,
            "missed_closures": missed,
            "correct_closures": correct_close,
            "correct_new_places": new_ok,
            "places": len(tm),
        }
    return out


def _drift(log):
    e = np.array([x["estimate"][:2] for x in log])
    t = np.array([x["true_pose"][:2] for x in log])
    d = np.hypot(*(e - t).T)
    return {"mean": float(d.mean()), "max": float(d.max())}


def run_table_3_1(seed: int = 0, data_dir: Path | None = None) -> list:
    import tempfile

    from bubble_explore.cli.explore import table_3_1

    with tempfile.TemporaryDirectory() as tmp:
        out = Path(data_dir or tmp)
        rows = table_3_1(out, seed, progress=False)
        return rows + table_3_1(out, seed, progress=False, levelled=False)


def _md(res: dict) -> str:
    from bubble_explore.cli.explore import compare_table, table_3_1_markdown

    lines = ["# Single-robot exploration: bubble explorer vs nearest frontier", ""]
    lines.append(
        "Same world, start, robot (Jaguar 0.52 m wide, 10 % slip, 2 % encoder noise, backs off "
        "0.3 m after a bump), sensor (3D laser, 720 x 31, -30..0 deg, 30 m); frontier grid at "
        "0.1 m built at the true poses (perfect localization for the baseline). Map memory: "
        "bubble map packed (TopoMap.pack: float32 poses, candidates and edges as small records, "
        "uint8 log-scale Fourier descriptors; no range images); frontier: int8 cells of the "
        "known bounding box."
    )
    lines.append("")
    lines.append(
        "| world | variant | step m | places | bubble cover | frontier cover | cover ratio | "
        "bubble path m | frontier path m | bubble path to last gain m | bubble path to 95 % of "
        "baseline m | compute x | memory x |"
    )
    lines.append("|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    for r in res["compare"]:
        b, f, q = r["bubble"], r["frontier"], r["ratios"]
        p95 = r["bubble_path_to_95pct_of_baseline_m"]
        lines.append(
            f"| {r['world']} | {r['variant']} | {r['step_m']:g} | {b['places']} | "
            f"{b['covered_fraction']:.3f} | {f['covered_fraction']:.3f} | "
            f"{q['coverage_ratio']:.3f} | {b['path_length_m']:.0f} | {f['path_length_m']:.0f} | "
            f"{r['bubble_path_to_last_new_place_m']:.0f} | "
            f"{'-' if p95 is None else f'{p95:.0f}'} | "
            f"{q['compute_speedup']:.0f} | {q['memory_ratio']:.1f} |"
        )
    lines += ["", "Per-start detail:", "", compare_table(res["compare"])]
    lines += ["## Table 3.1 (p2at_met-like set, nearest scan, 20 m steps)", ""]
    lines.append(table_3_1_markdown(res["table_3_1"]))
    lc = res["loop_closure"]
    lines += ["", "## Loop closure under drift (same recorded run, replayed)", ""]
    lines.append(f"tau_p = {lc['tau_p_m']:g} m, {lc['bases']} bases, odometry drift mean "
                 f"{lc['drift_m']['mean']:.2f} m, max {lc['drift_m']['max']:.2f} m.")  # fmt: skip
    lines.append("")
    lines.append("| node assigner | false closures | missed closures | correct closures | places |")
    lines.append("|---|---|---|---|---|")
    for key in [k for k in lc if k == "position_only" or k.startswith("descriptor_")]:
        v = lc[key]
        lines.append(f"| {key} | {v['false_closures']} | {v['missed_closures']} | "
                     f"{v['correct_closures']} | {v['places']} |")  # fmt: skip
    return "\n".join(lines) + "\n"


def main(out_dir=None) -> dict:
    import warnings

    warnings.simplefilter("ignore", UserWarning)
    out_dir = Path(out_dir) if out_dir is not None else ROOT / "results"
    out_dir.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    res = {
        "compare": run_compare(),
        "table_3_1": run_table_3_1(),
        "loop_closure": run_loop_closure(),
    }
    res["wall_s"] = time.perf_counter() - t0
    for r in res["compare"]:
        r["curves"] = {k: [list(map(float, p)) for p in v] for k, v in r["curves"].items()}
    (out_dir / "explore_compare.json").write_text(json.dumps(res, indent=1, default=_num))
    (out_dir / "explore_compare.md").write_text(_md(res))
    return res


def _num(v):
    if isinstance(v, (np.floating, np.integer)):
        return v.item()
    if isinstance(v, float) and not math.isfinite(v):
        return None
    raise TypeError(f"not JSON: {type(v)}")


if __name__ == "__main__":
    main(sys.argv[1] if len(sys.argv) > 1 else None)
