"""The half turn of a turn-and-scan bubble measured by the laser
(``hardware.motion.half_turn_from_overlap``): against the simulator's Hokuyo at known turns, the
bubble built with it, featureless views refused, and the backend on the emulators with noisy
encoders (the next move measured from the laser's turn, not odometry's)."""

import math

import numpy as np
import pytest
from bubble_explore import sim
from bubble_explore.hardware import emulated_world as ew
from bubble_explore.hardware import jaguar as jg
from bubble_explore.hardware import motion

INC = 2 * math.pi / 1024
AMIN = (44 - 384) * INC  # the URG-04LX's first step


def deg(a):
    return math.degrees(math.remainder(a, 2 * math.pi))


@pytest.mark.parametrize("noise", [False, True])
def test_the_turn_from_the_overlap_against_known_turns(noise):
    world = sim.office()
    hok = sim.Hokuyo(mount_height=0.4, noise=noise, seed=4)
    rng = np.random.default_rng(1)
    errs = []
    for pose in ([3.0, 0.2, 0.4], [1.0, 0.0, 2.0], [8.0, -1.5, -1.0], [0.5, 0.5, 3.0]):
        pose = np.array(pose)
        true_turn = math.pi + rng.uniform(-0.05, 0.05)  # up to 3 deg of slip
        odom = math.pi  # what odometry believed
        first, second = hok.scan(world, pose), hok.scan(world, pose + [0.0, 0.0, true_turn])
        est = motion.half_turn_from_overlap(first, second, AMIN, INC, odom)
        assert est is not None
        errs.append(abs(deg(est - true_turn)))
    # a beam is 0.35 deg; ranges noise (1 %) leaves a tenth of a degree
    assert max(errs) < (0.2 if noise else 0.03), errs


def test_the_bubble_built_with_the_measured_turn_matches_the_true_geometry():
    world = sim.office()
    hok = sim.Hokuyo(mount_height=0.4, noise=False)
    pose = np.array([3.0, 0.2, 0.4])
    true_turn = math.pi - 0.03
    first, second = hok.scan(world, pose), hok.scan(world, pose + [0.0, 0.0, true_turn])
    want = motion.omnidirectional_from_scans(first, second, AMIN, INC, true_turn)
    est = motion.half_turn_from_overlap(first, second, AMIN, INC, math.pi)
    got = motion.omnidirectional_from_scans(first, second, AMIN, INC, est)
    odo = motion.omnidirectional_from_scans(first, second, AMIN, INC, math.pi)
    rel = (np.arange(1024) * INC + math.pi) % (2 * math.pi) - math.pi
    rear = np.rint((rel - AMIN) / INC) >= 682  # pans the first scan does not cover
    rear |= np.rint((rel - AMIN) / INC) < 0
    ok = rear & np.isfinite(want) & np.isfinite(got) & np.isfinite(odo)
    assert ok.sum() > 200
    assert np.median(np.abs(got[ok] - want[ok])) < 0.2 * np.median(np.abs(odo[ok] - want[ok]))


def test_no_turn_from_a_featureless_view():
    flat = np.full(682, 2.0)
    assert motion.half_turn_from_overlap(flat, flat, AMIN, INC) is None  # a round room
    open_ = np.full(682, np.inf)
    assert motion.half_turn_from_overlap(open_, open_, AMIN, INC) is None  # nothing in range
    with pytest.raises(ValueError, match="second"):
        motion.half_turn_from_overlap(flat, flat[:-1], AMIN, INC)
    with pytest.raises(ValueError, match="increment"):
        motion.half_turn_from_overlap(flat, flat, AMIN, 0.0)


def test_the_backend_refers_the_next_move_to_the_lasers_turn(turnscan_rig):
    import dataclasses

    params = jg.JaguarParams(max_linear=2.0, max_angular=4.0)
    # the host's track width 5 % wider than the tracks' effective one (skid steering): odometry
    # under-measures every turn, the half turn by about 9 degrees
    host = dataclasses.replace(params, track=params.track * 1.05)
    e, backend = turnscan_rig(ew.make_world("office"), params, host)
    a0 = e.robot.truth()[2]  # standing still: the heading the bubble refers to
    backend.sense()
    turned = e.robot.truth()[2] - a0
    odom_now = backend._pose()[2]
    assert abs(deg(backend.last_turn - turned)) > 3.0  # odometry's half turn is off
    assert abs(deg(backend.last_scan_turn - turned)) < 0.1  # the laser's is not
    # pan 0 in the odometry frame now: where the next move's rotation is measured from
    assert abs(deg(backend._ref_heading - (odom_now - turned))) < 0.1
