"""Clients of the Jaguar's two motion boards, with the same face (``drive``, ``stop``, ``odom``,
``connected``, ``on_odometry``): :class:`JaguarClient` for the V2 board over UDP, :class:`MmwClient`
for the ASCII board over TCP. Both keep the link alive, detect its loss and reconnect with back-off
(their receive thread is :class:`~bubble_explore.hardware.link.LinkThread`), and stop the tracks
when commands stop coming (:class:`~bubble_explore.hardware.link.CommandWatchdog`).
"""

from __future__ import annotations

import math
import socket
import threading
import time

from bubble_explore.hardware.address import device_address
from bubble_explore.hardware.jaguar import (
    CUSTOM_SENSOR,
    FORWARD_CHANNEL,
    MOTOR_SENSOR,
    PWM_STOP,
    SYSTEM,
    TURN_CHANNEL,
    FrameError,
    JaguarParams,
    MotorSensor,
    Packet,
    PacketStream,
    TrackEncoders,
    TrackOdometry,
    ack_packet,
    decode_custom_sensor,
    decode_motor_sensor,
    drive_channels,
    pwm_all_packet,
    stop_packet,
    twist_to_pwm,
)
from bubble_explore.hardware.link import CommandWatchdog, LinkThread
from bubble_explore.hardware.mmw import (
    MMW_PING,
    MMW_RELEASE,
    MMW_STOP,
    mmw_twist_command,
    mmw_twist_powers,
    parse_mmw_line,
)


def _check_seconds(name: str, value, low: float = 0.0, high: float = 3600.0) -> float:
    if not (isinstance(value, (int, float)) and math.isfinite(value) and low < value <= high):
        raise ValueError(f"{name} must be in ({low}, {high}] s, got {value!r}")
    return float(value)


class _BoardClient:
    """What both board clients hold: the robot's address and constants, the receive thread, the
    command watchdog, the odometry from the track encoders and the link's state."""

    def __init__(self, name, host, port, params, link_timeout, backoff_min, backoff_max, log,
                 command_timeout, bits=16):  # fmt: skip
        self.addr = device_address(host, port, "robot")
        self.params = params or JaguarParams()
        self.link_timeout = _check_seconds("link_timeout", link_timeout)
        self.log = log or (lambda level, msg: None)
        self.link = LinkThread(f"{name}-rx", self.log, backoff_min, backoff_max)
        self.backoff_min, self.backoff_max = self.link.backoff_min, self.link.backoff_max
        self.watchdog = CommandWatchdog(
            _check_seconds("command_timeout", command_timeout), self.log, name
        )
        self.odom = TrackOdometry(self.params, bits=bits)
        self.last_rx: float | None = None
        self.connected = False
        self.reconnects = 0
        self.on_odometry = None  # callback(x, y, theta, v, w, stamp)
        self._lock = threading.Lock()
        self._sock: socket.socket | None = None
        # set once close() begins: drive() then sends stop, so no command from another thread
        # (a ROS timer, a late callback) can follow the shutdown stop
        self.closing = False
        self._cmd_lock = threading.Lock()

    def _closing(self) -> None:
        with self._cmd_lock:  # a drive() already sending finishes before the stops start
            self.closing = True


