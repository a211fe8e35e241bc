"""Hardening of the device layer (issue 16, points 2 to 5), over 127.0.0.1.

- A STOP is obeyed whatever else arrives on the board's port (each UDP datagram decoded alone).
- Watchdogs: the emulated board, ``JaguarClient`` and ``turnscan.backend_from_clients`` stop the
  tracks within 0.5 s of host silence; ``close()`` repeats stop until the board confirms it, or 1 s.
- Receive threads survive raising callbacks and hostile PP parameters: link down, logged once,
  reconnected; readings the laser cannot report are errors.
- SCIP 2.0 as its specification (URG-04LX, C-42-03320B) words it: cluster count 00..99 with 00 as
  1 and the command echoed as received; TM0/TM1/TM2 states with status 02/04/03 and the time
  line; the optional ``;string`` (up to 16 characters) echoed; start and end steps 0..768 with
  status 01..05 for bad fields.

Times here come from the emulator's own clocks (when it decoded a packet, when its watchdog
fired); waits poll the emulated robot's state.
"""

import socket
import threading
import time

import numpy as np
import pytest
from _waits import wait_for
from bubble_explore.explorer.backends import turnscan
from bubble_explore.hardware import device_server as ds
from bubble_explore.hardware import emulated_world as ew
from bubble_explore.hardware import emulator as em
from bubble_explore.hardware import hokuyo as hk
from bubble_explore.hardware import hokuyo_emulator as he
from bubble_explore.hardware import jaguar as jg
from bubble_explore.hardware import jaguar_client as jcl

POISON = bytes.fromhex("5e02010006ff")  # a header claiming 255 data bytes, nothing after it


def drive_packet(v, params):
    fwd, turn = jg.twist_to_pwm(v, 0.0, params)
    return jg.pwm_all_packet(jg.drive_channels(fwd, turn))


# --- 16.2: STOP whatever else arrives ----------------------------------------------------------


@pytest.mark.parametrize("poison_from_host", [False, True])
def test_stop_is_obeyed_within_50_ms_after_a_poison_header(robot, poison_from_host):
    addr = ("127.0.0.1", robot.jaguar.port)
    host = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    other = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        host.sendto(jg.ack_packet(), addr)
        host.sendto(drive_packet(0.5, robot.robot.params), addr)
        assert wait_for(lambda: robot.robot.cmd[0] > 0.0)
        (host if poison_from_host else other).sendto(POISON, addr)
        sent = time.monotonic()
        host.sendto(jg.stop_packet(), addr)
        assert wait_for(lambda: robot.robot.cmd == (0.0, 0.0), 2.0), "STOP never decoded"
        t_stop, fwd, turn = robot.jaguar.commands[-1]
        assert (fwd, turn) == (jg.PWM_STOP, jg.PWM_STOP)
        assert t_stop - sent < 0.05
        assert robot.jaguar.stream.frames_dropped >= 1  # the poison was seen and skipped
    finally:
        host.close()
        other.close()


def test_pwm_values_outside_the_range_are_ignored(robot):
    addr = ("127.0.0.1", robot.jaguar.port)
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        bad = jg.encode_packet(jg.PWMCTRLALL, b"".join(
            v.to_bytes(2, "little", signed=True) for v in (-32768, -32768, -32768, -5, -5, -32768)
        ))  # fmt: skip
        s.sendto(bad, addr)
        s.sendto(jg.ack_packet(), addr)
        assert wait_for(lambda: robot.jaguar.acks >= 1)
    assert robot.jaguar.rejected == 1 and robot.robot.cmd == (0.0, 0.0)
    assert not robot.jaguar.commands


# --- 16.3: watchdogs and the confirmed stop ----------------------------------------------------


def test_the_board_stops_within_half_a_second_of_host_silence(robot):
    addr = ("127.0.0.1", robot.jaguar.port)
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.sendto(drive_packet(0.5, robot.robot.params), addr)
        assert wait_for(lambda: robot.robot.cmd[0] > 0.0)
        last_rx = robot.jaguar.last_host_rx
        assert wait_for(lambda: robot.robot.cmd == (0.0, 0.0), 5.0)
        stopped_at = time.monotonic()
    assert robot.jaguar.watchdog_stops == 1
    assert 0.5 <= stopped_at - last_rx
    assert stopped_at - last_rx < 0.5 + 0.25  # the watchdog, not something later


