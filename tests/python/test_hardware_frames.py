"""The robot's REP-105 frames (bubble_explore.hardware.frames): map -> odom from the explorer's
corrected poses, the backend wrapper that tells which odometry a bubble was taken at, and the
attitude from an IMU message, all against poses and rotations built independently here."""

import math
from types import SimpleNamespace as NS

import numpy as np
import pytest
from bubble_explore.explorer.backends.observed import SensedAt
from bubble_explore.hardware.frames import (
    Attitude,
    MapOdom,
    imu_attitude,
    inverse,
    map_to_odom,
    planar,
    roll_pitch,
    roll_pitch_from_gravity,
    set_planar,
    yaw_of,
)
from bubble_explore.se2 import compose


def matrix(pose):
    """The homogeneous 3x3 matrix of a planar pose: the ground truth of composition."""
    x, y, a = pose
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, x], [s, c, y], [0.0, 0.0, 1.0]])


def pose_of(m):
    return (m[0, 2], m[1, 2], math.atan2(m[1, 0], m[0, 0]))


def close(a, b, tol=1e-12):
    d = np.subtract(a, b)
    d[2] = math.remainder(d[2], 2 * math.pi)
    return np.abs(d).max() < tol


POSES = [(0.0, 0.0, 0.0), (1.5, -2.0, 0.3), (-4.0, 7.5, 3.1), (0.2, 0.1, -2.9)]


@pytest.mark.parametrize("p", POSES)
def test_inverse_is_the_matrix_inverse(p):
    assert close(inverse(p), pose_of(np.linalg.inv(matrix(p))))
    assert close(compose(p, inverse(p)), (0.0, 0.0, 0.0))


def test_map_to_odom_carries_the_odometry_pose_onto_the_corrected_one():
    corrected, odom = (3.0, 1.0, 0.5), (2.8, 1.3, 0.42)
    t = map_to_odom(corrected, odom)
    assert close(t, pose_of(matrix(corrected) @ np.linalg.inv(matrix(odom))))
    assert close(compose(t, odom), corrected)


def test_map_odom_identity_until_an_estimate_then_corrected_between_places():
    start = (1.0, 2.0, 0.5)  # the odometry origin in the team's frame
    f = MapOdom(start)
    assert f.transform == (0.0, 0.0, 0.0)
    odom = (0.7, -0.2, 0.1)
    assert close(f.in_team(odom), compose(start, odom))  # uncorrected: start (+) odom
    assert not f.estimated((9.0, 9.0, 0.0))  # no bubble's odometry recorded yet: unchanged
    assert f.transform == (0.0, 0.0, 0.0)

    # A place: odometry says `at`, the explorer's corrected estimate (team frame) is `est`.
    at, est = (2.0, 0.5, 0.2), (3.1, 2.9, 0.78)
    f.sensed(at)
    assert f.estimated(est) and f.updates == 1
    assert close(f.in_team(at), est)  # at the place: the corrected pose itself
    in_map = pose_of(np.linalg.inv(matrix(start)) @ matrix(est))
    assert close(f.in_map(at), in_map)
    assert close(f.to_map(est), in_map)
    # REP-105: map -> odom is corrected (map frame) (+) odom^-1, odometry moves it on from there
    assert close(f.transform, pose_of(matrix(in_map) @ np.linalg.inv(matrix(at))))
    later = compose(at, (1.0, 0.2, -0.3))  # odometry after driving on from the place
    assert close(f.in_team(later), compose(est, (1.0, 0.2, -0.3)), 1e-9)
    f.sensed(None)  # a bubble without odometry leaves the transform as it was
    t = f.transform
    assert not f.estimated((0.0, 0.0, 0.0)) and f.transform == t


def test_map_odom_rejects_a_bad_start_pose():
    with pytest.raises(ValueError, match="start_pose"):
        MapOdom((0.0, float("nan"), 0.0))
    with pytest.raises(ValueError, match="start_pose"):
        MapOdom((0.0, 1.0))


class FakeBackend:
    """Stands still while it senses; drives by composing the move onto its odometry."""

    def __init__(self):
        self.odom = (0.0, 0.0, 0.0)
        self.calls = []

    def sense(self):
        self.calls.append(("sense", self.odom))
        return NS(ranges=np.zeros((1, 4)))

    def drive(self, dalpha, distance):
        self.calls.append(("drive", dalpha, distance))
        self.odom = compose(self.odom, (0.0, 0.0, dalpha))
        self.odom = compose(self.odom, (distance, 0.0, 0.0))
        return "motion"

    def reseed(self, seed, move, phase):
        self.calls.append(("reseed", seed, move, phase))

    def get_state(self):
        return {"odom": list(self.odom)}

    def set_state(self, state):
        self.calls.append(("set_state", state))