class JaguarClient(_BoardClient):
    """UDP client for the V2 board: keep-alive, odometry, link-loss detection and back-off.

    The host speaks first (an ACK); the board then streams to the last sender. The client ACKs
    every MOTOR_SENSOR and every system ACK/URGENT/SKIP. ``link_timeout`` seconds without a valid
    packet is a lost link: the client sends stop, logs, and re-sends ACKs with exponential
    back-off (``backoff_min`` doubling to ``backoff_max``) until the board answers.

    Watchdog: ``command_timeout`` seconds after the last non-zero :meth:`drive` the client sends
    stop itself, so a host that goes quiet (a hung planner, a dead node) cannot leave the tracks
    running. :meth:`close` repeats stop until the board reports its drive outputs at stop (a
    MOTOR_SENSOR after the stop with ch3 = ch4 = 16384) or ``stop_wait`` seconds pass.

    A raising ``on_odometry`` callback (or any other failure in the receive loop) marks the link
    down, is logged once and the client reconnects; the thread never dies of it.

    ``host`` has no default: the robot's address is passed in by a person (PROTOCOLS.md).
    """

    def __init__(
        self,
        host: str,
        port: int,
        params: JaguarParams | None = None,
        link_timeout: float = 2.0,
        backoff_min: float = 0.1,
        backoff_max: float = 1.0,
        log=None,
        command_timeout: float = 0.5,
        stop_wait: float = 1.0,
    ):
        super().__init__("jaguar", host, port, params, link_timeout, backoff_min, backoff_max, log,
                         command_timeout)  # fmt: skip
        self.stop_wait = _check_seconds("stop_wait", stop_wait)
        self.stream = PacketStream()
        self.encoders: TrackEncoders | None = None
        self.motor: MotorSensor | None = None
        self.motor_rx: float | None = None  # arrival time of the last MOTOR_SENSOR

    def start(self) -> None:
        self._open()
        self.link.start(self._run)

    def close(self) -> bool:
        """Stop the tracks (confirmed, see the class docstring), then end the thread.
        Returns whether the board confirmed the stop. From here on :meth:`drive` sends stop."""
        self._closing()
        confirmed = self.stop_confirmed(self.stop_wait) if self._sock else False
        if not confirmed and self._sock:
            self.log("warn", f"jaguar stop not confirmed within {self.stop_wait:.1f} s")
        self.link.close(timeout=2.0)
        if self._sock:
            self._sock.close()
            self._sock = None
        return confirmed

    def stop_confirmed(self, timeout: float = 1.0) -> bool:
        """Send stop every 50 ms until a MOTOR_SENSOR that arrived after the first one reports
        the drive channels at stop, or ``timeout`` seconds pass."""
        t0 = time.monotonic()
        self.watchdog.commanded(False)
        while True:
            self._send(stop_packet())
            m, at = self.motor, self.motor_rx
            if (
                m is not None
                and at is not None
                and at > t0
                and m.pwm[FORWARD_CHANNEL] == PWM_STOP
                and m.pwm[TURN_CHANNEL] == PWM_STOP
            ):
                return True
            if time.monotonic() - t0 >= timeout or not self.link.alive:
                return False
            time.sleep(0.05)

    def _open(self) -> None:
        if self._sock:
            self._sock.close()
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        sock.settimeout(0.05)
        self._sock = sock
        self._send(ack_packet())

    def _send(self, data: bytes) -> None:
        try:
            if self._sock:
                self._sock.sendto(data, self.addr)
        except OSError as e:
            self.log("warn", f"jaguar send failed: {e}")

    def drive(self, v: float, w: float) -> tuple[int, int]:
        """Send a clamped PWMCTRLALL drive command; returns the (forward, turn) values sent.
        Once :meth:`close` has begun: stop."""
        with self._cmd_lock:
            if self.closing:
                self.stop()
                return PWM_STOP, PWM_STOP
            fwd, turn = twist_to_pwm(v, w, self.params)
            self.watchdog.commanded(fwd != PWM_STOP or turn != PWM_STOP)
            self._send(pwm_all_packet(drive_channels(fwd, turn)))
        return fwd, turn

    def stop(self) -> None:
        self.watchdog.commanded(False)
        self._send(stop_packet())

    def _handle(self, pkt: Packet, now: float) -> None:
        if pkt.type == SYSTEM and pkt.data[:1] in (b"\x01", b"\x02", b"\x03"):
            self._send(ack_packet())
        elif pkt.type == MOTOR_SENSOR:
            self._send(ack_packet())
            try:
                self.motor = decode_motor_sensor(pkt)
                self.motor_rx = now
            except FrameError:
                self.stream.frames_dropped += 1
        elif pkt.type == CUSTOM_SENSOR:
            try:
                enc = decode_custom_sensor(pkt)
            except FrameError:
                self.stream.frames_dropped += 1
                return
            with self._lock:
                self.encoders = enc
                x, y, th = self.odom.update(enc.left_pos, enc.right_pos, now)
                v, w = self.odom.v, self.odom.w
            self.link.call(self.on_odometry, x, y, th, v, w, now)

    def _run(self) -> None:
        backoff = self.backoff_min
        next_retry = time.monotonic()
        lost_since = time.monotonic()
        hold_until = 0.0  # after a failure the link stays down for the back-off
        quiet = False  # the last failure repeated an earlier one: no "link up" line either
        up_since = None
        while not self.link.stopping.is_set():
            try:
                data, _ = self._sock.recvfrom(2048)
            except socket.timeout:
                data = None
            except (OSError, AttributeError):
                data = None
                time.sleep(0.05)
            now = time.monotonic()
            if self.watchdog.expired(now):
                self._send(stop_packet())
            failed = False
            if data and now >= hold_until:
                pkts = self.stream.feed(data, datagram=True)
                if pkts:
                    if not self.connected:
                        if not quiet:
                            self.log("info", f"jaguar link up ({self.addr[0]}:{self.addr[1]})")
                        if self.last_rx is not None:
                            self.reconnects += 1
                        up_since = now
                    self.connected = True
                    self.last_rx = now
                for pkt in pkts:
                    try:
                        self._handle(pkt, now)
                    except Exception as e:  # a raising callback: link down, logged once
                        quiet = not self.link.failed("jaguar", e.__cause__ or e)
                        failed = True
                        break
            if up_since is not None and now - up_since > self.link_timeout:
                self.link.recovered()  # up and well for a while: log the next failure again
                backoff, quiet, up_since = self.backoff_min, False, None
            silent = self.connected and now - self.last_rx > self.link_timeout
            if failed or silent:
                if silent:
                    gap = now - self.last_rx
                    self.log("warn", f"jaguar link lost: {gap:.1f} s of silence; stop")
                self.connected = False
                up_since = None
                lost_since = now
                self.stop()
                next_retry = now
                if failed:
                    hold_until = now + backoff
                    backoff = min(self.backoff_max, backoff * 2.0)
            if not self.connected and now >= next_retry:
                # Reconnect: an ACK, so the board streams to us again; a fresh socket now and
                # then in case ours went bad (the board streams to whoever spoke last).
                if now - lost_since > 10.0 * self.backoff_max:
                    self._open()
                    lost_since = now
                else:
                    self._send(ack_packet())
                next_retry = now + backoff
                backoff = min(self.backoff_max, backoff * 2.0)


