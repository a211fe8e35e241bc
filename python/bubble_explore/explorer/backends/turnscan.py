"""The turn-and-scan backend: the explorer's moves on a real (or emulated) base, ROS-free.

:class:`TurnScanBackend` is an explorer backend (``bubble_explore.explorer.Backend``) over three
callables a transport supplies — the latest odometry, the next laser scan, and a velocity command
— so the ROS node only wires topics to it:

- ``sense()`` builds the omnidirectional bubble the thesis built with its 240 degree laser: a scan,
  a turn in place by pi, a second scan (:func:`omnidirectional_from_scans`); the next move turns
  from there.
- ``drive(dalpha, distance)`` rotates, then translates, closing the loop on odometry, stopping
  early for an obstacle ahead or when the base makes no progress (blocked).

Time: a move's ``Motion.time_s`` is the drive alone; the turn-and-scan of ``sense()`` is the
bubble's sensing, which the mission time counts as ``robot.scan_time_s`` per scan
(``explorer.run``), the same parameter the simulator and the team count.

Odometry arrives late (a board streams at 20 Hz, then the transport), so a loop that stops when
the last reading is on target overshoots by the speed times the delay. Both loops steer on the
pose predicted for when the next command takes effect: the last reading moved on by the commands
it does not show yet, those sent since its arrival less ``latency`` (the command's way to the
base plus the reading's way back); they slow down on a constant-deceleration profile and stop
within ``angle_tolerance`` / ``distance_tolerance`` of the goal.
"""

from __future__ import annotations

import math
import threading
import time
from collections import deque
from typing import Callable

import numpy as np

from bubble_explore.explorer.interfaces import Motion, Observation
from bubble_explore.hardware.motion import (
    Scan,
    half_turn_from_overlap,
    omnidirectional_from_scans,
)
from bubble_explore.se2 import wrap_angle

__all__ = [
    "Scan",
    "Stopped",
    "TurnScanBackend",
    "backend_from_clients",
    "bubble_turn",
    "observation_from_scans",
]


def bubble_turn(first, second, turn: float) -> float:
    """The half turn a bubble is built with: the laser's own measure of it
    (:func:`~bubble_explore.hardware.motion.half_turn_from_overlap` on two :class:`Scan` s of
    one geometry, within 12 degrees of odometry's ``turn``), else odometry's ``turn``."""
    est = half_turn_from_overlap(
        first.ranges, second.ranges, first.angle_min, first.increment, turn % (2.0 * math.pi)
    )
    return turn if est is None else wrap_angle(turn + wrap_angle(est - turn % (2.0 * math.pi)))


def observation_from_scans(
    first,
    second,
    turn: float,
    n_pan: int = 1024,
    max_range: float = 5.6,
    sensor_height: float = 0.4,
):
    """The explorer's ``Observation`` (one tilt row, pans k 2 pi / n_pan) from two
    :class:`Scan` s, the second taken after turning in place by ``turn`` (odometry)."""
    from bubble_explore.bubble import Bubble, BubbleGrid

    omni = omnidirectional_from_scans(
        first.ranges, second.ranges, first.angle_min, first.increment,
        turn % (2.0 * math.pi), n_pan,
    )  # fmt: skip
    # in the precision the bubble is published in (sensor_msgs/Image 32FC1), so a recording of
    # it replays the same decisions (the rear scan's samples between beams are not float32)
    ranges = omni.astype(np.float32).astype(np.float64)[None, :]
    grid = BubbleGrid(n_pan, 0.0, 0.0, 1)
    pans = np.arange(n_pan) * (2.0 * math.pi / n_pan)
    return Observation(
        ranges,
        pans,
        np.zeros(1),
        bubble=Bubble.from_ranges(ranges, grid),
        max_range=max_range,
        sensor_height=sensor_height,
    )


class Stopped(Exception):
    """Raised inside a move when the mission is stopped."""