@pytest.mark.parametrize("through_backend", [False, True])
def test_client_watchdog_stops_when_the_host_goes_quiet(robot, through_backend):
    c = jcl.JaguarClient("127.0.0.1", robot.jaguar.port)
    hc = hk.HokuyoClient("127.0.0.1", robot.hokuyo.port)
    backend = turnscan.backend_from_clients(c, hc)
    c.start()
    try:
        assert wait_for(lambda: c.connected)
        (backend.command if through_backend else c.drive)(0.4, 0.0)  # one command, then silence
        assert wait_for(lambda: robot.robot.cmd[0] > 0.0)
        assert wait_for(lambda: robot.robot.cmd == (0.0, 0.0), 5.0)
        cmds = list(robot.jaguar.commands)
    finally:
        c.close()
    (t_drive, f0, _), (t_stop, f1, t1) = cmds[0], cmds[1]
    assert f0 != jg.PWM_STOP and (f1, t1) == (jg.PWM_STOP, jg.PWM_STOP)
    # The client's watchdog, not the board's.
    assert c.watchdog.stops == 1 and robot.jaguar.watchdog_stops == 0
    assert 0.5 <= t_stop - t_drive < 0.5 + 0.25


def test_close_repeats_stop_until_the_board_confirms_it(robot):
    robot.jaguar.faults = ds.Faults(loss=0.7, seed=5)  # most datagrams lost, both ways
    c = jcl.JaguarClient("127.0.0.1", robot.jaguar.port, link_timeout=5.0)
    c.start()
    assert wait_for(lambda: c.connected, 5.0)
    for _ in range(3):
        c.drive(0.4, 0.0)
    assert wait_for(lambda: robot.robot.cmd[0] > 0.0 or c.motor is not None, 5.0)
    c.drive(0.4, 0.0)
    assert c.close() is True
    assert robot.robot.cmd == (0.0, 0.0)


def test_no_drive_reaches_the_board_after_the_shutdown_stop(robot):
    """A drive from another thread (a ROS timer re-sending cmd_vel) while close() runs: once
    close() has begun every command the board gets is stop."""
    c = jcl.JaguarClient("127.0.0.1", robot.jaguar.port, link_timeout=5.0)
    c.start()
    assert wait_for(lambda: c.connected, 5.0)
    done = threading.Event()
    sent = []

    def keep_driving():
        while not done.is_set():
            sent.append(c.drive(0.3, 0.0))
            time.sleep(0.005)

    t = threading.Thread(target=keep_driving)
    t.start()
    try:
        assert wait_for(lambda: robot.robot.cmd[0] > 0.0, 5.0)
        t_close = time.monotonic()
        assert c.close() is True
        m = len(sent)
        assert wait_for(lambda: len(sent) > m + 10, 5.0)  # it kept driving after close()
    finally:
        done.set()
        t.join()
    assert set(sent[m:]) == {(jg.PWM_STOP, jg.PWM_STOP)}  # drive() after close(): stop
    late = [f for at, f, _ in robot.jaguar.commands if at > t_close]
    first_stop = late.index(jg.PWM_STOP)
    assert set(late[first_stop + 1 :]) <= {jg.PWM_STOP}, late[first_stop:]
    assert robot.robot.cmd == (0.0, 0.0)


def test_close_gives_up_after_a_second_without_a_board():
    board = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    board.bind(("127.0.0.1", 0))
    board.settimeout(0.02)
    got = []
    done = threading.Event()

    def listen():
        while not done.is_set():
            try:
                got.append(board.recv(2048))
            except socket.timeout:
                pass

    t = threading.Thread(target=listen, daemon=True)
    t.start()
    c = jcl.JaguarClient("127.0.0.1", board.getsockname()[1])
    c.start()
    t0 = time.monotonic()
    assert c.close() is False
    took = time.monotonic() - t0
    done.set()
    t.join()
    board.close()
    stops = sum(g == jg.stop_packet() for g in got)
    assert stops >= 3  # repeated, not sent once
    assert 1.0 <= took  # it tried for the whole second


# --- 16.4: threads that survive ----------------------------------------------------------------


