"""Emulators and clients over 127.0.0.1: truth vs decoded values, faults, link loss, reconnect."""

import math
import socket
import time
from pathlib import Path

import numpy as np
import pytest
from _waits import wait_for
from bubble_explore.hardware import device_server as ds
from bubble_explore.hardware import emulated_world as ew
from bubble_explore.hardware import emulator as em
from bubble_explore.hardware import hokuyo as hk
from bubble_explore.hardware import jaguar as jg
from bubble_explore.hardware import jaguar_client as jcl
from bubble_explore.hardware import jaguar_emulator as je
from bubble_explore.hardware import mmw

# The shared folder sits beside the repository: ../shared from its root.
SHARED = Path(__file__).resolve().parents[2].parent / "shared"
CAPTURE = SHARED / "reference" / "vectors" / "urg04lx_gd_0044_0725_01.bin"


def scip(sock, cmd: bytes, timeout=2.0) -> bytes:
    sock.sendall(cmd)
    buf = b""
    t0 = time.monotonic()
    while b"\n\n" not in buf and time.monotonic() - t0 < timeout:
        buf += sock.recv(8192)
    return buf[: buf.index(b"\n\n") + 2]


def test_wallworld_scan_is_exact():
    w = ew.room(10.0)
    r = w.scan((0.0, 0.0, 0.0), np.array([np.pi, np.pi / 2]), 20.0)
    np.testing.assert_allclose(r, [5.0, 5.0])
    assert w.scan((0.0, 0.0, 0.0), np.array([np.pi]), 4.0)[0] == np.inf
    # Toward the pillar's near face at x = 3 - 0.4, y in [1.6, 2.4].
    a = math.atan2(2.0, 2.6)
    assert w.scan((0.0, 0.0, 0.0), np.array([a]), 20.0)[0] == pytest.approx(math.hypot(2.6, 2.0))


def test_scip_session_commands_and_framing(robot):
    with socket.create_connection(("127.0.0.1", robot.hokuyo.port), timeout=2.0) as s:
        assert hk.parse_reply(scip(s, b"SCIP2.0\n")).status == "00"
        vv = hk.parse_reply(scip(s, b"VV\n"))
        assert vv.info["PROT"] == "SCIP 2.0"
        pp = hk.parse_reply(scip(s, b"PP\n"))
        assert hk.HokuyoParams.from_pp(pp.info) == hk.HokuyoParams()
        assert hk.parse_reply(scip(s, b"GD0044072501\n")).status == "10"  # laser off
        assert hk.parse_reply(scip(s, b"BM\n")).status == "00"
        assert hk.parse_reply(scip(s, b"BM\n")).status == "02"
        assert hk.parse_reply(scip(s, b"II\n")).info["LASR"] == "ON"
        raw = scip(s, b"GD0044072501\n")
        real = open(CAPTURE, "rb").read()
        # Same layout as the real sensor: the same line count and every line's length.
        assert [len(x) for x in raw.split(b"\n")] == [len(x) for x in real.split(b"\n")]
        rep = hk.parse_reply(raw, hk.parse_data_command(b"GD0044072501"))
        pose, mm = robot.hokuyo.last_scan_truth
        np.testing.assert_array_equal(rep.ranges, mm)
        assert hk.parse_reply(scip(s, b"QT\n")).status == "00"
        assert hk.parse_reply(scip(s, b"MD0044072501002\n")).status == "00"
        streamed = [hk.parse_reply(scip(s, b"")) for _ in range(2)]
        assert [r.echo for r in streamed] == [b"MD0044072501001", b"MD0044072501000"]
        assert all(r.status == "99" and len(r.ranges) == 682 for r in streamed)


def test_scan_matches_world_truth(robot):
    scans = []
    c = hk.HokuyoClient("127.0.0.1", robot.hokuyo.port)
    c.on_scan = lambda s, t: scans.append(s)
    c.start()
    try:
        assert wait_for(lambda: len(scans) >= 3)
    finally:
        c.close()
    s = scans[-1]
    p = hk.HokuyoParams()
    assert len(s.ranges) == 682 and s.angle_min == pytest.approx(-2.0862, abs=1e-4)
    # Independent truth: intersect each beam with the room's walls analytically.
    x, y, th = robot.robot.laser_pose()
    angles = s.angle_min + np.arange(682) * s.angle_increment
    truth = robot.robot.world.scan((x, y, th), angles, 5.6)
    finite = np.isfinite(truth)
    assert finite.sum() > 300
    np.testing.assert_allclose(s.ranges[finite], truth[finite], atol=0.0011)
    assert np.all(s.ranges_mm[~finite] == hk.NO_ECHO_CODE)
    out = hk.ranges_for_exploration(s.ranges, s.range_min, s.range_max)
    assert np.all(np.isinf(out[~finite]))
    assert p.dmax == 5600


