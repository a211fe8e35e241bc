"""Loopback emulators of the Jaguar V2 motion board (UDP) and the Hokuyo URG-04LX (TCP SCIP 2.0),
driven by one simulated robot in a simulated world.

Their bytes follow the real devices' framing (the Hokuyo's GD reply is byte-for-byte the layout of
the real capture; see tests). They listen on 127.0.0.1 unless told otherwise, and take faults:
packet loss, corruption, delay, and a disconnect for a given time.

Worlds: any ``bubble_explore.sim`` world (``office``, ``flat``, ...) through its ray caster, or the
built-in 2D :class:`WallWorld` (``room``) that needs nothing but numpy.
"""

from __future__ import annotations

import heapq
import math
import random
import socket
import threading
import time
from collections import deque
from dataclasses import dataclass, field

import numpy as np

from bubble_explore.hardware import hokuyo as hk
from bubble_explore.hardware import jaguar as jg

LOOPBACK = "127.0.0.1"


# --- worlds ------------------------------------------------------------------------------------


class WallWorld:
    """A flat 2D world of wall segments (N, 2, 2), for the emulator without the 3D simulator."""

    def __init__(self, segments, name: str = "walls", starts=((0.0, 0.0, 0.0),)):
        seg = np.asarray(segments, dtype=float)
        if seg.ndim != 3 or seg.shape[1:] != (2, 2):
            raise ValueError(f"segments must have shape (N, 2, 2), got {seg.shape}")
        self.segments = seg
        self.name = name
        self.starts = [tuple(s) for s in starts]

    def scan(self, pose, angles, max_range: float, height: float = 0.0) -> np.ndarray:
        """Ranges along ``angles`` (world frame offsets from pose heading); +inf = no hit."""
        x, y, th = pose
        a = th + np.asarray(angles, dtype=float)
        d = np.stack([np.cos(a), np.sin(a)], axis=1)[:, None, :]  # (R, 1, 2)
        p0 = self.segments[None, :, 0, :]
        e = self.segments[None, :, 1, :] - p0
        w = p0 - np.array([x, y])
        den = d[..., 0] * e[..., 1] - d[..., 1] * e[..., 0]
        with np.errstate(divide="ignore", invalid="ignore"):
            t = (w[..., 0] * e[..., 1] - w[..., 1] * e[..., 0]) / den
            u = (w[..., 0] * d[..., 1] - w[..., 1] * d[..., 0]) / den
        ok = (np.abs(den) > 1e-12) & (t > 0) & (u >= 0) & (u <= 1)
        t = np.where(ok, t, np.inf).min(axis=1)
        t[t > max_range] = np.inf
        return t

    def collides(self, x: float, y: float, radius: float) -> bool:
        p = np.array([x, y])
        a, b = self.segments[:, 0], self.segments[:, 1]
        ab = b - a
        s = np.clip(
            np.einsum("ij,ij->i", p - a, ab) / np.maximum(np.einsum("ij,ij->i", ab, ab), 1e-12),
            0,
            1,
        )
        dist = np.linalg.norm(a + s[:, None] * ab - p, axis=1)
        return bool((dist < radius).any())


def room(size: float = 10.0) -> WallWorld:
    """A square room of side ``size`` centred on the origin, with a pillar off-centre."""
    h = size / 2
    c = [(-h, -h), (h, -h), (h, h), (-h, h)]
    segs = [(c[i], c[(i + 1) % 4]) for i in range(4)]
    px, py, r = 0.3 * size, 0.2 * size, 0.4
    pc = [(px - r, py - r), (px + r, py - r), (px + r, py + r), (px - r, py + r)]
    segs += [(pc[i], pc[(i + 1) % 4]) for i in range(4)]
    return WallWorld(
        segs,
        name="room",
        starts=[(-0.25 * size, 0.0, 0.0), (0.0, -0.25 * size, 0.0), (0.0, 0.25 * size, 0.0)],
    )


