"""Replay an explorer's decisions offline from a ROS 1 bag (read with PyPI's ``rosbags``).

The explorer node publishes every bubble it senses (``<ns>/explorer/bubble``, sensor_msgs/Image
32FC1, one row per tilt), every move it drove (``<ns>/explorer/decision``, std_msgs/String JSON:
the action and the measured odometry) and its configuration (``<ns>/explorer/config``, latched
std_msgs/String JSON). :func:`replay_bag` feeds the recorded bubbles and motions to a fresh
:class:`bubble_explore.explorer.Explorer` and checks that it takes the same decision at every
step: the explorer is deterministic given its inputs, so a bag reproduces a run without robot or
ROS.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np


@dataclass
class Recording:
    """What a bag holds for one explorer: bubbles (ranges arrays) and decisions, in order."""

    namespace: str
    bubbles: list = field(default_factory=list)
    decisions: list = field(default_factory=list)
    config: dict | None = None


def _image_ranges(msg) -> np.ndarray:
    if msg.encoding != "32FC1":
        raise ValueError(f"bubble image must be 32FC1, got {msg.encoding!r}")
    data = np.frombuffer(bytes(msg.data), dtype=">f4" if msg.is_bigendian else "<f4")
    return data.reshape(msg.height, msg.width).astype(np.float64)


def read_bag(bag, namespace: str | None = None) -> Recording:
    """Bubbles, decisions and config of one explorer (the first found, or ``namespace``)."""
    from rosbags.highlevel import AnyReader

    path = Path(bag)
    if not path.exists():
        raise ValueError(f"bag: no such file {str(path)!r}")
    with AnyReader([path]) as reader:
        topics = {c.topic for c in reader.connections}
        spaces = sorted(
            {t[: -len("/explorer/bubble")] for t in topics if t.endswith("/explorer/bubble")}
        )
        if not spaces:
            raise ValueError(
                f"bag: {path} has no <ns>/explorer/bubble topic (topics: {sorted(topics)})"
            )
        ns = spaces[0] if namespace is None else "/" + namespace.strip("/")
        if ns not in spaces:
            raise ValueError(f"namespace: {namespace!r} not in the bag (found {spaces})")
        rec = Recording(ns)
        wanted = {f"{ns}/explorer/bubble", f"{ns}/explorer/decision", f"{ns}/explorer/config"}
        conns = [c for c in reader.connections if c.topic in wanted]
        for conn, _t, raw in reader.messages(connections=conns):
            msg = reader.deserialize(raw, conn.msgtype)
            if conn.topic.endswith("/bubble"):
                rec.bubbles.append(_image_ranges(msg))
            elif conn.topic.endswith("/decision"):
                rec.decisions.append(json.loads(msg.data))
            else:
                rec.config = json.loads(msg.data)
    return rec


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
    from bubble_explore.explorer import Observation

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
    from bubble_explore.explorer import Explorer, Motion, default_directions

    if config is None:
        if rec.config is None:
            raise ValueError("config: the bag has no <ns>/explorer/config; pass the config used")
        config = ExploreConfig.model_validate(rec.config["explore"])
    if start_pose is None:
        start_pose = tuple(rec.config["start_pose"]) if rec.config else (0.0, 0.0, 0.0)
    if not rec.bubbles:
        raise ValueError("recording has no bubbles")
    ex = Explorer(config, start_pose, directions=default_directions(config))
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
