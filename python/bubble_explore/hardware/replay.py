"""Reading an explorer's ROS 1 bag (with PyPI's ``rosbags``), ROS-free.

The explorer node publishes every bubble it senses (``<ns>/explorer/bubble``, sensor_msgs/Image
32FC1, one row per tilt), every move it drove (``<ns>/explorer/decision``, std_msgs/String JSON:
the action and the measured odometry) and its configuration (``<ns>/explorer/config``, latched
std_msgs/String JSON). A bag of an emulator run (``sim.launch record:=true``) also holds the
robot's true pose (``<ns>/ground_truth``) and the half turn of every bubble
(``<ns>/explorer/sensed``). This module reads them (:func:`read_bag`), finds the robot's rests and
scan poses and converts readings as the node receives them; replaying the decisions and following
the run with the explorer is ``bubble_explore.explorer.backends.recorded``.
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
    # the emulator's ``<ns>/ground_truth`` (when recorded): (stamp, x, y, yaw, v, w) rows
    truth: list = field(default_factory=list)
    sensed: list = field(default_factory=list)  # ``<ns>/explorer/sensed``: per bubble, its turn


def _image_ranges(msg) -> np.ndarray:
    if msg.encoding != "32FC1":
        raise _Refused(f"bubble image must be 32FC1, got {msg.encoding!r}")
    data = np.frombuffer(bytes(msg.data), dtype=">f4" if msg.is_bigendian else "<f4")
    return data.reshape(msg.height, msg.width).astype(np.float64)


class BagError(ValueError):
    """A bag that cannot be read (empty, truncated, corrupt, not a bag); names the file."""


def read_bag(bag, namespace: str | None = None) -> Recording:
    """Bubbles, decisions and config of one explorer (the first found, or ``namespace``).
    An empty, truncated or corrupt bag raises :class:`BagError` naming the file."""
    path = Path(bag)
    if not path.exists():
        raise ValueError(f"bag: no such file {str(path)!r}")
    if path.is_file() and path.stat().st_size == 0:
        raise BagError(f"bag: {path} is empty")
    try:
        return _read_bag(path, namespace)
    except _Refused as err:  # our own checks: they say what is wrong
        raise BagError(f"bag: {path}: {err}") from None
    except Exception as err:  # the reader's errors on a damaged file, whatever their type
        raise BagError(f"bag: {path} cannot be read: {type(err).__name__}: {err}") from None


class _Refused(ValueError):
    """A readable bag that is not a recording of the explorer."""


def _read_bag(path: Path, namespace: str | None) -> Recording:
    from rosbags.highlevel import AnyReader

    with AnyReader([path]) as reader:
        topics = {c.topic for c in reader.connections}
        spaces = sorted(
            {t[: -len("/explorer/bubble")] for t in topics if t.endswith("/explorer/bubble")}
        )
        if not spaces:
            raise _Refused(f"no <ns>/explorer/bubble topic (topics: {sorted(topics)})")
        ns = spaces[0] if namespace is None else "/" + namespace.strip("/")
        if ns not in spaces:
            raise _Refused(f"namespace: {namespace!r} not in the bag (found {spaces})")
        rec = Recording(ns)
        wanted = {
            f"{ns}/explorer/bubble",
            f"{ns}/explorer/decision",
            f"{ns}/explorer/config",
            f"{ns}/explorer/sensed",
            f"{ns}/ground_truth",
        }
        conns = [c for c in reader.connections if c.topic in wanted]
        for conn, _t, raw in reader.messages(connections=conns):
            msg = reader.deserialize(raw, conn.msgtype)
            if conn.topic.endswith("/ground_truth"):
                p, q = msg.pose.pose.position, msg.pose.pose.orientation
                yaw = math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))
                stamp = msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec
                tw = msg.twist.twist
                rec.truth.append((stamp, p.x, p.y, yaw, tw.linear.x, tw.angular.z))
            elif conn.topic.endswith("/bubble"):
                rec.bubbles.append(_image_ranges(msg))
            elif conn.topic.endswith("/decision"):
                rec.decisions.append(json.loads(msg.data))
            elif conn.topic.endswith("/sensed"):
                rec.sensed.append(json.loads(msg.data))
            else:
                rec.config = json.loads(msg.data)
    return rec


def rest_intervals(truth) -> list:
    """(t_first, t_last, pose) of every run of ground-truth samples at rest (zero twist)."""
    out = []
    for row in np.asarray(truth, dtype=float):
        if row[4] != 0.0 or row[5] != 0.0:
            if out and out[-1][3]:
                out[-1][3] = False  # that rest ended
            continue
        if out and out[-1][3]:
            out[-1][1] = row[0]
        else:
            out.append([row[0], row[0], row[1:4].copy(), True])
    return [(t0, t1, pose) for t0, t1, pose, _ in out]


def scan_poses(rec: Recording, window: float = 0.08) -> list:
    """The true poses (x, y, yaw) of the two scans of every recorded bubble, from the emulator's
    ground truth: [(first, second)] for the start and after each move. The explorer publishes a
    bubble's ``sensed`` record right after its second scan, with the base still at rest there
    (within ``window`` s of the stamp), and the first scan is the rest before, a half turn away;
    the start pose stands in for the first when the recording began after it. Recordings without
    ``sensed`` pair the rest at each move's ``stamp`` (the first scan) with the next one.
    ValueError when the bag has no ground truth, misses a bubble's ``sensed`` record, or a bubble
    has no such rests."""
    if not rec.truth:
        raise ValueError(
            f"bag: no {rec.namespace}/ground_truth (an emulator run, sim.launch record:=true)"
        )
    rests = rest_intervals(rec.truth)
    if not rests:
        raise ValueError("ground truth: the base never rested (no bubble recorded)")
    start = np.asarray(rec.config["start_pose"] if rec.config else (0.0, 0.0, 0.0), dtype=float)

    def at(t, what):
        # the rest holding the stamp, else the nearest one (sampling may miss its ends)
        gap = [max(t0 - t, t - t1, 0.0) for t0, t1, _ in rests]
        i = int(np.argmin(gap))
        if gap[i] > window:
            raise ValueError(f"{what}: the base was not at rest within {window} s of its stamp")
        return i

    def half_turn(p1, p2, what):
        if abs(abs(math.remainder(p2[2] - p1[2], 2 * math.pi)) - math.pi) > 0.3:
            raise ValueError(f"{what}: the base did not turn half round between its scans")
        return p1, p2

    out = []
    if rec.sensed:
        for k, e in enumerate(rec.sensed[: len(rec.decisions) + 1]):
            what = f"bubble {k}"
            if int(e.get("bubble", k)) != k:
                raise ValueError(
                    f"{rec.namespace}/explorer/sensed: the record of {what} is missing (the "
                    f"first recorded is bubble {int(rec.sensed[0].get('bubble', 0))}): the "
                    "recording began after the mission started or lost a message"
                )
            j = at(e["stamp"], what)
            if j == 0 and k > 0:
                raise ValueError(f"{what}: no rest before its second scan (the recording ends)")
            p1 = rests[j - 1][2] if j > 0 else start  # recording began between the scans
            out.append(half_turn(p1, rests[j][2], what))
        return out

    def pair(i, what):
        if i + 1 >= len(rests):
            raise ValueError(f"{what}: no rest after the first scan's (the recording ends)")
        return half_turn(rests[i][2], rests[i + 1][2], what)

    if abs(math.remainder(rests[0][2][2] - start[2], 2 * math.pi)) > 0.5 * math.pi:
        out = [half_turn(start, rests[0][2], "start")]  # recording began after the first scan
    else:
        out = [pair(0, "start")]
    for d in rec.decisions:
        what = f"decision {d.get('move')}"
        if "stamp" not in d:
            raise ValueError(f"{what}: no stamp (recorded by an older explorer)")
        out.append(pair(at(d["stamp"], what), what))
    return out


def ros_scan(ranges_mm, params=None):
    """A :class:`~.motion.Scan` of URG-04LX readings (mm or error codes, steps AMIN..AMAX) as the
    explorer node receives it: through the hokuyo node's sensor_msgs/LaserScan (float32)."""
    from bubble_explore.hardware import hokuyo as hk
    from bubble_explore.hardware.motion import Scan

    p = params or hk.HokuyoParams()
    f32 = np.float32
    r = (np.asarray(ranges_mm).astype(f32) / 1000.0).astype(float)
    rng = hk.ranges_for_exploration(r, float(f32(p.dmin / 1000.0)), float(f32(p.dmax / 1000.0)))
    return Scan(rng, float(f32(p.step_angle(p.amin))), float(f32(2.0 * math.pi / p.ares)), 0.0)