class SimWorld:
    """Adapter: a ``bubble_explore.sim.World`` (3D mesh) seen by a horizontal 2D laser."""

    def __init__(self, world):
        self.world = world
        self.name = world.name
        self.starts = list(world.starts)
        self._hokuyo = None

    def scan(self, pose, angles, max_range: float, height: float = 0.4) -> np.ndarray:
        x, y, th = pose
        z = float(np.asarray(self.world.height(x, y))) + height
        a = th + np.asarray(angles, dtype=float)
        dirs = np.stack([np.cos(a), np.sin(a), np.zeros_like(a)], axis=1)
        return np.asarray(self.world.raycast(np.array([x, y, z]), dirs, max_range), dtype=float)

    def collides(self, x: float, y: float, radius: float) -> bool:
        if bool(np.asarray(self.world.collides(x, y, radius))):
            return True
        return float(np.asarray(self.world.slope(x, y))) > self.world.max_slope

    def measure_mm(self, pose, mount_height: float, noise: bool, seed: int) -> np.ndarray:
        """(682,) URG-04LX readings (mm or error codes) from ``bubble_explore.sim.Hokuyo``, the
        model the pure-Python runs use; one seeded generator per emulator."""
        if self._hokuyo is None or self._hokuyo.mount_height != mount_height:
            from bubble_explore import sim

            self._hokuyo = sim.Hokuyo(mount_height=mount_height, seed=seed, noise=noise)
        return self._hokuyo.measure_mm(self.world, np.asarray(pose, dtype=float))


def make_world(name: str, seed: int = 0):
    """``room`` (built in) or any ``bubble_explore.sim`` world generator by name."""
    if name == "room":
        return room()
    try:
        from bubble_explore import sim
    except ImportError as e:  # the simulator is part of the package; fail loudly
        raise ValueError(f"world {name!r} needs bubble_explore.sim: {e}") from e
    gens = sim.GENERATORS
    if name not in gens:
        raise ValueError(f"world must be 'room' or one of {sorted(gens)}, got {name!r}")
    gen = gens[name]
    try:
        world = gen(seed=seed)
    except TypeError:
        world = gen()
    return SimWorld(world)


# --- the simulated robot -----------------------------------------------------------------------


class EmulatedRobot:
    """A tracked base moving kinematically (unicycle) at the commanded twist, with encoders.

    The track encoders count the tracks' travel exactly (``encoder_noise`` adds Gaussian count
    noise, seeded), so odometry from them reproduces the true pose up to quantisation. It stops at
    obstacles (a disc of ``radius``); blocked, the tracks do not turn.
    """

    def __init__(
        self,
        world,
        pose=None,
        params: jg.JaguarParams | None = None,
        radius: float = 0.26,  # half the Jaguar's 0.52 m width (as bubble_explore.config)
        encoder_noise: float = 0.0,
        seed: int = 0,
        laser_offset=(0.0, 0.0, 0.4),
    ):
        self.world = world
        self.params = params or jg.JaguarParams()
        self.radius = radius
        self.pose = np.array(pose if pose is not None else world.starts[0], dtype=float)
        self.cmd = (0.0, 0.0)
        self.cmd_time = 0.0
        self.v = self.w = 0.0
        self.enc = np.zeros(2)  # track travel in counts (float)
        self.encoder_noise = encoder_noise
        self.rng = np.random.default_rng(seed)
        self.laser_offset = tuple(float(v) for v in laser_offset)
        self.lock = threading.Lock()
        self.t = 0.0
        self.blocked = False

    def set_command(self, v: float, w: float) -> None:
        with self.lock:
            self.cmd = jg.clamp_twist(v, w, self.params)

    def step(self, dt: float) -> None:
        with self.lock:
            v, w = self.cmd
            x, y, th = self.pose
            if abs(w) > 1e-12:
                nx = x + v / w * (math.sin(th + w * dt) - math.sin(th))
                ny = y - v / w * (math.cos(th + w * dt) - math.cos(th))
            else:
                nx, ny = x + v * dt * math.cos(th), y + v * dt * math.sin(th)
            self.blocked = abs(v) > 0 and self.world.collides(nx, ny, self.radius)
            if self.blocked:
                nx, ny, v = x, y, 0.0
            self.pose = np.array([nx, ny, math.atan2(math.sin(th + w * dt), math.cos(th + w * dt))])
            self.v, self.w = v, w
            half = 0.5 * self.params.track
            travel = (
                np.array([(v - w * half) * dt, (v + w * half) * dt]) / self.params.metres_per_count
            )
            if self.encoder_noise > 0:
                travel += self.rng.normal(0.0, self.encoder_noise, 2) * np.abs(travel)
            self.enc += travel
            self.t += dt

    def encoders(self) -> jg.TrackEncoders:
        p = self.params
        with self.lock:
            left = int(round(p.left_sign * self.enc[0])) & 0xFFFF
            right = int(round(p.right_sign * self.enc[1])) & 0xFFFF
            half = 0.5 * p.track
            vl = (self.v - self.w * half) / p.metres_per_count
            vr = (self.v + self.w * half) / p.metres_per_count
        return jg.TrackEncoders(
            left,
            min(int(abs(vl)), 0xFFFF),
            int(vl < 0),
            right,
            min(int(abs(vr)), 0xFFFF),
            int(vr < 0),
        )

    def truth(self) -> tuple[float, float, float]:
        with self.lock:
            return tuple(float(v) for v in self.pose)

    def laser_pose(self) -> tuple[float, float, float]:
        x, y, th = self.truth()
        ox, oy, _ = self.laser_offset
        return (
            x + ox * math.cos(th) - oy * math.sin(th),
            y + ox * math.sin(th) + oy * math.cos(th),
            th,
        )


