"""Does the explorer finish? Reachable coverage (bubble_explore.metrics.reachable_coverage: the
ground the Jaguar's footprint reaches from its start, seen from the true sensing poses), places,
moves, failed moves and path length of the single-robot explorer with the shipped defaults
(3D laser, 10 % slip, pose correction), per ``explorer.strategy``, on the office from each start
of its world file, planetary seeds 0-1 and generated worlds.

``--set tuning`` (default) uses generated worlds of the TUNING seeds only (sim.generate
.TUNING_SEEDS); ``--set reported`` the reported seeds and planetary seeds 0-4 (the issue's
targets); ``--set terrain`` the rough and rough_dem worlds of the TUNING seeds and planetary
seeds 5-9 (for tuning on rough ground). ``max_moves`` is capped (``--max-moves``, default 150)
to keep a run cheap; a run that hits the cap is marked ``capped``.

``python -m bench.explore_complete [OUT_DIR] [--set tuning|reported|terrain] [--strategy S ...]
[--only NAME ...] [--max-moves N] [--tag TAG]``; ``--summarize RESULT.json ...`` prints each
result's median and worst coverage per group (office, planetary, generated).
Writes ``explore_complete[_TAG].json`` and ``.md``.
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent


def worlds(which: str = "tuning"):
    """(name, world factory, starts: a list of starts, or None for the world's default)."""
    from bubble_explore import sim
    from bubble_explore.sim import generate

    out = []
    if which == "terrain":  # the tuning seeds of the rough kinds and planetary seeds 5-9
        out += [(f"planetary_{s}", lambda s=s: sim.planetary(seed=s), None) for s in range(5, 10)]
        gen = [(k, s) for k, s in generate.tuning_set() if k.startswith("rough")]
        return out + [(f"{k}_{s}", lambda k=k, s=s: generate.generate(k, s), None) for k, s in gen]
    office = sim.load_world("office")
    out += [(f"office_s{k}", lambda: sim.load_world("office"), [s])
            for k, s in enumerate(office.starts)]  # fmt: skip
    if which == "tuning":
        out += [(f"planetary_{s}", lambda s=s: sim.planetary(seed=s), None) for s in (0, 1)]
        gen = [("rooms", 0), ("rooms", 1), ("maze", 0), ("maze", 1), ("field", 0), ("rough", 0)]
    else:
        out += [(f"planetary_{s}", lambda s=s: sim.planetary(seed=s), None) for s in range(5)]
        gen = generate.benchmark_set()
    out += [(f"{k}_{s}", lambda k=k, s=s: generate.generate(k, s), None) for k, s in gen]
    return out


def run_one(world, start, strategy, max_moves: int, seed: int = 0) -> dict:
    from bubble_explore import metrics
    from bubble_explore.config import ExploreConfig
    from bubble_explore.explorer import explore_single

    cfg = ExploreConfig()
    cfg.explorer.max_moves = max_moves
    if strategy is not None:
        cfg.explorer.strategy = strategy
    if start is None:
        start = world.default_start()
    t0 = time.perf_counter()
    res = explore_single(world, starts=[start], seed=seed, config=cfg)
    wall = time.perf_counter() - t0
    m = res.metrics
    _, frac = metrics.reachable_coverage(world, list(res.paths[0]), cfg, start=start)
    return {
        "start": [float(v) for v in start],
        "reachable_fraction": round(float(frac), 4),
        "places": m["places"],
        "moves": m["moves"],
        "failed_moves": m["failed_moves"],
        "failed_per_move": round(m["failed_moves"] / max(m["moves"], 1), 3),
        "path_length_m": round(m["path_length_m"], 1),
        "capped": m["moves"] >= max_moves,
        "wall_s": round(wall, 1),
    }


def main(out_dir=None, which="tuning", strategies=(None,), only=None, max_moves=150, tag=""):
    out_dir = Path(out_dir) if out_dir else ROOT / "results"
    out_dir.mkdir(parents=True, exist_ok=True)
    rows = []
    for name, make, starts in worlds(which):
        if only and name not in only:
            continue
        for st in strategies:
            for start in starts or [None]:
                r = run_one(make(), start, st, max_moves)
                r.update(world=name, strategy=st or "default")
                rows.append(r)
                print(json.dumps(r), flush=True)
    stem = "explore_complete" + (f"_{tag}" if tag else "")
    (out_dir / f"{stem}.json").write_text(json.dumps(rows, indent=1))
    keys = ["world", "strategy", "reachable_fraction", "places", "moves", "failed_moves",
            "failed_per_move", "path_length_m", "capped"]  # fmt: skip
    md = [f"# Explorer completeness ({which} set, max_moves {max_moves})", "",
          "| " + " | ".join(keys) + " |", "|" + "---|" * len(keys)]  # fmt: skip
    md += ["| " + " | ".join(str(r[k]) for k in keys) + " |" for r in rows]
    (out_dir / f"{stem}.md").write_text("\n".join(md) + "\n")
    return rows


def summary(rows: list) -> dict:
    """Per group (office starts, planetary seeds, generated worlds): median and worst reachable
    coverage, failed moves per move, how many runs hit the move cap."""
    import numpy as np

    groups = {}
    for r in rows:
        w = r["world"]
        g = (
            "office"
            if w.startswith("office")
            else "planetary"
            if w.startswith("planetary")
            else "generated"
        )
        groups.setdefault(g, []).append(r)
    out = {}
    for g, rs in groups.items():
        f = [r["reachable_fraction"] for r in rs]
        out[g] = {
            "n": len(rs),
            "median": round(float(np.median(f)), 4),
            "worst": round(float(np.min(f)), 4),
            "at_least_95": sum(v >= 0.95 for v in f),
            "failed_per_move": round(
                sum(r["failed_moves"] for r in rs) / max(sum(r["moves"] for r in rs), 1), 3
            ),  # fmt: skip
            "capped": sum(bool(r["capped"]) for r in rs),
        }
    return out


def _opt(args, name, many=False):
    if name not in args:
        return None, args
    k = args.index(name)
    if many:
        vals = []
        j = k + 1
        while j < len(args) and not args[j].startswith("--"):
            vals.append(args[j])
            j += 1
        return vals, args[:k] + args[j:]
    return args[k + 1], args[:k] + args[k + 2 :]


if __name__ == "__main__":
    a = sys.argv[1:]
    if a and a[0] == "--summarize":  # --summarize RESULT.json ...: the groups' summary
        for f in a[1:]:
            print(f, json.dumps(summary(json.loads(Path(f).read_text()))))
        sys.exit(0)
    which, a = _opt(a, "--set")
    strat, a = _opt(a, "--strategy", many=True)
    only, a = _opt(a, "--only", many=True)
    mm, a = _opt(a, "--max-moves")
    tag, a = _opt(a, "--tag")
    main(a[0] if a else None, which or "tuning", strat or (None,), only, int(mm or 150), tag or "")
