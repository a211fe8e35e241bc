"""The pipeline: :func:`run` iterates decide / drive / sense / on_arrival over a backend, saves
the map after every place and resumes from a saved map; :func:`explore_single` builds the
explorer and backend for one robot in a world and returns paths, map and metrics."""

from __future__ import annotations

import copy
import warnings
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from bubble_explore.config import ExploreConfig
from bubble_explore.explorer.backends import make_backend, resolve_world
from bubble_explore.explorer.components import (
    corrector_for,
    default_directions,
    default_slope_fn,
)
from bubble_explore.explorer.core import Explorer
from bubble_explore.explorer.interfaces import Backend, DirectionFinder, PoseCorrector
from bubble_explore.metrics import map_metrics
from bubble_explore.se2 import wrap_angle
from bubble_explore.topomap import TopoMap


@dataclass
class RunResult:
    explorer: Explorer
    path: np.ndarray  # (K, 3) true poses at each base (estimated where no truth)
    estimated_path: np.ndarray
    time_s: float
    path_length_m: float
    failed_moves: int = 0
    scans: int = 0
    scan_times: list = field(default_factory=list)  # mission time (s) as each scan ends
    stats: dict = field(default_factory=dict)


def run(
    explorer: Explorer,
    backend: Backend,
    seed: int = 0,
    out=None,
    resume: bool = False,
    progress: Callable[[Explorer], None] | None = None,
    stop_after: int | None = None,
) -> RunResult:
    """Explore until done (or ``max_moves``), saving the map in ``out`` after every place.

    With ``resume`` and a map in ``out``, carry on from it. ``stop_after`` ends the run after
    that many moves of this call (for tests of interruption)."""
    from pathlib import Path

    from bubble_explore.topomap import MAP_JSON, check_saved_run

    out = Path(out) if out is not None else None
    extra = {"time_s": 0.0, "path_length_m": 0.0, "failed_moves": 0, "seed": seed}
    scan_time = float(explorer.config.robot.scan_time_s)  # the one time model: see config
    times: list = []  # of this call (a resumed run: from the resume on)
    cfg_doc = explorer.config.model_dump(mode="json")
    if resume and out is not None and (out / MAP_JSON).is_file():
        tmap, saved = TopoMap.load(out)  # a partial, corrupt or absurd map: MapFileError
        check_saved_run(saved, tmap, out)
        run_doc = saved.get("run", {})
        if run_doc.get("seed", seed) != seed:
            raise ValueError(f"resume: {out} was run with seed {run_doc['seed']}, not {seed}")
        old = copy.deepcopy(run_doc.get("config", cfg_doc))  # deep: cfg_doc is saved below
        new = copy.deepcopy(cfg_doc)
        for d in (old, new):  # the move limit may grow on resume; nothing else may change
            d.get("explorer", {}).pop("max_moves", None)
        if old != new:
            raise ValueError(f"resume: {out} was run with another config (see its map.json)")
        explorer.load_state(saved["explorer"], tmap)
        backend.set_state(saved["backend"])
        extra.update(saved["run"])
        extra["config"] = cfg_doc
        backend.reseed(seed, explorer.moves, 1)
        explorer._last_obs = backend.sense()  # the same bubble as before the interruption
        explorer._slope(explorer._last_obs)  # and the same slope stops
        explorer._apply_bumps(explorer._last_obs)  # and the failed moves' stops
    else:
        extra["config"] = cfg_doc
        backend.reseed(seed, 0, 1)
        explorer.start(backend.sense())
        extra["time_s"] += scan_time  # the start's bubble: one scan, as every place after it
        extra["scans"] = 1
        times.append(extra["time_s"])
        _save(explorer, backend, out, extra)
    limit = explorer.config.explorer.max_moves
    n = 0
    while explorer.moves < limit and (stop_after is None or n < stop_after):
        act = explorer.decide()
        if act is None:
            break
        backend.reseed(seed, explorer.moves + 1, 0)
        motion = backend.drive(wrap_angle(act.heading - explorer.pose[2]), act.distance)
        backend.reseed(seed, explorer.moves + 1, 1)
        obs = backend.sense()
        explorer.on_arrival(obs, motion)
        extra["time_s"] += float(motion.time_s) + scan_time
        extra["scans"] = extra.get("scans", 1) + 1
        times.append(extra["time_s"])
        extra["path_length_m"] += float(motion.odometry[1])
        extra["failed_moves"] += int(not motion.ok)
        _save(explorer, backend, out, extra)
        n += 1
        if progress is not None:
            progress(explorer)
    est = np.array([e["pose"] for e in explorer.log])
    tru = np.array(
        [e["true_pose"] if e["true_pose"] is not None else e["pose"] for e in explorer.log]
    )
    return RunResult(
        explorer,
        tru,
        est,
        extra["time_s"],
        extra["path_length_m"],
        extra["failed_moves"],
        int(extra.get("scans", 0)),
        times,
    )


