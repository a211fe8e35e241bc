"""Recorded ROS runs: :func:`replay` (a bag's bubbles and measured motions fed to a fresh
:class:`~bubble_explore.explorer.Explorer`, which must take the recorded decision at every move)
and :func:`follow` (the pure-Python run of the same world that executes its moves as the robot
did). The bag is read by ``bubble_explore.hardware.replay``."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from bubble_explore.explorer.backends.sim import SimBackend
from bubble_explore.explorer.backends.turnscan import bubble_turn, observation_from_scans
from bubble_explore.explorer.components import corrector_for, default_directions
from bubble_explore.explorer.core import Explorer
from bubble_explore.explorer.interfaces import Motion, Observation
from bubble_explore.explorer.pipeline import run
from bubble_explore.hardware.replay import Recording, read_bag, ros_scan, scan_poses
from bubble_explore.se2 import wrap_angle


@dataclass
class ReplayResult:
    namespace: str
    decisions: int
    matched: int
    mismatches: list
    nodes: int
    edges: int

    @property
    def ok(self) -> bool:
        return self.decisions > 0 and self.matched == self.decisions

    def to_dict(self) -> dict:
        return {
            "namespace": self.namespace,
            "decisions": self.decisions,
            "matched": self.matched,
            "mismatches": self.mismatches,
            "nodes": self.nodes,
            "edges": self.edges,
            "ok": self.ok,
        }


def _observation(ranges: np.ndarray, config):
    n_tilt, n_pan = ranges.shape
    pans = np.arange(n_pan) * (2.0 * math.pi / n_pan)
    if n_tilt == 1:
        tilts = np.zeros(1)
        max_range = 5.6
    else:
        s = config.sensor
        tilts = np.linspace(math.radians(s.tilt_min_deg), math.radians(s.tilt_max_deg), n_tilt)
        max_range = s.max_range_m
    return Observation(
        ranges, pans, tilts, max_range=max_range, sensor_height=config.robot.sensor_height_m
    )


def replay(rec: Recording, config=None, start_pose=None, tol: float = 1e-6) -> ReplayResult:
    """Re-run the explorer on a recording; count the decisions it takes again."""
    from bubble_explore.config import ExploreConfig

    if config is None:
        if rec.config is None:
            raise ValueError("config: the bag has no <ns>/explorer/config; pass the config used")
        config = ExploreConfig.model_validate(rec.config["explore"])
    if start_pose is None:
        start_pose = tuple(rec.config["start_pose"]) if rec.config else (0.0, 0.0, 0.0)
    if not rec.bubbles:
        raise ValueError("recording has no bubbles")
    ex = Explorer(
        config, start_pose, directions=default_directions(config), corrector=corrector_for(config)
    )
    ex.start(_observation(rec.bubbles[0], config))
    matched, mismatches = 0, []
    for k, d in enumerate(rec.decisions):
        if k + 1 >= len(rec.bubbles):
            break
        act = ex.decide()
        same = (
            act is not None
            and act.kind == d["kind"]
            and act.from_node == d["from"]
            and abs(math.remainder(act.heading - d["heading"], 2 * math.pi)) < tol
            and abs(act.distance - d["distance"]) < tol
        )
        if same:
            matched += 1
        else:
            mismatches.append(
                {
                    "move": d.get("move"),
                    "recorded": d,
                    "replayed": None if act is None else act.__dict__,
                }
            )
            if act is None:
                break
        ex.on_arrival(
            _observation(rec.bubbles[k + 1], config),
            Motion(bool(d["ok"]), tuple(d["odometry"]), d.get("reason", "")),
        )
    g = ex.map.graph
    return ReplayResult(
        rec.namespace,
        len(rec.decisions),
        matched,
        mismatches,
        g.number_of_nodes(),
        g.number_of_edges(),
    )


def replay_bag(bag, namespace: str | None = None, config=None) -> ReplayResult:
    return replay(read_bag(bag, namespace), config=config)


class _Diverged(Exception):
    pass


@dataclass
class FollowResult:
    """The pure-Python run that followed a recording (see :func:`follow`)."""

    decisions: int  # moves recorded
    matched: int  # moves the pure-Python explorer chose as the recorded robot did
    mismatches: list
    done: bool  # the pure-Python explorer finished (no action left)
    explorer: object  # its bubble_explore.explorer.Explorer (map, log)
    max_heading_diff: float  # rad, largest |heading chosen - heading recorded|
    max_distance_diff: float  # m

    @property
    def ok(self) -> bool:
        return self.decisions > 0 and self.matched == self.decisions and not self.mismatches


def follow(
    rec: Recording,
    world,
    seed: int = 0,
    config=None,
    heading_tol: float = 1e-6,
    distance_tol: float = 1e-6,
) -> FollowResult:
    """The pure-Python exploration of ``world`` (a ``bubble_explore.sim`` world or its name)
    through ``bubble_explore.explorer.run`` with the simulator's Hokuyo (noise off, as the
    emulator serves it), whose moves are executed as the recorded robot executed them: each ends
    at the true pose the emulator recorded (:func:`scan_poses`), with the odometry the robot
    measured and its outcome (ok, reason). Bubbles are sensed as the robot sensed them: a scan at
    the first scan's true pose, one at the second's, through the LaserScan conversion
    (:func:`ros_scan`), combined with the half turn its odometry measured. The explorer itself
    decides every move, so the run tests the ROS stack's sensing, odometry and decisions while
    sharing the closed-loop base's small execution errors, to which the exploration is sensitive.

    A move matches when its kind and origin node equal the recorded ones and its heading and
    distance lie within ``heading_tol`` (rad) and ``distance_tol`` (m); the first mismatch ends
    the run."""
    from bubble_explore import sim
    from bubble_explore.config import ExploreConfig

    if isinstance(world, str):
        if world not in sim.GENERATORS:
            raise ValueError(f"world must be one of {sorted(sim.GENERATORS)}, got {world!r}")
        world = sim.GENERATORS[world](seed=seed)
    if config is None:
        if rec.config is None:
            raise ValueError("config: the bag has no <ns>/explorer/config; pass the config used")
        config = ExploreConfig.model_validate(rec.config["explore"])
    start = tuple(rec.config["start_pose"]) if rec.config else (0.0, 0.0, 0.0)
    scans = scan_poses(rec)
    turns = {int(e["bubble"]): float(e["turn"]) for e in rec.sensed if e.get("turn") is not None}
    diffs: list = []
    mismatches: list = []

    class FollowBackend(SimBackend):
        k = 0  # moves driven
        matched = 0

        def drive(self, dalpha, distance):
            act = ex.pending
            if self.k >= len(rec.decisions):
                mismatches.append(
                    {"move": self.k + 1, "recorded": None, "pure_python": act.__dict__}
                )
                raise _Diverged(f"move {self.k + 1}: the recording ends after {self.k} moves")
            d, pose = rec.decisions[self.k], scans[self.k + 1][0]
            self.k += 1
            dh = abs(math.remainder(act.heading - d["heading"], 2 * math.pi))
            dd = abs(act.distance - d["distance"])
            if not (
                act.kind == d["kind"]
                and act.from_node == d["from"]
                and dh <= heading_tol
                and dd <= distance_tol
            ):
                mismatches.append({"move": self.k, "recorded": d, "pure_python": act.__dict__})
                raise _Diverged(f"move {self.k}: another action")
            diffs.append((dh, dd))
            self.matched += 1
            self.robot.set_state(pose, pose)
            return Motion(
                bool(d["ok"]), tuple(d["odometry"]), d.get("reason", ""), self.robot.true_pose, 0.0
            )

        def sense(self):
            # the real procedure: a scan, a half turn, a scan (motion.TurnScanBackend.sense)
            p1, p2 = scans[self.k]
            s1, s2 = (ros_scan(self.sensor.measure_mm(self.world, p)) for p in (p1, p2))
            turn = turns.get(self.k, wrap_angle(p2[2] - p1[2]))  # as the robot's odometry had it
            turn = bubble_turn(s1, s2, turn)  # as the robot's laser measured it
            return observation_from_scans(s1, s2, turn, 1024, self.max_range, self.h)

    backend = FollowBackend(world, start, config, seed, hokuyo=True)
    backend.sensor.noise = False
    ex = Explorer(
        config, start, directions=default_directions(config), corrector=corrector_for(config)
    )
    try:
        run(ex, backend, seed=seed)
    except _Diverged:
        pass  # the first mismatch is recorded
    return FollowResult(
        len(rec.decisions),
        backend.matched,
        mismatches,
        bool(ex.done),
        ex,
        max((h for h, _ in diffs), default=0.0),
        max((d for _, d in diffs), default=0.0),
    )


# --- what an explorer node records (read back by bubble_explore.hardware.replay)


def decision_record(explorer, dalpha: float, motion, stamp: float) -> dict:
    """The ``<ns>/explorer/decision`` JSON of the move just driven for ``explorer.pending``:
    the action, the rotation commanded, the outcome and measured odometry, and ``stamp`` (ROS
    time at the end of the move, the base at rest where it senses next: it pairs the move with
    the emulator's ground truth in :func:`follow`)."""
    act = explorer.pending
    return {
        "move": explorer.moves + 1,
        "kind": act.kind if act else None,
        "from": act.from_node if act else None,
        "heading": act.heading if act else None,
        "distance": act.distance if act else None,
        "dalpha": dalpha,
        "ok": bool(motion.ok),
        "odometry": [float(v) for v in motion.odometry],
        "reason": motion.reason,
        "stamp": stamp,
    }


def state_record(explorer) -> dict:
    """The explorer's part of the ``<ns>/explorer/state`` JSON: moves, map size, pose, done."""
    g = explorer.map.graph
    return dict(
        moves=explorer.moves,
        nodes=g.number_of_nodes(),
        edges=g.number_of_edges(),
        pose=[round(float(v), 4) for v in explorer.pose],
        done=bool(explorer.done),
    )