# --- fault injection ---------------------------------------------------------------------------


@dataclass
class Faults:
    """Fault injection: drop a fraction ``loss`` of packets (or, over TCP, scans), corrupt a
    fraction ``corruption`` (one random byte flipped), delay everything by ``delay`` seconds, and
    :meth:`disconnect` for a given time. Seeded."""

    loss: float = 0.0
    corruption: float = 0.0
    delay: float = 0.0
    seed: int = 0
    _down_until: float = 0.0
    _rng: random.Random = field(default=None, repr=False)

    def __post_init__(self):
        for name in ("loss", "corruption"):
            if not 0.0 <= getattr(self, name) <= 1.0:
                raise ValueError(f"{name} must be in [0, 1], got {getattr(self, name)!r}")
        if self.delay < 0:
            raise ValueError(f"delay must be >= 0, got {self.delay!r}")
        self._rng = random.Random(self.seed)
        self.dropped = 0
        self.corrupted = 0

    def disconnect(self, seconds: float) -> None:
        """Go silent (UDP) / drop and refuse connections (TCP) for ``seconds``."""
        self._down_until = time.monotonic() + float(seconds)

    @property
    def down(self) -> bool:
        return time.monotonic() < self._down_until

    def apply(self, data: bytes) -> bytes | None:
        """The bytes to send, or None to drop them."""
        if self.down:
            return None
        if self.loss and self._rng.random() < self.loss:
            self.dropped += 1
            return None
        if self.corruption and self._rng.random() < self.corruption and data:
            b = bytearray(data)
            b[self._rng.randrange(len(b))] ^= 1 << self._rng.randrange(8)
            self.corrupted += 1
            return bytes(b)
        return data


class _DelayLine:
    """Sends (fn, args) after a delay, in order, from one thread."""

    def __init__(self):
        self._q: list = []
        self._cv = threading.Condition()
        self._n = 0
        self._stop = False
        self._t = threading.Thread(target=self._run, daemon=True, name="delay-line")
        self._t.start()

    def put(self, delay: float, fn, *args) -> None:
        with self._cv:
            self._n += 1
            heapq.heappush(self._q, (time.monotonic() + delay, self._n, fn, args))
            self._cv.notify()

    def close(self) -> None:
        with self._cv:
            self._stop = True
            self._cv.notify()

    def _run(self) -> None:
        while True:
            with self._cv:
                while not self._stop and (not self._q or self._q[0][0] > time.monotonic()):
                    self._cv.wait(
                        None if not self._q else max(0.0, self._q[0][0] - time.monotonic())
                    )
                if self._stop:
                    return
                _, _, fn, args = heapq.heappop(self._q)
            try:
                fn(*args)
            except OSError:
                pass


