"""The explorer's default components: candidate directions from ``bubble_explore.directions``
(3.2.1) and pose correction (3.3, ``correction``)."""

from __future__ import annotations

import numpy as np

from bubble_explore.config import ExploreConfig
from bubble_explore.explorer.interfaces import DirectionFinder, Observation, PoseCorrector


def default_directions(config: ExploreConfig) -> DirectionFinder:
    """Candidate directions from ``bubble_explore.directions.find`` (3.2.1)."""
    from bubble_explore import directions as dmod

    robot = config.robot

    def find(obs: Observation) -> list:
        bubble = obs.bubble if obs.bubble is not None else _as_bubble(obs)
        params = _direction_params(dmod, robot, obs)
        res = dmod.find(bubble, params)
        out = []
        for d in _get(res, "directions"):
            out.append((float(_get(d, "pan")), float(_get(d, "utility"))))
        return out

    return find


def default_slope_fn(config: ExploreConfig):
    """The bubble's local slope map (2.3, ``terrain.slope_map``) levelled by the base's attitude
    (``obs.attitude``: on a slope the bubble is tilted with the base, and the robot's limit is
    on the ground's slope, not on its slope relative to the base): per bubble pan the signed
    slope ``theta`` (rad) and the distance to its start ``lambda1`` (m); and ``steep_at`` (m),
    per pan the first ground steeper than the robot climbs in any direction
    (:func:`~bubble_explore.explorer.ground.steep_stops`: across the pan too), and
    ``steep_xy`` (K, 2), the steep cells near the robot (robot frame)."""
    from bubble_explore import terrain
    from bubble_explore.explorer.ground import steep_stops
    from bubble_explore.explorer.openings import obstacle_mask

    def slope(obs: Observation) -> dict:
        bubble = obs.bubble if obs.bubble is not None else _as_bubble(obs)
        roll, pitch = (0.0, 0.0) if obs.attitude is None else (float(v) for v in obs.attitude)
        sm = terrain.slope_map(bubble, obs.sensor_height, pitch=pitch, roll=roll)
        ground = np.isfinite(obs.ranges) & ~obstacle_mask(obs, config)
        at, cells = steep_stops(obs, config, ground)
        return {"theta": np.asarray(sm.theta), "lambda1": np.asarray(sm.lambda1),
                "steep_at": at, "steep_xy": cells}  # fmt: skip

    return slope


def _direction_params(dmod, robot, obs):
    kw = dict(
        robot_width=robot.width_m,
        sensor_height=obs.sensor_height,
        step_height=robot.max_step_height_m,
        open_range=obs.max_range,
    )
    cls = getattr(dmod, "DirectionParams", None)
    if cls is None:
        return kw
    try:
        return cls(**kw)
    except TypeError:
        p = cls()
        for k, v in kw.items():
            if hasattr(p, k):
                setattr(p, k, v)
        return p


def _get(obj, name):
    if isinstance(obj, dict):
        return obj[name]
    return getattr(obj, name)


def _as_bubble(obs: Observation):
    from bubble_explore.bubble import Bubble, BubbleGrid

    grid = BubbleGrid(obs.pans.size, float(obs.tilts[0]), float(obs.tilts[-1]), obs.tilts.size)
    return Bubble.from_ranges(obs.ranges, grid)


def default_pose_corrector() -> PoseCorrector:
    """Pose correction (3.3) by :class:`bubble_explore.explorer.correction.ChainCorrector`: the
    thesis' chain (slope update, predicted bubble, heading, translation) refined by
    ``bubble_explore.pose.align``, applied when its quality test passes, odometry otherwise;
    returns a :class:`~bubble_explore.explorer.correction.Correction` per move and counts them."""
    from bubble_explore.explorer.correction import ChainCorrector

    return ChainCorrector()


def corrector_for(config: ExploreConfig, on_missing=None) -> PoseCorrector | None:
    """The pose corrector ``config.explorer.pose_correction`` asks for: the default one for
    ``align``, else None; None too when ``bubble_explore.pose`` is not built, after calling
    ``on_missing(error)`` (a warning, a log line) when given."""
    if config.explorer.pose_correction != "align":
        return None
    try:
        return default_pose_corrector()
    except ImportError as err:
        if on_missing is not None:
            on_missing(err)
        return None