def test_jaguar_thread_survives_a_raising_callback(robot):
    logs = []
    calls = {"n": 0}

    def on_odometry(*_):
        calls["n"] += 1
        if calls["n"] == 3:
            raise RuntimeError("user code broke")

    c = jcl.JaguarClient(
        "127.0.0.1", robot.jaguar.port, link_timeout=0.5, log=lambda lv, m: logs.append((lv, m))
    )
    c.on_odometry = on_odometry
    c.start()
    try:
        assert wait_for(lambda: calls["n"] >= 3)
        assert wait_for(lambda: not c.connected, 2.0) or c.reconnects >= 1  # marked down
        assert wait_for(lambda: c.connected and calls["n"] > 10, 5.0)  # and back up
        assert c.link.alive and c.reconnects == 1
    finally:
        c.close()
    errors = [m for lv, m in logs if lv == "error"]
    assert len(errors) == 1 and "user code broke" in errors[0]
    stops = [f for _, f, _ in robot.jaguar.commands]
    assert jg.PWM_STOP in stops  # the link-loss stop fired


def test_a_callback_that_always_raises_is_logged_once():
    e = em.RobotEmulator(ew.room()).start()
    logs = []
    c = jcl.JaguarClient("127.0.0.1", e.jaguar.port, log=lambda lv, m: logs.append((lv, m)))
    c.on_odometry = lambda *a: 1 / 0
    c.start()
    try:
        assert wait_for(lambda: c.link.errors >= 3, 10.0)
        assert c.link.alive
    finally:
        c.close()
        e.close()
    assert sum(lv == "error" for lv, _ in logs) == 1


class _HostilePP(he.HokuyoEmulator):
    """An emulated laser whose PP reply carries ``bad`` until ``bad`` is cleared."""

    bad: dict = {}

    def _reply(self, conn, line, state):
        if line == b"PP" and self.bad:
            info = {**self.params.pp_info(), **self.bad}
            self._send(conn, hk.encode_info_reply(line, info))
        else:
            super()._reply(conn, line, state)


@pytest.mark.parametrize("bad", [{"ARES": "0"}, {"SCAN": "0"}, {"DMAX": "-1"}, {"AMAX": "9"}])
def test_hostile_pp_parameters_are_refused_and_the_client_recovers(bad):
    robot = ew.EmulatedRobot(ew.room())
    laser = _HostilePP(robot).start()
    laser.bad = dict(bad)
    logs = []
    c = hk.HokuyoClient("127.0.0.1", laser.port, backoff_max=0.2, log=lambda lv, m: logs.append(m))
    scans = []
    c.on_scan = lambda s, t: scans.append(s)
    c.start()
    try:
        assert wait_for(lambda: c.link.errors >= 3, 10.0)
        assert c.link.alive and not c.connected and not scans
        lost = [m for m in logs if "hokuyo link lost" in m]
        assert len(lost) == 1 and list(bad)[0] in lost[0]  # once, naming the parameter
        laser.bad = {}
        assert wait_for(lambda: len(scans) >= 2, 10.0)  # reconnected
    finally:
        c.close()
        laser.close()


def test_hokuyo_thread_survives_a_raising_callback(robot):
    logs = []
    n = {"calls": 0}

    def on_scan(scan, taken):
        n["calls"] += 1
        if n["calls"] == 2:
            raise ZeroDivisionError("in the user's callback")

    c = hk.HokuyoClient("127.0.0.1", robot.hokuyo.port, log=lambda lv, m: logs.append(m))
    c.on_scan = on_scan
    c.start()
    try:
        assert wait_for(lambda: n["calls"] >= 5, 10.0)
        assert c.link.alive and c.connects == 2  # reconnected after the failure
    finally:
        c.close()
    assert sum("ZeroDivisionError" in m for m in logs) == 1


def test_readings_the_laser_cannot_report_are_errors():
    p = hk.HokuyoParams()
    cmd = hk.DataCommand("GD", 44, 47, 1)
    raw = hk.encode_scan_reply(cmd, "00", 10, [1000, 113000, 5600, 5601])
    scan = hk.to_laser_scan(hk.parse_reply(raw, cmd), p)
    assert scan.out_of_range == 2
    np.testing.assert_array_equal(scan.ranges_mm, [1000, hk.ERROR_CODE, 5600, hk.ERROR_CODE])
    r = hk.ranges_for_exploration(scan.ranges, scan.range_min, scan.range_max)
    assert r[0] == pytest.approx(1.0) and np.isnan(r[1]) and np.isnan(r[3])