# --- Jaguar board emulator ---------------------------------------------------------------------


class _DeviceServer:
    """A device emulator's background loop on its socket (``address``): ``start()`` runs it,
    ``close()`` stops it (subclasses then close their sockets)."""

    def _init_loop(self, target, name: str) -> None:
        self._stop = threading.Event()
        self._thread = threading.Thread(target=target, daemon=True, name=name)

    @property
    def port(self) -> int:
        return self.address[1]

    def start(self):
        self._thread.start()
        return self

    def _stop_loop(self) -> None:
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(timeout=2.0)


class JaguarEmulator(_DeviceServer):
    """UDP server emulating the V2 board: streams MOTOR_SENSOR and CUSTOM_SENSOR at ``rate`` Hz
    to the last sender while the host keeps talking (``host_timeout``), obeys PWMCTRLALL.

    ``commands`` records (time, forward, turn) of every valid PWMCTRLALL received;
    ``frames_dropped`` counts corrupted frames received.
    """

    def __init__(
        self,
        robot: EmulatedRobot,
        host: str = LOOPBACK,
        port: int = 0,
        rate: float = 20.0,
        faults: Faults | None = None,
        host_timeout: float = 2.0,
    ):
        self.robot = robot
        self.faults = faults or Faults()
        self.rate = rate
        self.host_timeout = host_timeout
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind((host, port))
        self.sock.settimeout(0.02)
        self.address = self.sock.getsockname()
        self.peer = None
        self.last_host_rx = -1e9
        self.commands: deque = deque(maxlen=10000)
        self.acks = 0
        self.stream = jg.PacketStream()
        self.sent = 0
        self._delay = _DelayLine()
        self._init_loop(self._run, "jaguar-emulator")

    def close(self) -> None:
        self._stop_loop()
        self._delay.close()
        self.sock.close()

    def _send(self, data: bytes) -> None:
        if self.peer is None:
            return
        data = self.faults.apply(data)
        if data is None:
            return
        self.sent += 1
        if self.faults.delay > 0:
            self._delay.put(self.faults.delay, self.sock.sendto, data, self.peer)
        else:
            try:
                self.sock.sendto(data, self.peer)
            except OSError:
                pass

    def _receive(self, data: bytes, addr, now: float) -> None:
        if self.faults.down or (self.faults.loss and self.faults._rng.random() < self.faults.loss):
            return
        for pkt in self.stream.feed(data):
            if pkt.des != jg.DES_TO_ROBOT:
                continue
            self.peer = addr
            self.last_host_rx = now
            if pkt.type == jg.SYSTEM and pkt.data[:1] == bytes((jg.SYS_ACK,)):
                self.acks += 1
            elif pkt.type == jg.PWMCTRLALL:
                try:
                    ch = jg.decode_pwm_all(pkt)
                except jg.FrameError:
                    continue
                fwd, turn = ch[jg.FORWARD_CHANNEL], ch[jg.TURN_CHANNEL]
                self.commands.append((now, fwd, turn))
                self.robot.set_command(*jg.pwm_to_twist(fwd, turn, self.robot.params))

    def last_command(self):
        return self.commands[-1] if self.commands else None

    def _run(self) -> None:
        period = 1.0 / self.rate
        next_tx = time.monotonic()
        while not self._stop.is_set():
            try:
                data, addr = self.sock.recvfrom(2048)
                self._receive(data, addr, time.monotonic())
            except socket.timeout:
                pass
            except OSError:
                if self._stop.is_set():
                    return
            now = time.monotonic()
            if now >= next_tx:
                next_tx += period
                if next_tx < now:
                    next_tx = now + period
                if self.peer is not None and now - self.last_host_rx < self.host_timeout:
                    enc = self.robot.encoders()
                    fwd, turn = jg.twist_to_pwm(*self.robot.cmd, self.robot.params)
                    motor = jg.MotorSensor((0, 0, 0, fwd, turn, 0), (0,) * 6, (0, 0), (0, 0), 0)
                    self._send(motor.encode())
                    self._send(enc.encode())