def _save(explorer, backend, out, extra):
    if out is None:
        return
    explorer.map.save(
        out, extra={"explorer": explorer.state(), "backend": backend.get_state(), "run": extra}
    )


@dataclass
class ExploreResult:
    """What ``explore`` returns: per robot the true path (K, 3) and the estimated one, the
    topological map (``graph``: the TopoMap of robot 0, ``maps``: all), and the metrics."""

    paths: list
    estimated_paths: list
    graph: TopoMap
    maps: list
    metrics: dict
    runs: list = field(default_factory=list)


def check_start(world, start) -> np.ndarray:
    """A start pose (x, y[, alpha]) as an array; ValueError when it lies outside the world or
    inside an obstacle."""
    try:
        s = np.asarray(start, dtype=np.float64).reshape(-1)
    except (TypeError, ValueError):
        raise TypeError(f"starts: expected (x, y[, alpha]) numbers, got {start!r}") from None
    if s.size not in (2, 3) or not np.all(np.isfinite(s)):
        raise ValueError(f"starts: expected finite (x, y[, alpha]), got {start!r}")
    if s.size == 2:
        s = np.append(s, 0.0)
    b = getattr(world, "bounds", None)
    if b is not None:
        xmin, xmax, ymin, ymax = (float(v) for v in b)
        if not (xmin <= s[0] <= xmax and ymin <= s[1] <= ymax):
            raise ValueError(
                f"starts: ({s[0]:g}, {s[1]:g}) is outside the world "
                f"(x in [{xmin:g}, {xmax:g}], y in [{ymin:g}, {ymax:g}])"
            )
    free = getattr(world, "is_free", None)
    if free is not None and not free(float(s[0]), float(s[1])):
        raise ValueError(f"starts: ({s[0]:g}, {s[1]:g}) is inside an obstacle or not traversable")
    return s


def world_start(world) -> tuple:
    """The world's own valid start (``World.default_start``: free for the footprint), or the
    origin for a world without one (a nearest-scan data set)."""
    if hasattr(world, "default_start"):
        return tuple(world.default_start())
    return (0.0, 0.0, 0.0)


def explore_single(
    world,
    starts=None,
    seed: int = 0,
    config: ExploreConfig | None = None,
    out=None,
    resume: bool = False,
    progress=None,
    backend_factory=None,
    directions: DirectionFinder | None = None,
    corrector: PoseCorrector | None = "default",
) -> ExploreResult:
    """Explore ``world`` (a name, a world file, a world object or a nearest-scan dataset) from
    ``starts`` and return paths, the topological map and metrics. Without ``starts`` the robot
    starts at the world's ``default_start()`` (free for its footprint).

    ``backend_factory(world, start, config, seed)`` builds the robot-in-world; by default it is
    chosen from ``config.sensor.mode`` (laser3d, dataset, hokuyo). One robot, from the first
    start: ``bubble_explore.explore(world, robots=N)`` (``bubble_explore.api``) hands teams over
    to ``bubble_explore.team``."""
    from pathlib import Path

    config = config or ExploreConfig()
    if backend_factory is None:
        world = resolve_world(world, config, seed)
        backend_factory = make_backend
    if starts is None:
        starts = [world_start(world)]
    if isinstance(starts, np.ndarray):
        starts = starts.tolist()
    starts = list(starts)
    if len(starts) < 1:
        raise ValueError("starts: need one start pose per robot")
    if np.ndim(starts[0]) == 0:  # a single (x, y, a)
        starts = [starts]
    start = check_start(world, starts[0])
    backend = backend_factory(world, start, config, seed)
    if directions is None:
        directions = default_directions(config)
    if corrector == "default":  # bubble_explore.pose not built: odometry only, said so
        corrector = corrector_for(config, lambda err: warnings.warn(
            "bubble_explore.pose is unavailable: no pose correction", stacklevel=3))  # fmt: skip
    slope_fn = default_slope_fn(config) if config.explorer.strategy == "complete" else None
    ex = Explorer(
        config, start, directions=directions, corrector=corrector, slope_fn=slope_fn,
        reach_limit=getattr(backend, "reach_limit", None), bounds=getattr(world, "bounds", None),
    )  # fmt: skip
    res = run(ex, backend, seed=seed, out=Path(out) if out else None, resume=resume,
              progress=progress)  # fmt: skip
    metrics = map_metrics([res], world, config)
    return ExploreResult([res.path], [res.estimated_path], ex.map, [ex.map], metrics, [res])