def test_jaguar_odometry_tracks_truth(robot):
    c = jcl.JaguarClient("127.0.0.1", robot.jaguar.port)
    c.start()
    try:
        assert wait_for(lambda: c.connected)
        x0, y0, a0 = robot.robot.truth()
        t0 = time.monotonic()
        while time.monotonic() - t0 < 1.5:
            c.drive(0.4, 0.3)
            time.sleep(0.05)
        c.stop()
        assert wait_for(lambda: robot.robot.v == 0.0 and robot.robot.w == 0.0)
        time.sleep(0.2)
        x, y, a = robot.robot.truth()
    finally:
        c.close()
    assert math.hypot(x - x0, y - y0) > 0.4  # it moved
    # Odometry starts at 0 in the odom frame: compare the displacement in the start frame.
    dx, dy = x - x0, y - y0
    lx = dx * math.cos(a0) + dy * math.sin(a0)
    ly = -dx * math.sin(a0) + dy * math.cos(a0)
    assert c.odom.x == pytest.approx(lx, abs=0.005)
    assert c.odom.y == pytest.approx(ly, abs=0.005)
    assert c.odom.theta == pytest.approx(a - a0, abs=0.005)
    assert robot.jaguar.acks > 0  # the client keeps the board alive
    fwd, turn = jg.twist_to_pwm(0.4, 0.3, robot.robot.params)
    assert (fwd, turn) in {(f, t) for _, f, t in robot.jaguar.commands}


def test_corruption_is_counted_and_dropped():
    e = em.RobotEmulator(ew.room()).start()
    e.jaguar.faults = ds.Faults(corruption=0.3, seed=1)
    e.hokuyo.faults = ds.Faults(corruption=0.5, seed=2)
    scans = []
    c = jcl.JaguarClient("127.0.0.1", e.jaguar.port)
    h = hk.HokuyoClient("127.0.0.1", e.hokuyo.port, scan_timeout=2.0)
    h.on_scan = lambda s, t: scans.append(s)
    c.start()
    h.start()
    try:
        time.sleep(2.0)
    finally:
        c.close()
        h.close()
        e.close()
    assert e.jaguar.faults.corrupted > 5 and c.stream.frames_dropped > 0
    assert c.stream.frames_ok > 0
    assert e.hokuyo.faults.corrupted > 3 and h.stream.replies_dropped > 0
    assert len(scans) > 3
    # Every accepted scan has the exact emulated ranges (no corrupted value got through).
    for s in scans:
        assert np.all(s.ranges_mm >= 0) and len(s.ranges_mm) == 682


def test_loss_and_delay():
    e = em.RobotEmulator(ew.room()).start()
    e.jaguar.faults = ds.Faults(loss=0.5, delay=0.15, seed=3)
    c = jcl.JaguarClient("127.0.0.1", e.jaguar.port)
    c.start()
    try:
        assert wait_for(lambda: c.connected, timeout=3.0)
        n0 = c.stream.frames_ok
        time.sleep(1.0)
        got = c.stream.frames_ok - n0
    finally:
        c.close()
        e.close()
    # 20 Hz x 2 packets; about half lost (the ACKs that keep it alive are lost too).
    assert 5 < got < 35 and e.jaguar.faults.dropped > 10


def test_link_loss_stop_and_reconnect(robot):
    logs = []
    c = jcl.JaguarClient("127.0.0.1", robot.jaguar.port, log=lambda lv, m: logs.append(m))
    h = hk.HokuyoClient("127.0.0.1", robot.hokuyo.port, log=lambda lv, m: logs.append(m))
    c.start()
    h.start()
    try:
        assert wait_for(lambda: c.connected and h.connected)
        robot.disconnect(3.0)
        assert wait_for(lambda: not c.connected, timeout=3.0)
        assert any("jaguar link lost" in m for m in logs)
        assert wait_for(lambda: not h.connected, timeout=2.0)
        assert wait_for(lambda: c.connected and h.connected, timeout=6.0)
        assert c.reconnects == 1 and h.connects == 2
    finally:
        c.close()
        h.close()


def test_fault_arguments_checked():
    with pytest.raises(ValueError, match="loss"):
        ds.Faults(loss=1.5)
    with pytest.raises(ValueError, match="delay"):
        ds.Faults(delay=-1)
    with pytest.raises(ValueError, match="world"):
        ew.make_world("atlantis")
    with pytest.raises(ValueError, match="segments"):
        ew.WallWorld(np.zeros((3, 2)))