# --- ASCII (MMW) board emulator ------------------------------------------------------------------


class MmwEmulator(_DeviceServer):
    """TCP server emulating the later Jaguar 4x4 ASCII board: ``MMW !M <l> <r>`` (right inverted),
    ``MMW !EX`` e-stop, ``MMW !MG`` release (needed before driving), ``PING``; streams
    ``MM0 C=<left>:<right>`` encoder counts (32-bit, right inverted) and ``MM0 V=...`` at ``rate``.
    ``commands`` records (time, left, right) of every motor command obeyed."""

    def __init__(
        self,
        robot: EmulatedRobot,
        host: str = LOOPBACK,
        port: int = 0,
        rate: float = 20.0,
        faults: Faults | None = None,
    ):
        self.robot = robot
        self.rate = rate
        self.faults = faults or Faults()
        self.server = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        self.server.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        self.server.bind((host, port))
        self.server.listen(2)
        self.server.settimeout(0.05)
        self.address = self.server.getsockname()
        self.commands: deque = deque(maxlen=10000)
        self.estop = True
        self.pings = 0
        self._init_loop(self._accept, "mmw-emulator")

    def close(self) -> None:
        self._stop_loop()
        self.server.close()

    def _accept(self) -> None:
        while not self._stop.is_set():
            try:
                conn, _ = self.server.accept()
            except socket.timeout:
                continue
            except OSError:
                return
            if self.faults.down:
                conn.close()
                continue
            threading.Thread(target=self._serve, args=(conn,), daemon=True).start()

    def _handle(self, line: str) -> None:
        parts = line.split()
        if line == "PING":
            self.pings += 1
        elif parts[:2] == ["MMW", "!EX"]:
            self.estop = True
            self.robot.set_command(0.0, 0.0)
        elif parts[:2] == ["MMW", "!MG"]:
            self.estop = False
        elif parts[:2] == ["MMW", "!M"] and len(parts) == 4:
            try:
                left, right = int(parts[2]), -int(parts[3])
            except ValueError:
                return
            if self.estop:
                return
            self.commands.append((time.monotonic(), left, right))
            self.robot.set_command(*jg.mmw_powers_to_twist(left, right, self.robot.params))

    def _serve(self, conn: socket.socket) -> None:
        conn.settimeout(0.01)
        buf = bytearray()
        next_tx = time.monotonic()
        try:
            while not self._stop.is_set() and not self.faults.down:
                try:
                    data = conn.recv(1024)
                    if not data:
                        break
                    buf += data
                except socket.timeout:
                    pass
                while b"\n" in buf:
                    i = buf.index(b"\n")
                    self._handle(bytes(buf[:i]).decode("ascii", "replace").strip())
                    del buf[: i + 1]
                now = time.monotonic()
                if now >= next_tx:
                    next_tx = now + 1.0 / self.rate
                    with self.robot.lock:
                        counts = [int(round(v)) for v in self.robot.enc]
                    left = self.robot.params.left_sign * counts[0]
                    right = -self.robot.params.right_sign * counts[1]
                    for line in (f"MM0 C={left}:{right}\r\n", "MM0 V=245:120:50\r\n"):
                        out = self.faults.apply(line.encode("ascii"))
                        if out is not None:
                            conn.sendall(out)
        except OSError:
            pass
        finally:
            self.robot.set_command(0.0, 0.0)
            conn.close()


# --- Hokuyo emulator ---------------------------------------------------------------------------