class TurnScanBackend:
    """An explorer backend on a base driven by velocity commands (see the module docstring).

    ``odom() -> (x, y, theta[, stamp])`` latest odometry (stamp: host clock time of arrival) or
    None;
    ``scan(after) -> Scan | None`` the newest scan that arrived after host time ``after`` (None
    if none yet); ``command(v, w)`` sends a velocity. ``paused`` / ``stopped`` are events a
    caller sets.
    """

    def __init__(
        self,
        odom: Callable[[], tuple | None],
        scan: Callable[[float], Scan | None],
        command: Callable[[float, float], None],
        max_linear: float = 1.0,
        max_angular: float = 0.4,
        sensor_height: float = 0.4,
        max_range: float = 5.6,
        robot_width: float = 0.52,
        stop_distance: float | None = None,
        angle_tolerance: float = 0.002,
        distance_tolerance: float = 0.002,
        rate: float = 50.0,
        angular_decel: float = 8.0,
        linear_decel: float = 3.0,
        settle: float = 0.1,
        latency: float = 0.0,
        n_pan: int = 1024,
        odom_timeout: float = 0.5,
        clock: Callable[[], float] = time.monotonic,
    ):
        self.odom, self.scan, self.command = odom, scan, command
        self.max_linear, self.max_angular = float(max_linear), float(max_angular)
        self.sensor_height, self.max_range = float(sensor_height), float(max_range)
        self.robot_width = float(robot_width)
        self.stop_distance = (
            0.5 * self.robot_width + 0.02 if stop_distance is None else float(stop_distance)
        )
        self.angle_tolerance, self.distance_tolerance = angle_tolerance, distance_tolerance
        self.period = 1.0 / rate
        self.approach = 2.0 * self.period  # the final approach: exponential, time constant
        self.angular_decel, self.linear_decel = float(angular_decel), float(linear_decel)
        self.settle = settle
        self.latency = float(latency)
        self._sent: deque = deque(maxlen=500)  # (time, v, w) of the commands sent
        self._still_since: float | None = None  # since when only stop was commanded
        self._stamp: float | None = None  # arrival time of the last odometry reading
        self.n_pan = n_pan
        self.clock = clock
        self.paused = threading.Event()
        self.stopped = threading.Event()
        self.last_scan: Scan | None = None
        self.last_turn: float | None = None
        self.last_scan_turn: float | None = None
        self._ref_heading: float | None = None
        self._waited = 0.0
        self.odom_timeout = float(odom_timeout)
        self.moves = 0

    # explorer Backend protocol
    def reseed(self, seed: int, move: int, phase: int) -> None:
        """Real sensors are not seeded; nothing to do."""

    def get_state(self) -> dict:
        p = self._pose()
        return {"odom": [float(v) for v in p]}

    def set_state(self, state: dict) -> None:
        """On resume the base is wherever it stopped; odometry goes on from there."""

    # helpers
    def _send(self, v: float, w: float) -> None:
        now = self.clock()
        if v != 0.0 or w != 0.0:
            self._still_since = None
        elif self._still_since is None:
            self._still_since = now
        self._sent.append((now, float(v), float(w)))
        self.command(v, w)

    def _predict(self, p: np.ndarray) -> np.ndarray:
        """Reading ``p`` moved on by the commands it does not show yet (module docstring)."""
        now = self.clock()
        t = (now if self._stamp is None else self._stamp) - self.latency
        x, y, th = (float(v) for v in p)
        sent = list(self._sent)
        for k, (tk, v, w) in enumerate(sent):
            end = sent[k + 1][0] if k + 1 < len(sent) else now
            dt = min(end, now) - max(tk, t)
            if dt <= 0:
                continue
            mid = th + 0.5 * w * dt
            x, y, th = x + v * dt * math.cos(mid), y + v * dt * math.sin(mid), th + w * dt
        return np.array([x, y, wrap_angle(th)])

    def _tick(self) -> None:
        if self.stopped.is_set():
            self._send(0.0, 0.0)
            raise Stopped()
        while self.paused.is_set():
            self._send(0.0, 0.0)
            time.sleep(self.period)
            if self.stopped.is_set():
                raise Stopped()
        time.sleep(self.period)

    def _now(self) -> float:
        """The clock less the time spent waiting for a lost link: move timeouts use it."""
        return self.clock() - self._waited

    def _pose(self, timeout: float = 60.0) -> np.ndarray:
        """The latest odometry pose. Odometry older than ``odom_timeout`` (a lost link) holds the
        base stopped and waits, up to ``timeout`` seconds, without counting against moves."""
        t0 = self.clock()
        waiting = False
        while True:
            p = self.odom()
            now = self.clock()
            if p is not None and (len(p) < 4 or now - p[3] < self.odom_timeout):
                if waiting:
                    self._waited += now - t0
                self._stamp = float(p[3]) if len(p) >= 4 else None
                return np.asarray(p[:3], dtype=float)
            if now - t0 > timeout:
                raise TimeoutError("no odometry")
            waiting = True
            self._send(0.0, 0.0)
            self._tick()

    def _next_scan(self, timeout: float = 60.0) -> Scan:
        after = self.clock()
        while True:
            s = self.scan(after)
            if s is not None:
                self.last_scan = s
                return s
            if self.clock() - after > timeout:
                raise TimeoutError("no laser scan")
            self._send(0.0, 0.0)
            self._tick()

    def _stop_and_settle(self) -> None:
        """Command stop until the base has been told to stand still for ``settle`` seconds."""
        self._send(0.0, 0.0)
        while self.clock() - self._still_since < self.settle:
            self._tick()
            self._send(0.0, 0.0)

    def rotate_to(self, target: float, timeout: float | None = None) -> float:
        """Turn in place to odometry heading ``target``; returns the heading reached."""
        th = self._pose()[2]
        timeout = timeout or 4.0 + 3.0 * abs(wrap_angle(target - th)) / self.max_angular
        t0 = self._now()
        while True:
            th = self._predict(self._pose())[2]
            err = wrap_angle(target - th)
            if abs(err) < self.angle_tolerance or self._now() - t0 > timeout:
                break
            # Constant-deceleration profile, capped at the limit and at what reaches the goal
            # in two periods (a command that takes effect late still stops short of it).
            e = abs(err)
            w = math.copysign(
                min(self.max_angular, math.sqrt(2.0 * self.angular_decel * e), e / self.approach),
                err,
            )
            self._send(0.0, w)
            self._tick()
        self._stop_and_settle()
        return float(self._pose()[2])

    def _blocked_ahead(self) -> bool:
        s = self.scan(-1.0)
        if s is None:
            return False
        a = s.angle_min + np.arange(s.ranges.size) * s.increment
        r = s.ranges
        ok = np.isfinite(r)
        x, y = r[ok] * np.cos(a[ok]), r[ok] * np.sin(a[ok])
        # The base as a disc of half its width (as the simulator's robot): a return in the front
        # half within stop_distance of the laser stops the move.
        ahead = (x > 0) & (np.hypot(x, y) < self.stop_distance)
        return bool(ahead.any())

    def translate(self, distance: float, heading: float | None = None) -> tuple[bool, float, str]:
        """Drive ``distance`` metres straight along ``heading`` (default: the current one) on
        odometry, holding that heading."""
        p0 = self._pose()
        heading = p0[2] if heading is None else float(heading)
        sign = 1.0 if distance >= 0 else -1.0
        goal = abs(distance)
        t0 = self._now()
        timeout = 5.0 + 3.0 * goal / self.max_linear
        last_progress, best = t0, goal
        ok, reason = True, ""
        while True:
            p = self._predict(self._pose())
            d = sign * ((p[0] - p0[0]) * math.cos(heading) + (p[1] - p0[1]) * math.sin(heading))
            left = goal - d  # < 0: past the goal (a late command); it backs up onto it
            if abs(left) < self.distance_tolerance:
                break
            now = self._now()
            if abs(left) < best - 0.02:
                last_progress, best = now, abs(left)
            if now - last_progress > 1.5:
                ok, reason = False, "collision"  # no progress: the base is blocked
                break
            if now - t0 > timeout:
                ok, reason = False, "timeout"
                break
            if sign * left > 0 and self._blocked_ahead():
                ok, reason = False, "obstacle"
                break
            e = abs(left)
            v = sign * math.copysign(
                min(self.max_linear, math.sqrt(2.0 * self.linear_decel * e), e / self.approach),
                left,
            )
            w = max(-self.max_angular, min(self.max_angular, 3.0 * wrap_angle(heading - p[2])))
            self._send(v, w)
            self._tick()
        self._stop_and_settle()
        p = self._pose()
        return ok, float(math.hypot(p[0] - p0[0], p[1] - p0[1])), reason

    def sense(self):
        self._stop_and_settle()
        th1 = self._pose()[2]
        self._ref_heading = th1  # the heading the bubble's pan 0 refers to
        s1 = self._next_scan()
        th2 = self.rotate_to(wrap_angle(th1 + math.pi))
        s2 = self._next_scan()
        # No turn back: the next move turns from here to its heading (measured from th1).
        self.last_turn = wrap_angle(th2 - th1)  # the half turn as odometry measured it
        self.last_scan_turn = bubble_turn(s1, s2, self.last_turn)  # as the laser measured it
        # Odometry's error over the half turn (the tracks' slip), measured by the laser: pan 0
        # lies at th1 plus that error in the odometry frame now.
        self._ref_heading = wrap_angle(th1 + self.last_turn - self.last_scan_turn)
        return observation_from_scans(
            s1, s2, self.last_scan_turn, self.n_pan, self.max_range, self.sensor_height
        )

    def drive(self, dalpha: float, distance: float):
        t0 = self.clock()
        # Measured from the heading of the last bubble's first scan (the base faces the other way
        # after sensing), and to the heading the base ends with (where the next bubble is taken).
        th0 = self._ref_heading if self._ref_heading is not None else self._pose()[2]
        goal = wrap_angle(th0 + dalpha)
        self.rotate_to(goal)
        p1 = self._pose()
        ok, done, reason = self.translate(distance, goal)
        if not ok and reason in ("collision", "obstacle") and distance > 0:
            # bumped (or about to): back off a little, so the next move can start
            self.translate(-min(0.3, max(done, 0.0) + 0.1))
        p2 = self._pose()
        self.moves += 1
        # The distance along the heading after the rotation (signed, back-off included).
        along = (p2[0] - p1[0]) * math.cos(p1[2]) + (p2[1] - p1[1]) * math.sin(p1[2])
        return Motion(ok, (wrap_angle(p2[2] - th0), float(along)), reason, None, self.clock() - t0)


def backend_from_clients(jaguar, hokuyo, **kwargs) -> TurnScanBackend:
    """A :class:`TurnScanBackend` straight over a :class:`~.jaguar.JaguarClient` and a
    :class:`~.hokuyo.HokuyoClient` (no ROS): the explorer drives the devices (or emulators)."""
    from bubble_explore.hardware.hokuyo import ranges_for_exploration

    latest = {"scan": None}

    def on_scan(s, host_time):
        r = ranges_for_exploration(s.ranges, s.range_min, s.range_max)
        latest["scan"] = Scan(r, s.angle_min, s.angle_increment, host_time)

    hokuyo.on_scan = on_scan

    def odom():
        if not jaguar.connected or jaguar.encoders is None:
            return None
        o = jaguar.odom
        return (o.x, o.y, o.theta, jaguar.last_rx)

    def scan(after):
        s = latest["scan"]
        return s if s is not None and s.stamp > after else None

    kwargs.setdefault("max_linear", jaguar.params.max_linear)
    kwargs.setdefault("max_angular", jaguar.params.max_angular)
    return TurnScanBackend(odom, scan, jaguar.drive, **kwargs)
