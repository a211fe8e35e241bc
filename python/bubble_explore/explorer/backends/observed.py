"""Backends wrapped for what a ROS node needs, without rebinding the backend's methods:
:class:`Observed` hands bubbles and moves to callbacks (what the node publishes); :class:`SensedAt`
pairs each bubble with the odometry it was taken at (for ``map -> odom``) and attaches the base's
attitude to it."""

from __future__ import annotations

from typing import Callable

from bubble_explore.hardware.frames import MapOdom


class Wrapped:
    """A backend that forwards every call to ``backend``; subclasses add to ``sense``/``drive``."""

    def __init__(self, backend):
        self.backend = backend

    def sense(self):
        return self.backend.sense()

    def drive(self, dalpha: float, distance: float):
        return self.backend.drive(dalpha, distance)

    def reseed(self, seed: int, move: int, phase: int) -> None:
        self.backend.reseed(seed, move, phase)

    def get_state(self) -> dict:
        return self.backend.get_state()

    def set_state(self, state: dict) -> None:
        self.backend.set_state(state)


class Observed(Wrapped):
    """Wraps ``backend``: ``on_sense(obs)`` after every bubble, ``on_drive(dalpha, distance,
    motion)`` after every move; everything else is the backend's."""

    def __init__(self, backend, on_sense: Callable | None = None, on_drive: Callable | None = None):
        super().__init__(backend)
        self.on_sense = on_sense
        self.on_drive = on_drive

    def sense(self):
        obs = self.backend.sense()
        if self.on_sense is not None:
            self.on_sense(obs)
        return obs

    def drive(self, dalpha: float, distance: float):
        m = self.backend.drive(dalpha, distance)
        if self.on_drive is not None:
            self.on_drive(dalpha, distance, m)
        return m


class SensedAt(Wrapped):
    """Wraps an explorer backend for :class:`~bubble_explore.hardware.frames.MapOdom` ``frames``:
    before every ``sense()`` it records the odometry pose (``odom()``: (x, y, yaw, ...) or None)
    the bubble is taken from (the base stands still while it senses; a turn-and-scan bubble's
    pan 0 is the heading it starts at), and ``estimated()`` then pairs it with the explorer's
    estimate ``estimate()`` (its pose in the team's frame): call it once the explorer has folded
    the bubble in (``run``'s ``progress``); the first bubble (the start's, or a resumed run's) is
    paired at once, the explorer's pose being known before it. The observation carries
    ``attitude``: the (roll, pitch) ``attitude()`` gives when the bubble is taken, None without
    an IMU. Everything else is the backend's."""

    def __init__(
        self,
        backend,
        odom: Callable[[], tuple | None],
        frames: MapOdom,
        estimate: Callable[[], tuple],
        attitude: Callable[[], tuple | None] = lambda: None,
    ):
        super().__init__(backend)
        self.odom, self.frames = odom, frames
        self.estimate, self.attitude = estimate, attitude
        self.sensed = 0

    def sense(self):
        p, att = self.odom(), self.attitude()
        self.frames.sensed(None if p is None else tuple(p[:3]))
        obs = self.backend.sense()
        obs.attitude = None if att is None else tuple(float(v) for v in att)
        self.sensed += 1
        if self.sensed == 1:
            self.estimated()
        return obs

    def estimated(self) -> bool:
        """Pairs the explorer's current estimate with the last bubble's odometry (see
        :meth:`MapOdom.estimated`)."""
        return self.frames.estimated(self.estimate())