class HokuyoEmulator(_DeviceServer):
    """TCP server emulating a URG-04LX speaking SCIP 2.0 (SCIP2.0, VV, PP, II, BM, QT, RS, TM,
    GD/GS polling, MD/MS streaming at the scan rate). Ranges come from the world at the robot's
    laser pose: in a ``bubble_explore.sim`` world from ``sim.Hokuyo`` (with its noise model when
    ``noise_std > 0``), in a :class:`WallWorld` by exact ray casting plus Gaussian ``noise_std``
    (metres, seeded). No return within DMAX is error code 1, other errors code 6.
    """

    def __init__(
        self,
        robot: EmulatedRobot,
        host: str = LOOPBACK,
        port: int = 0,
        params: hk.HokuyoParams | None = None,
        faults: Faults | None = None,
        noise_std: float = 0.0,
        seed: int = 0,
        scip2_status: str = "00",
    ):
        self.robot = robot
        self.params = params or hk.HokuyoParams()
        self.faults = faults or Faults()
        self.noise_std = noise_std
        self.seed = seed
        self.rng = np.random.default_rng(seed)
        self.scip2_status = scip2_status
        self.server = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        self.server.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        self.server.bind((host, port))
        self.server.listen(4)
        self.server.settimeout(0.05)
        self.address = self.server.getsockname()
        self.t0 = time.monotonic()
        self.scans_sent = 0
        self.connections = 0
        self.last_scan_truth = None  # (laser pose, ranges_mm) of the last scan sent
        self._init_loop(self._accept, "hokuyo-emulator")
        self._conns: list[socket.socket] = []

    def close(self) -> None:
        self._stop_loop()
        for c in list(self._conns):
            try:
                c.close()
            except OSError:
                pass
        self.server.close()

    def timestamp(self) -> int:
        return int((time.monotonic() - self.t0) * 1000) % hk.TIMESTAMP_WRAP

    def measure(self, cmd: hk.DataCommand) -> np.ndarray:
        """Ranges (mm) for the command's steps at the robot's current laser pose."""
        p = self.params
        steps = np.arange(cmd.start, cmd.end + 1)
        n = hk.n_steps(cmd.start, cmd.end, cmd.cluster)
        # One ray per cluster centre; the sensor reports the cluster's minimum, near enough here.
        centres = np.array(
            [steps[i * cmd.cluster : (i + 1) * cmd.cluster].mean() for i in range(n)]
        )
        pose = self.robot.laser_pose()
        world = self.robot.world
        if hasattr(world, "measure_mm") and p == hk.HokuyoParams():
            full = world.measure_mm(pose, self.robot.laser_offset[2], self.noise_std > 0, self.seed)
            idx = np.clip(np.round(centres).astype(int) - p.amin, 0, len(full) - 1)
            mm = full[idx]
            self.last_scan_truth = (pose, mm)
            return mm
        r = world.scan(pose, p.step_angle(centres), p.dmax / 1000.0, self.robot.laser_offset[2])
        if self.noise_std > 0:
            r = r + self.rng.normal(0.0, self.noise_std, r.shape)
        mm = np.where(np.isfinite(r), np.round(r * 1000.0), hk.NO_ECHO_CODE).astype(np.int64)
        mm[(mm > p.dmax)] = hk.NO_ECHO_CODE
        mm[(mm < p.dmin) & (mm != hk.NO_ECHO_CODE)] = hk.ERROR_CODE
        if cmd.chars == 2:
            mm = np.minimum(mm, 4095)
        self.last_scan_truth = (pose, mm)
        return mm

    def _accept(self) -> None:
        while not self._stop.is_set():
            try:
                conn, _ = self.server.accept()
            except socket.timeout:
                continue
            except OSError:
                return
            if self.faults.down:
                conn.close()
                continue
            self.connections += 1
            self._conns.append(conn)
            threading.Thread(
                target=self._serve, args=(conn,), daemon=True, name="hokuyo-conn"
            ).start()

    def _send(self, conn, data: bytes, scan: bool = False) -> None:
        if scan:
            data = self.faults.apply(data)
            if data is None:
                return
        if self.faults.delay > 0:
            time.sleep(self.faults.delay)
        conn.sendall(data)

    def _reply(self, conn, line: bytes, state: dict) -> None:
        p = self.params
        text = line.decode("ascii", "replace")
        if text == "SCIP2.0":
            self._send(conn, hk.encode_status_reply(line, self.scip2_status))
        elif text == "VV":
            info = {
                "VEND": "Hokuyo Automatic Co.,Ltd.",
                "PROD": "URG-04LX (emulated)",
                "FIRM": "3.4.03",
                "PROT": "SCIP 2.0",
                "SERI": "EMU00001",
            }
            self._send(conn, hk.encode_info_reply(line, info))
        elif text == "PP":
            self._send(conn, hk.encode_info_reply(line, p.pp_info()))
        elif text == "II":
            info = {
                "MODL": "URG-04LX",
                "LASR": "ON" if state["laser"] else "OFF",
                "SCSP": f"{p.scan_rpm}",
                "MESM": "Measuring",
                "TIME": f"{self.timestamp():06X}",
            }
            self._send(conn, hk.encode_info_reply(line, info))
        elif text == "BM":
            self._send(conn, hk.encode_status_reply(line, "02" if state["laser"] else "00"))
            state["laser"] = True
        elif text in ("QT", "RS"):
            state["laser"] = False
            state["md"] = None
            self._send(conn, hk.encode_status_reply(line, "00"))
        elif text.startswith("TM") and text in ("TM0", "TM1", "TM2"):
            self._send(conn, hk.encode_status_reply(line, "00"))
        elif text[:2] in ("GD", "GS", "MD", "MS"):
            try:
                cmd = hk.parse_data_command(line)
            except hk.ScipError:
                self._send(conn, hk.encode_status_reply(line, "0C"))
                return
            if cmd.end > p.amax or cmd.start < p.amin:
                self._send(conn, hk.encode_status_reply(line, "04"))
                return
            if cmd.streaming:
                state["laser"] = True
                state["md"] = [cmd, cmd.count, time.monotonic()]
                self._send(conn, hk.encode_status_reply(line, "00"))
            elif not state["laser"]:
                self._send(conn, hk.encode_status_reply(line, "10"))
            else:
                reply = hk.encode_scan_reply(cmd, "00", self.timestamp(), self.measure(cmd))
                self._send(conn, reply, scan=True)
                self.scans_sent += 1
        else:
            self._send(conn, hk.encode_status_reply(line[:16], "0E"))

    def _serve(self, conn: socket.socket) -> None:
        conn.settimeout(0.01)
        buf = bytearray()
        state = {"laser": False, "md": None}
        try:
            while not self._stop.is_set():
                if self.faults.down:
                    break
                try:
                    data = conn.recv(4096)
                    if not data:
                        break
                    buf += data
                except socket.timeout:
                    pass
                while b"\n" in buf:
                    i = buf.index(b"\n")
                    line = bytes(buf[:i]).rstrip(b"\r")
                    del buf[: i + 1]
                    if line:
                        self._reply(conn, line, state)
                md = state["md"]
                if md is not None and time.monotonic() >= md[2]:
                    cmd, remaining, due = md
                    md[2] = max(due + self.params.scan_time, time.monotonic())
                    if cmd.count:
                        remaining -= 1
                        md[1] = remaining
                    echo = hk.DataCommand(
                        cmd.name,
                        cmd.start,
                        cmd.end,
                        cmd.cluster,
                        cmd.skip,
                        remaining if cmd.count else 0,
                    ).echo()
                    reply = hk.encode_scan_reply(
                        cmd, "99", self.timestamp(), self.measure(cmd), echo=echo
                    )
                    self._send(conn, reply, scan=True)
                    self.scans_sent += 1
                    if cmd.count and remaining <= 0:
                        state["md"] = None
                        state["laser"] = False
        except OSError:
            pass
        finally:
            try:
                conn.close()
            except OSError:
                pass
            if conn in self._conns:
                self._conns.remove(conn)