class MmwClient(_BoardClient):
    """TCP client for the ASCII board (later Jaguar 4x4): the same face as :class:`JaguarClient`
    (``drive``, ``stop``, ``odom``, ``connected``, ``on_odometry``), so jaguar_base can use either.

    Releases the e-stop (``MMW !MG``) on connect, sends ``PING`` every ``ping_period`` s, drives
    with ``MMW !M <l> <r>`` (right inverted), and integrates odometry from the ``MM0 C=l:r``
    encoder lines (32-bit counts; the right count runs backwards when driving forward).
    ``link_timeout`` s without a valid feedback line is a lost link: close, reconnect with
    exponential back-off. Malformed lines are counted (``lines_dropped``) and ignored.
    """

    def __init__(
        self,
        host: str,
        port: int,
        params: JaguarParams | None = None,
        link_timeout: float = 2.0,
        backoff_min: float = 0.1,
        backoff_max: float = 2.0,
        ping_period: float = 0.2,
        log=None,
        command_timeout: float = 0.5,
    ):
        super().__init__("mmw", host, port, params, link_timeout, backoff_min, backoff_max, log,
                         command_timeout, bits=32)  # fmt: skip
        self.ping_period = _check_seconds("ping_period", ping_period)
        self.encoders: tuple[int, int] | None = None
        self.lines_ok = 0
        self.lines_dropped = 0

    def start(self) -> None:
        self.link.start(lambda: self.link.sessions(self._session, "mmw"))

    def close(self) -> None:
        self._closing()  # from here on drive() sends stop
        self.stop()  # TCP: delivered, or the connection is gone (the board stops on EOF)
        self.link.close(timeout=3.0)

    def _send(self, data: bytes) -> None:
        sock = self._sock
        if sock is None:
            return
        try:
            with self._lock:
                sock.sendall(data)
        except OSError as e:
            self.log("warn", f"mmw send failed: {e}")

    def drive(self, v: float, w: float):
        with self._cmd_lock:
            if self.closing:
                self.stop()
                return (0, 0)
            powers = mmw_twist_powers(v, w, self.params)
            self.watchdog.commanded(powers != (0, 0))
            self._send(mmw_twist_command(v, w, self.params))
        return powers

    def stop(self) -> None:
        self.watchdog.commanded(False)
        self._send(MMW_STOP)

    def _line(self, raw: bytes, now: float) -> None:
        try:
            fb = parse_mmw_line(raw)
        except FrameError:
            self.lines_dropped += 1
            return
        self.lines_ok += 1
        self.last_rx = now
        if fb.key == "C" and len(fb.values) == 2:
            left, right = fb.values[0], -fb.values[1]
            self.encoders = (left, right)
            x, y, th = self.odom.update(left & 0xFFFFFFFF, right & 0xFFFFFFFF, now)
            self.link.call(self.on_odometry, x, y, th, self.odom.v, self.odom.w, now)

    def _session(self) -> None:
        sock = socket.create_connection(self.addr, timeout=1.0)
        sock.settimeout(0.05)
        self._sock = sock
        buf = bytearray()
        try:
            self._send(MMW_RELEASE)
            start = time.monotonic()
            next_ping = start
            while not self.link.stopping.is_set():
                now = time.monotonic()
                if self.watchdog.expired(now):
                    self._send(MMW_STOP)
                if now >= next_ping:
                    self._send(MMW_PING)
                    next_ping = now + self.ping_period
                try:
                    data = sock.recv(4096)
                    if not data:
                        raise ConnectionError("board closed the connection")
                    buf += data
                except socket.timeout:
                    pass
                while b"\n" in buf:
                    i = buf.index(b"\n")
                    line = bytes(buf[:i])
                    del buf[: i + 1]
                    if line.strip():
                        self._line(line, time.monotonic())
                if len(buf) > 4096:
                    buf.clear()
                    self.lines_dropped += 1
                now = time.monotonic()
                if self.last_rx is not None and self.last_rx > start:
                    if not self.connected:
                        self.connected = True
                        self.link.recovered()
                        self.log("info", f"mmw link up ({self.addr[0]}:{self.addr[1]})")
                    if now - self.last_rx > self.link_timeout:
                        raise TimeoutError(f"{self.link_timeout} s without feedback")
                elif now - start > self.link_timeout:
                    raise TimeoutError("no feedback from the board")
        finally:
            if self.connected:
                self.reconnects += 1
            self.connected = False
            try:
                sock.sendall(MMW_STOP)
            except OSError:
                pass
            sock.close()
            self._sock = None