def test_parameters_are_validated():
    for bad in ({"ares": 0}, {"scan_rpm": 0}, {"dmax": -1}, {"dmin": 6000}, {"amin": 800}):
        with pytest.raises(ValueError):
            hk.HokuyoParams(**bad)
    with pytest.raises(ValueError, match="cluster"):
        hk.HokuyoClient("127.0.0.1", 1, cluster=100)
    with pytest.raises(ValueError, match="command_timeout"):
        jcl.JaguarClient("127.0.0.1", 1, command_timeout=0)
    with pytest.raises(ValueError, match="backoff"):
        jcl.JaguarClient("127.0.0.1", 1, backoff_min=-1)


def test_emulators_drop_overlong_lines(robot):
    s = Sock(robot.hokuyo.port)
    try:
        s.sendall(b"A" * 200_000)  # no LF: the emulator keeps at most MAX_LINE bytes of it
        s.sendall(b"\nVV\n")
        rep = hk.parse_reply(scip(s, b""))
    finally:
        s.close()
    assert rep.echo == b"VV" and robot.hokuyo.lines_dropped == 1


# --- 16.5: SCIP 2.0 as specified ---------------------------------------------------------------


def scip(sock, cmd: bytes, timeout=3.0) -> bytes:
    if cmd:
        sock.sendall(cmd)
    buf = getattr(sock, "_rest", b"")
    t0 = time.monotonic()
    while b"\n\n" not in buf and time.monotonic() - t0 < timeout:
        buf += sock.recv(8192)
    i = buf.index(b"\n\n") + 2
    sock._rest = buf[i:]
    return buf[:i]


class Sock:
    """A socket that keeps what follows a reply (``scip`` reads one reply at a time)."""

    def __init__(self, port):
        self.s = socket.create_connection(("127.0.0.1", port), timeout=3.0)
        self._rest = b""

    def sendall(self, b):
        self.s.sendall(b)

    def recv(self, n):
        return self.s.recv(n)

    def close(self):
        self.s.close()


@pytest.fixture
def laser(robot):
    s = Sock(robot.hokuyo.port)
    yield s
    s.close()


def status_of(sock, cmd: bytes):
    raw = scip(sock, cmd)
    lines = raw.split(b"\n")
    assert lines[0] == cmd.rstrip(b"\n"), "the echo is the command as received"
    assert hk.checksum(lines[1][:2]) == lines[1][2]
    return lines[1][:2].decode()


def test_cluster_count_00_is_1_and_the_echo_is_as_received(laser):
    assert status_of(laser, b"BM\n") == "00"
    raw = scip(laser, b"GD0044072500\n")
    assert raw.split(b"\n")[0] == b"GD0044072500"
    rep = hk.parse_reply(raw, hk.DataCommand("GD", 44, 725, 0))
    assert rep.status == "00" and len(rep.ranges) == 682  # one value per step
    one = hk.parse_reply(scip(laser, b"GD0044072501\n"), hk.DataCommand("GD", 44, 725, 1))
    np.testing.assert_array_equal(rep.ranges, one.ranges)  # the robot stands still
    assert status_of(laser, b"MD0044072500001\n") == "00"
    streamed = scip(laser, b"")
    assert streamed.split(b"\n")[0] == b"MD0044072500000"  # remaining scans, cluster as sent
    assert len(hk.parse_reply(streamed).ranges) == 682


def test_tm_states_and_status_codes(laser):
    assert status_of(laser, b"TM1\n") == "04"  # time requested, adjust mode off
    assert status_of(laser, b"TM2\n") == "03"  # adjust mode off while already off
    assert status_of(laser, b"BM\n") == "00"
    assert status_of(laser, b"TM0\n") == "00"
    assert status_of(laser, b"TM0\n") == "02"  # adjust mode on while already on
    # In adjust mode the laser is off and other commands are not accepted.
    assert status_of(laser, b"BM\n") != "00"
    assert status_of(laser, b"GD0044072501\n") not in ("00", "99")
    t = []
    for _ in range(2):
        raw = scip(laser, b"TM1\n")
        lines = raw[:-2].split(b"\n")
        assert lines[:2] == [b"TM1", b"00P"] and len(lines) == 3 and len(lines[2]) == 5
        assert hk.checksum(lines[2][:4]) == lines[2][4]
        rep = hk.parse_reply(raw)
        assert rep.timestamp == hk.decode_value(lines[2][:4])
        t.append(rep.timestamp)
        time.sleep(0.02)
    assert t[1] > t[0]  # the sensor's timer, in ms
    assert status_of(laser, b"TM3\n") == "01"  # invalid control code
    assert status_of(laser, b"TM2\n") == "00"
    assert status_of(laser, b"TM2\n") == "03"
    assert status_of(laser, b"II\n") == "00"  # out of adjust mode: commands again
    assert hk.parse_reply(scip(laser, b"II\n")).info["LASR"] == "OFF"  # TM0 switched it off