# --- one robot: world, robot, both devices, a physics clock ------------------------------------


class RobotEmulator:
    """One simulated robot with its Jaguar board and Hokuyo emulators and a physics thread."""

    def __init__(
        self,
        world,
        pose=None,
        host: str = LOOPBACK,
        jaguar_port: int = 0,
        hokuyo_port: int = 0,
        params: jg.JaguarParams | None = None,
        jaguar_faults: Faults | None = None,
        hokuyo_faults: Faults | None = None,
        physics_rate: float = 100.0,
        encoder_noise: float = 0.0,
        range_noise: float = 0.0,
        seed: int = 0,
        mmw_port: int | None = None,
    ):
        self.robot = EmulatedRobot(world, pose, params, encoder_noise=encoder_noise, seed=seed)
        # The ASCII board (second transport), when asked for: TCP on mmw_port (0: any free port).
        self.mmw = None if mmw_port is None else MmwEmulator(self.robot, host, mmw_port)
        self.jaguar = JaguarEmulator(self.robot, host, jaguar_port, faults=jaguar_faults)
        self.hokuyo = HokuyoEmulator(
            self.robot,
            host,
            hokuyo_port,
            faults=hokuyo_faults,
            noise_std=range_noise,
            seed=seed + 1,
        )
        self.physics_rate = physics_rate
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._physics, daemon=True, name="physics")

    def start(self):
        self.jaguar.start()
        self.hokuyo.start()
        if self.mmw is not None:
            self.mmw.start()
        self._thread.start()
        return self

    def close(self) -> None:
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(timeout=2.0)
        self.jaguar.close()
        self.hokuyo.close()
        if self.mmw is not None:
            self.mmw.close()

    def disconnect(self, seconds: float) -> None:
        """Both devices go away for ``seconds`` (a link loss)."""
        self.jaguar.faults.disconnect(seconds)
        self.hokuyo.faults.disconnect(seconds)
        if self.mmw is not None:
            self.mmw.faults.disconnect(seconds)

    def _physics(self) -> None:
        dt = 1.0 / self.physics_rate
        last = time.monotonic()
        while not self._stop.wait(dt):
            now = time.monotonic()
            self.robot.step(min(now - last, 0.1))
            last = now

    def __enter__(self):
        return self.start()

    def __exit__(self, *exc):
        self.close()