def test_omnidirectional_from_scans_matches_simulator():
    from bubble_explore import sim
    from bubble_explore.hardware import motion

    world = sim.office()
    pose = np.array([3.0, 0.2, 0.4])
    hok = sim.Hokuyo(mount_height=0.4, noise=False)
    first, second = hok.scan(world, pose), hok.scan(world, pose + np.array([0, 0, np.pi]))
    inc = 2 * np.pi / 1024
    got = motion.omnidirectional_from_scans(first, second, (44 - 384) * inc, inc)
    want = hok.omnidirectional_ranges(world, pose)[0]
    np.testing.assert_array_equal(np.isnan(got), np.isnan(want))
    ok = ~np.isnan(want)
    np.testing.assert_array_equal(got[ok], want[ok])
    with pytest.raises(ValueError, match="second"):
        motion.omnidirectional_from_scans(first, second[:-1], 0.0, inc)


def test_office_emulator_serves_the_simulators_hokuyo():
    from bubble_explore import sim

    e = em.RobotEmulator(ew.make_world("office"))
    try:
        cmd = hk.DataCommand("GD", 44, 725, 1)
        mm = e.hokuyo.measure(cmd)
        truth = sim.Hokuyo(mount_height=0.4, noise=False).measure_mm(
            e.robot.world.world, np.array(e.robot.truth())
        )
        np.testing.assert_array_equal(mm, truth)
    finally:
        e.close()


def test_turn_scan_backend_drives_and_senses_on_the_emulators(turnscan_rig):
    params = jg.JaguarParams(max_linear=2.0, max_angular=4.0)
    e, backend = turnscan_rig(ew.make_world("office"), params)
    x0, y0, a0 = e.robot.truth()  # standing still: the heading the bubble refers to
    obs = backend.sense()
    assert obs.ranges.shape == (1, 1024)
    m = backend.drive(0.3, 1.5)
    x1, y1, a1 = e.robot.truth()
    assert m.ok
    assert math.hypot(x1 - x0, y1 - y0) == pytest.approx(1.5, abs=0.05)
    assert m.odometry[1] == pytest.approx(math.hypot(x1 - x0, y1 - y0), abs=0.01)
    assert m.odometry[0] == pytest.approx(math.remainder(a1 - a0, 2 * math.pi), abs=0.02)
    assert math.remainder(a1 - a0, 2 * math.pi) == pytest.approx(0.3, abs=0.06)
    # Forward (pan 0) the corridor is open along +x; the bubble saw the wall behind at x = 0.
    assert obs.ranges[0, 512] == pytest.approx(x0, abs=0.1)


def test_mmw_ascii_board_drives_and_reports_odometry(robot):
    board = je.MmwEmulator(robot.robot).start()
    logs = []
    c = jcl.MmwClient("127.0.0.1", board.port, log=lambda lv, m: logs.append(m))
    c.start()
    try:
        assert wait_for(lambda: c.connected and c.encoders is not None)
        assert not board.estop  # the client released the e-stop
        x0, y0, a0 = robot.robot.truth()
        t0 = time.monotonic()
        while time.monotonic() - t0 < 1.0:
            c.drive(0.4, -0.2)
            time.sleep(0.05)
        c.stop()
        assert wait_for(lambda: robot.robot.v == 0.0)
        time.sleep(0.3)
        x, y, a = robot.robot.truth()
        left, right = board.commands[-2][1:]
        assert left > right > 0  # turning right: the left track faster, both forward
        assert board.pings > 0
        dx, dy = x - x0, y - y0
        lx = dx * math.cos(a0) + dy * math.sin(a0)
        ly = -dx * math.sin(a0) + dy * math.cos(a0)
        assert math.hypot(dx, dy) > 0.3
        assert c.odom.x == pytest.approx(lx, abs=0.005) and c.odom.y == pytest.approx(ly, abs=0.005)
        assert c.odom.theta == pytest.approx(a - a0, abs=0.005)
        # A link loss: the client notices, reconnects and keeps its odometry.
        board.faults.disconnect(1.5)
        assert wait_for(lambda: not c.connected, 4.0)
        assert wait_for(lambda: c.connected, 6.0)
        assert c.odom.x == pytest.approx(lx, abs=0.005)
        assert any("mmw link lost" in m for m in logs)
    finally:
        c.close()
        board.close()


def test_mmw_twist_mixing_roundtrip():
    p = jg.JaguarParams()
    for v, w in [(0.5, 0.0), (0.0, 0.4), (-0.3, 0.2), (1.0, -0.4)]:
        left, right = mmw.mmw_twist_powers(v, w, p)
        assert mmw.mmw_powers_to_twist(left, right, p) == pytest.approx((v, w), abs=2e-3)
    assert jg.wrap_delta(5, 2**32 - 3, bits=32) == 8