def test_the_string_after_a_command_is_echoed(laser):
    assert status_of(laser, b"BM;laser-on\n") == "00"
    raw = scip(laser, b"GD0044072501;scan42\n")
    assert raw.split(b"\n")[0] == b"GD0044072501;scan42"
    rep = hk.parse_reply(raw, hk.DataCommand("GD", 44, 725, 1, tag="scan42"))
    assert rep.ok and len(rep.ranges) == 682 and rep.command.tag == "scan42"
    assert status_of(laser, b"VV;0123456789abcdef\n") == "00"  # 16 characters
    assert status_of(laser, b"VV;0123456789abcdefg\n") != "00"  # 17: too long
    assert status_of(laser, b"MD0044072501001;stream\n") == "00"
    assert scip(laser, b"").split(b"\n")[0] == b"MD0044072501000;stream"


def test_start_and_end_steps_of_the_urg04lx(laser):
    assert status_of(laser, b"BM\n") == "00"
    raw = scip(laser, b"GD0000076801\n")  # the whole 0..768
    rep = hk.parse_reply(raw, hk.DataCommand("GD", 0, 768, 1))
    assert rep.status == "00" and len(rep.ranges) == 769
    p = hk.HokuyoParams()
    outside = np.r_[0 : p.amin, p.amax + 1 : 769]
    assert np.all(rep.ranges[outside] < p.dmin)  # not measured there: error codes
    assert np.any(rep.ranges[p.amin : p.amax + 1] >= p.dmin)
    assert status_of(laser, b"GD0000076901\n") == "04"  # end step out of range
    assert status_of(laser, b"GD0100005001\n") == "05"  # end smaller than start
    assert status_of(laser, b"GD00x0072501\n") == "01"
    assert status_of(laser, b"GD00440x2501\n") == "02"
    assert status_of(laser, b"GD004407250x\n") == "03"
    assert status_of(laser, b"MD0044072501x00\n") == "06"
    assert status_of(laser, b"MD00440725010x0\n") == "07"


def test_a_client_asking_for_the_whole_range_with_cluster_00(robot):
    scans = []
    c = hk.HokuyoClient("127.0.0.1", robot.hokuyo.port, mode="GD", start=0, end=768, cluster=0)
    c.on_scan = lambda s, t: scans.append(s)
    c.start()
    try:
        assert wait_for(lambda: len(scans) >= 2, 10.0)
    finally:
        c.close()
    s = scans[-1]
    assert len(s.ranges) == 769
    assert s.angle_increment == pytest.approx(2 * np.pi / 1024)
    assert s.angle_min == pytest.approx((0 - 384) * 2 * np.pi / 1024)


# --- 16.8: a port is chosen by the process that binds it -----------------------------------------


def test_announced_port_waits_for_the_binding_process():
    from bubble_explore.hardware.address import announced_port

    params = {}
    waits = []

    def wait(s):
        waits.append(s)
        if len(waits) == 3:  # the emulator binds and announces while the node waits
            params["/emulator/robot_0/jaguar_port"] = 45678
        return False

    got = announced_port(0, "/emulator/robot_0/jaguar_port", params.get, wait)
    assert got == 45678 and len(waits) == 3
    assert announced_port(10001, "", params.get, wait) == 10001  # a fixed port: no wait
    with pytest.raises(ValueError, match="port_param"):
        announced_port(0, "", params.get, wait)
    with pytest.raises(ValueError, match="port"):
        announced_port(70000, "", params.get, wait)
    with pytest.raises(TimeoutError, match="/nowhere"):
        announced_port(0, "/nowhere", params.get, lambda s: False, timeout=0.3)
    params["/bad"] = "x"
    with pytest.raises(ValueError, match="/bad"):
        announced_port(0, "/bad", params.get, wait)