def start_robots(
    world,
    n: int = 1,
    host: str = LOOPBACK,
    jaguar_port: int = 10001,
    hokuyo_port: int = 10002,
    port_stride: int = 10,
    seed: int = 0,
    poses=None,
    mmw_port: int | None = None,
    **kwargs,
) -> list[RobotEmulator]:
    """Start ``n`` robot emulators in one world. Robot i listens on ``jaguar_port + i *
    port_stride`` and ``hokuyo_port + i * port_stride`` (port 0: any free port). Start poses are
    ``poses``, else the world's ``starts``, then further along y from the first."""
    if not isinstance(n, int) or n < 1:
        raise ValueError(f"n must be a positive int, got {n!r}")
    if isinstance(world, str):
        world = make_world(world, seed=seed)
    if poses is not None and len(poses) < n:
        raise ValueError(f"poses must give {n} start poses, got {len(poses)}")
    robots = []
    for i in range(n):
        if poses is not None:
            pose = tuple(float(v) for v in poses[i])
        elif i < len(world.starts):
            pose = world.starts[i]
        else:
            x, y, a = world.starts[0]
            pose = (x, y + 0.8 * i, a)
        jp = jaguar_port + i * port_stride if jaguar_port else 0
        hp = hokuyo_port + i * port_stride if hokuyo_port else 0
        mp = None if mmw_port is None else (mmw_port + i * port_stride if mmw_port else 0)
        robots.append(
            RobotEmulator(
                world, pose, host, jp, hp, seed=seed + 7 * i, mmw_port=mp, **kwargs
            ).start()
        )
    return robots