def test_sensed_at_pairs_each_bubble_with_its_odometry_and_attaches_the_attitude():
    b = FakeBackend()
    start = (1.0, 0.0, 0.0)
    frames = MapOdom(start)
    estimate = {"pose": start}  # the explorer's pose (team frame)
    att = {"v": None}
    w = SensedAt(b, lambda: (*b.odom, 123.0), frames, lambda: estimate["pose"], lambda: att["v"])
    obs = w.sense()  # the start's bubble: paired at once with the start pose
    assert obs.attitude is None
    assert frames.updates == 1 and close(frames.in_team(b.odom), start)
    assert w.drive(0.5, 2.0) == "motion"
    att["v"] = (0.05, -0.1)
    obs = w.sense()
    assert obs.attitude == (0.05, -0.1)
    assert frames.updates == 1  # not yet: the explorer has not folded this bubble in
    estimate["pose"] = compose(compose(start, (0.0, 0.0, 0.5)), (2.1, 0.05, 0.01))  # corrected
    assert w.estimated() and frames.updates == 2
    assert close(frames.in_team(b.odom), estimate["pose"])
    w.reseed(3, 1, 0)
    w.set_state({"a": 1})
    assert w.get_state() == {"odom": list(b.odom)}
    assert ("reseed", 3, 1, 0) in b.calls and ("set_state", {"a": 1}) in b.calls


def quaternion(roll, pitch, yaw):
    """R = Rz(yaw) Ry(pitch) Rx(roll) as (x, y, z, w), from its rotation matrix."""
    cr, sr, cp, sp, cy, sy = (f(a) for a in (roll, pitch, yaw) for f in (math.cos, math.sin))
    rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    m = rz @ ry @ rx
    w = math.sqrt(max(0.0, 1 + m[0, 0] + m[1, 1] + m[2, 2])) / 2
    return NS(
        x=(m[2, 1] - m[1, 2]) / (4 * w),
        y=(m[0, 2] - m[2, 0]) / (4 * w),
        z=(m[1, 0] - m[0, 1]) / (4 * w),
        w=w,
    )


@pytest.mark.parametrize("rpy", [(0.0, 0.0, 0.0), (0.1, -0.2, 1.0), (-0.3, 0.25, -2.5)])
def test_roll_pitch_and_yaw_of_a_quaternion(rpy):
    q = quaternion(*rpy)
    r, p = roll_pitch(q)
    assert abs(r - rpy[0]) < 1e-12 and abs(p - rpy[1]) < 1e-12
    assert abs(math.remainder(yaw_of(q) - rpy[2], 2 * math.pi)) < 1e-12
    with pytest.raises(ValueError, match="orientation"):
        roll_pitch(NS(x=0.0, y=0.0, z=0.0, w=0.0))


def test_roll_pitch_from_gravity():
    roll, pitch = 0.2, -0.15
    # gravity's reaction (0, 0, g) in the world, seen in the base frame: R^T (0, 0, g)
    cr, sr, cp, sp = math.cos(roll), math.sin(roll), math.cos(pitch), math.sin(pitch)
    ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    a = (ry @ rx).T @ np.array([0.0, 0.0, 9.81])
    r, p = roll_pitch_from_gravity(*a)
    assert abs(r - roll) < 1e-12 and abs(p - pitch) < 1e-12
    with pytest.raises(ValueError, match="linear_acceleration"):
        roll_pitch_from_gravity(0.0, 0.0, 0.0)


def imu_msg(q=None, accel=(0.0, 0.0, 9.81)):
    cov = [0.0] * 9 if q is not None else [-1.0] + [0.0] * 8
    return NS(
        orientation=q or NS(x=0.0, y=0.0, z=0.0, w=1.0),
        orientation_covariance=cov,
        linear_acceleration=NS(x=accel[0], y=accel[1], z=accel[2]),
    )


def test_attitude_from_imu_messages_and_its_age():
    assert imu_attitude(imu_msg(quaternion(0.1, 0.2, 0.3))) == pytest.approx((0.1, 0.2))
    # no orientation (covariance[0] == -1): from the accelerometer
    assert imu_attitude(imu_msg(None, (0.0, 9.81 * math.sin(0.1), 9.81 * math.cos(0.1)))) == (
        pytest.approx((0.1, 0.0))
    )
    now = [0.0]
    errors = []
    att = Attitude(max_age=1.0, on_error=errors.append, clock=lambda: now[0])
    assert att() is None  # no IMU
    att.receive(imu_msg(quaternion(0.05, -0.02, 1.0)))
    assert att() == pytest.approx((0.05, -0.02))
    now[0] = 1.5
    assert att() is None  # went silent
    att.receive(imu_msg(None, (0.0, 0.0, 0.0)))  # no attitude in it: dropped, reported
    assert att.rejected == 1 and "linear_acceleration" in str(errors[0]) and att() is None


def test_planar_and_set_planar():
    x, y, qz, qw = planar((1.0, -2.0, 0.8))
    assert (x, y) == (1.0, -2.0)
    assert abs(yaw_of(NS(x=0.0, y=0.0, z=qz, w=qw)) - 0.8) < 1e-12
    pos, rot = NS(x=0.0, y=0.0, z=5.0), NS(x=0.0, y=0.0, z=0.0, w=1.0)
    set_planar(pos, rot, (3.0, 4.0, -1.0))
    assert (pos.x, pos.y, pos.z) == (3.0, 4.0, 5.0)
    assert abs(yaw_of(rot) + 1.0) < 1e-12
