"""Single-robot exploration with a bubble space topological map (thesis 3.2.2-3.4).

Modules: ``interfaces`` (what the explorer consumes: Observation, Motion, Action, Backend),
``components`` (the default direction finder and pose corrector), ``correction`` (pose
correction 3.3: :func:`correct_motion` for two observations, odometry and an IMU's attitude,
:class:`ChainCorrector` counting applied / rejected / failed; ``terrain_align`` for open
ground), ``openings`` (the bubble's
geometry: obstacles, free ranges, doors, footprint), ``core`` (the :class:`Explorer`, decisions
only), ``backtrack`` (back-tracking and detours, one class owning its state), ``pipeline``
(:func:`run`, :class:`RunResult`, :func:`explore_single`) and ``backends`` (simulator, data set,
turn-and-scan base, point clouds, recorded runs).

:class:`Explorer` is the algorithm: one decision at a time, nothing about how moves happen.
``decide()`` returns the next :class:`Action` (explore a direction, or back-track along the map),
the caller drives the robot and senses, and ``on_arrival(obs, motion)`` folds the new place into
the map (pose update 3.12-3.14, pose correction 3.3, node assigner 3.15, pruning 3.3.4). A team
simulation drives several explorers event by event; ``utility`` is the strategy hook (the
multi-robot utility of 4.1 replaces it).

Hooks for a team (see :class:`Explorer`): ``utility(explorer, node, candidate)`` returns a score,
or None / NaN / -inf to prune the candidate (status ``pruned``, never taken, and its node no
longer counts as having work left); :meth:`Explorer.prune_candidate` does the same directly; and
:meth:`Explorer.goto` queues a target point: the next decision drives there ("goto" action),
the place reached joins the map and the depth-first stack, and exploration goes on from it
(hand-over of a lost robot's targets).

:func:`run` is the pipeline: it iterates decide / drive / sense / on_arrival over a
:class:`Backend` (a simulator, a nearest-scan dataset, the Hokuyo mode), saves the map after every
place, and resumes from a saved map. Noise is reseeded per move from (seed, move), so a resumed
run repeats an uninterrupted one bit for bit.

Choices (documented, configurable in :class:`bubble_explore.config.ExplorerConfig`):
- ``strategy`` ``complete`` (beyond the thesis; the default is still ``thesis``): the next
  target is the nearest open direction along the topological graph; each bubble's occlusion
  gaps (a door's frame, a pillar, a corner) and openings become directions kept until the
  ground beside them is seen;
  a direction the thesis' rules prune stays open while its information gain (unseen ground in
  sight of its target, against the places' footprints and the obstacle faces they saw) is at
  least ``min_gain_m2``; the bubble's slope map (2.3, levelled by the base's attitude) ends
  every free range before terrain steeper than ``robot.max_slope_deg``, and so do the ground's
  full gradient (a side slope stops the base too), the steep ground the previous bubble saw
  next to the base (under this bubble's lowest ray) and the stop point of a move that failed
  near here, so no direction, back-track or detour is tried again into it (``ground``).
  ``thesis``: the rules below alone.
- step: the prespecified ``step_m`` capped by the free range ahead minus ``margin_m``; a
  direction with less than ``min_step_m`` of free range is marked failed without moving.
- back-tracking ``thesis``: return to the previous node on the depth-first stack, node by node;
  ``skip`` (default): drop stacked nodes that have nothing left and drive the shortest known path
  to the deepest one that has; ``nearest`` (beyond the thesis): to the node with an unexplored
  direction nearest along known edges. All end at the mother node when nothing is left, unless
  ``return_home`` is False (stop where the robot is, as a frontier explorer does); the way home
  is driven and counted in path and time. Where the map holds no way home (failed edges), the
  mission ends where the robot is, and the metrics say so (``finished``, ``ended_at_mother``,
  ``end_to_start_m``: :func:`bubble_explore.metrics.mission_end`).
- ``prune_seen`` (beyond the thesis, 0.8 by default, None: off): a direction is pruned when a
  disc of the sensor's ground-seeing radius at its target (inside the world's bounds) is
  already seen to that fraction by the places' seen rings (36 uint8 bins per place, stored in
  the map and counted in its memory: the ground ring clipped to that radius).
- ``order`` ``farthest`` (default): a place's direction with the longest free range first
  (a corridor before the doors along it), then nu rho; ``utility``: nu rho only (3.3).
- ``openings`` (beyond the thesis, on by default): gaps in the bubble wider than the robot and
  its clearance (doors) give directions through their middle, reached by two legs when seen
  obliquely, and moves along a wall stop abeam of them (:func:`find_openings`).
- ``cap_by_free_range`` False (the thesis' nearest-scan runs): the full step, only capped by
  ``reach_limit`` (a data set's served area); otherwise the world's bounds cap it too.
- a back-track checks its straight line in the current bubble; blocked (seen, or bumped into),
  it detours (a free direction toward the target, else the first leg of a shortest way through
  the bubble's free space) and retries, ``detour_tries`` times per edge, then fails the edge
  and plans over other known edges (driven ones preferred); when only failed driven edges cut
  the robot off from the mother node, it re-localizes on its node and tries them again.
- ``relocalize`` (off by default): a back-track that arrives re-localizes on that node (the
  topological assumption of 3.2.2); off, the corrected estimate is kept.
"""

from __future__ import annotations

from bubble_explore.explorer.backends import (
    DatasetBackend,
    DatasetWorld,
    SimBackend,
    make_backend,
    resolve_world,
    served_area,
)
from bubble_explore.explorer.backtrack import Backtrack
from bubble_explore.explorer.components import (
    corrector_for,
    default_directions,
    default_pose_corrector,
)
from bubble_explore.explorer.core import ClosureRecord, Explorer
from bubble_explore.explorer.correction import (
    ChainCorrector,
    Correction,
    CorrectionParams,
    correct_motion,
)
from bubble_explore.explorer.interfaces import (
    Action,
    Backend,
    DirectionFinder,
    Motion,
    Observation,
    PoseCorrector,
)
from bubble_explore.explorer.openings import (
    Opening,
    find_openings,
    footprint,
    free_range,
    free_ranges,
    obstacle_mask,
    obstacle_profile,
)
from bubble_explore.explorer.pipeline import (
    ExploreResult,
    RunResult,
    check_start,
    explore_single,
    run,
    world_start,
)

__all__ = [
    "world_start",
    "Action",
    "Backend",
    "Backtrack",
    "ClosureRecord",
    "DatasetBackend",
    "DatasetWorld",
    "DirectionFinder",
    "ExploreResult",
    "Explorer",
    "Motion",
    "Observation",
    "Opening",
    "PoseCorrector",
    "ChainCorrector",
    "Correction",
    "CorrectionParams",
    "RunResult",
    "SimBackend",
    "check_start",
    "correct_motion",
    "corrector_for",
    "default_directions",
    "default_pose_corrector",
    "explore_single",
    "find_openings",
    "footprint",
    "free_range",
    "free_ranges",
    "make_backend",
    "obstacle_mask",
    "obstacle_profile",
    "resolve_world",
    "run",
    "served_area",
]
