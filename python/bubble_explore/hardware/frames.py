"""A robot's frames while it explores (REP-105: ``map -> odom -> base_link``), ROS-free.

Odometry (``odom -> base_link``) drifts. The explorer's estimate at a place, its pose after the
pose update (3.12-3.14) and the correction (3.3), is the best one there: :class:`MapOdom` keeps
the transform that carries the odometry of that place onto it,

    T_map_odom = corrected (+) odom^-1,

and holds it until the next place, so ``T_map_odom (+) odom`` is the corrected pose between
places too (odometry moving it on, as REP-105 has it). Three frames: the team's (the explorer's
map, in which ``start_pose`` is the robot's start), the robot's map frame (the team's frame moved
to the start pose: map == odom until the first correction when odometry starts there) and odom.

:class:`~bubble_explore.explorer.backends.observed.SensedAt` tells which odometry an estimate
belongs to (the pose each bubble is taken from) and attaches the base's attitude there to the
observation: (roll, pitch) from an IMU (:class:`Attitude`, REP-103 angles: the levelling
``Ry(pitch) Rx(roll)`` of ``terrain.slope_map``), for levelling the bubble and the slope update
(3.3.3).
"""

from __future__ import annotations

import math
import threading
from typing import Callable

from bubble_explore.se2 import compose, wrap_angle

IDENTITY = (0.0, 0.0, 0.0)


def inverse(pose) -> tuple:
    """pose^-1: ``compose(pose, inverse(pose))`` is the identity."""
    x, y, a = (float(v) for v in pose)
    c, s = math.cos(a), math.sin(a)
    return (-(c * x + s * y), s * x - c * y, wrap_angle(-a))


def map_to_odom(corrected, odom) -> tuple:
    """T_map_odom = corrected (+) odom^-1: the transform that takes the odometry pose ``odom``
    of the base onto its corrected pose ``corrected`` (both (x, y, yaw) of the same instant)."""
    return compose(corrected, inverse(odom))


def planar(pose) -> tuple:
    """(x, y, qz, qw) of a planar pose (x, y, yaw): its translation and yaw quaternion."""
    x, y, a = (float(v) for v in pose)
    return x, y, math.sin(0.5 * a), math.cos(0.5 * a)


def set_planar(position, orientation, pose) -> None:
    """Writes the planar pose (x, y, yaw) into message fields: ``position.x, .y`` and the yaw
    quaternion ``orientation.z, .w`` (a geometry_msgs/Pose's, a Transform's translation and
    rotation; the other fields are left as they are, zero in a new message)."""
    position.x, position.y, orientation.z, orientation.w = planar(pose)


def yaw_of(q) -> float:
    """The yaw (rad) of a quaternion with fields ``x, y, z, w`` (geometry_msgs/Quaternion)."""
    return math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))


def roll_pitch(q) -> tuple:
    """(roll, pitch) in rad of an orientation quaternion (fields ``x, y, z, w``), in the z-y-x
    convention of REP-103, ``R = Rz(yaw) Ry(pitch) Rx(roll)``: the levelling rotation
    ``Ry(pitch) Rx(roll)`` of ``terrain.slope_map``."""
    x, y, z, w = (float(q.x), float(q.y), float(q.z), float(q.w))
    n = math.sqrt(x * x + y * y + z * z + w * w)
    if not (n > 0.0 and math.isfinite(n)):
        raise ValueError(f"orientation: not a rotation quaternion ({x}, {y}, {z}, {w})")
    x, y, z, w = x / n, y / n, z / n, w / n
    roll = math.atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    pitch = math.asin(max(-1.0, min(1.0, 2.0 * (w * y - z * x))))
    return roll, pitch


def roll_pitch_from_gravity(ax: float, ay: float, az: float) -> tuple:
    """(roll, pitch) in rad from an accelerometer at rest (the reaction to gravity, +z up on a
    level base), for IMUs that report no orientation."""
    if not math.isfinite(ax + ay + az) or math.hypot(ax, ay, az) == 0.0:
        raise ValueError(f"linear_acceleration: no gravity direction in ({ax}, {ay}, {az})")
    return math.atan2(ay, az), math.atan2(-ax, math.hypot(ay, az))


def imu_attitude(msg) -> tuple:
    """(roll, pitch) of a sensor_msgs/Imu-like message: its orientation, or, where it reports
    none (``orientation_covariance[0] == -1``, the message's convention), the direction of its
    linear acceleration. The IMU is taken as mounted along the base."""
    if msg.orientation_covariance[0] != -1.0:
        return roll_pitch(msg.orientation)
    a = msg.linear_acceleration
    return roll_pitch_from_gravity(float(a.x), float(a.y), float(a.z))


class Attitude:
    """The latest (roll, pitch) an IMU gave: ``receive(msg)`` (a sensor_msgs/Imu-like message);
    calling it returns the attitude, or None when none came within ``max_age`` s (no IMU, or
    it went silent). A message without a usable attitude is dropped and handed, as the
    ValueError, to ``on_error``."""

    def __init__(self, max_age: float = 1.0, on_error: Callable | None = None, clock=None):
        import time

        self.max_age = float(max_age)
        self.on_error = on_error
        self.clock = clock or time.monotonic
        self.rejected = 0
        self._last = None  # (roll, pitch, arrival time)

    def receive(self, msg) -> None:
        try:
            roll, pitch = imu_attitude(msg)
        except ValueError as err:
            self.rejected += 1
            if self.on_error is not None:
                self.on_error(err)
            return
        self._last = (roll, pitch, self.clock())

    def __call__(self) -> tuple | None:
        last = self._last
        if last is None or self.clock() - last[2] > self.max_age:
            return None
        return last[0], last[1]


class MapOdom:
    """T_map_odom from the explorer's estimates (module docstring); thread-safe.

    ``sensed(odom)`` records the odometry pose a bubble was taken from; ``estimated(pose)``, the
    explorer's estimate for that bubble in the team's frame, sets T_map_odom. Before the first
    estimate it is the identity (odometry starts at the start pose)."""

    def __init__(self, start_pose=IDENTITY):
        self.start = tuple(float(v) for v in start_pose)
        if len(self.start) != 3 or not all(math.isfinite(v) for v in self.start):
            raise ValueError(f"start_pose: expected finite [x, y, yaw], got {start_pose!r}")
        self.transform = IDENTITY
        self.updates = 0
        self._odom = None
        self._lock = threading.Lock()

    def sensed(self, odom) -> None:
        """The odometry pose (x, y, yaw) of the base when a bubble was taken; None: unknown
        (the next estimate then leaves the transform as it is)."""
        with self._lock:
            self._odom = None if odom is None else tuple(float(v) for v in odom[:3])

    def estimated(self, pose) -> bool:
        """The explorer's pose (team frame) for the last bubble sensed; False if no odometry
        pose is known for that bubble."""
        with self._lock:
            if self._odom is None:
                return False
            self.transform = map_to_odom(self.to_map(pose), self._odom)
            self.updates += 1
            return True

    def in_map(self, odom) -> tuple:
        """The corrected pose in the robot's map frame of the base at odometry pose ``odom``."""
        with self._lock:
            t = self.transform
        return compose(t, tuple(float(v) for v in odom[:3]))

    def to_map(self, pose) -> tuple:
        """A pose of the team's frame (the explorer's) in the robot's map frame."""
        return compose(inverse(self.start), tuple(float(v) for v in pose[:3]))

    def in_team(self, odom) -> tuple:
        """The same pose in the team's frame (what teammates hear)."""
        return compose(self.start, self.in_map(odom))
