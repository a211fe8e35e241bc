"""The CPET3DM scan-folder layout (Canadian Planetary Emulation Terrain 3D Mapping dataset):

    <set>/<set>_NNN/<set>_NNN.xyz   one point per line, "x y z" in the sensor frame, metres
    <set>/<set>_NNN/<set>_NNN.gt    the 4x4 world<-sensor pose, row-major (4 lines of 4 numbers)

Blank lines and lines starting with ``#`` are ignored. A missing or corrupt file raises
:class:`DatasetError` (a ValueError) naming the file and, for a bad line, its number.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np


class DatasetError(ValueError):
    """A scan folder that cannot be read; the message names the file (and line)."""


def _data_lines(path: Path):
    try:
        text = path.read_text()
    except FileNotFoundError:
        raise DatasetError(f"{path}: file is missing") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise DatasetError(f"{path}: cannot read: {exc}") from exc
    return text


def _parse_rows(path: Path, width: int, what: str) -> np.ndarray:
    text = _data_lines(path)
    # Fast path: every non-empty line has exactly `width` numbers.
    if "#" not in text:
        lines = [ln for ln in text.splitlines() if ln.strip()]
        tokens = text.split()
        if len(tokens) == width * len(lines):
            try:
                values = np.array(tokens, dtype=np.float64)
            except ValueError:
                values = None
            if values is not None and np.all(np.isfinite(values)):
                return values.reshape(-1, width)
    rows = []
    for number, line in enumerate(text.splitlines(), start=1):
        s = line.strip()
        if not s or s.startswith("#"):
            continue
        parts = s.split()
        try:
            row = [float(p) for p in parts]
        except ValueError:
            row = None
        if row is None or len(row) != width or not all(math.isfinite(v) for v in row):
            raise DatasetError(f"{path}:{number}: expected {what}, got {s!r}")
        rows.append(row)
    return np.array(rows, dtype=np.float64).reshape(-1, width)


def read_xyz(path) -> np.ndarray:
    """(N, 3) points of an .xyz file."""
    return _parse_rows(Path(path), 3, "3 numbers 'x y z'")


def read_gt(path) -> np.ndarray:
    """The 4x4 world<-sensor pose of a .gt file."""
    path = Path(path)
    rows = _parse_rows(path, 4, "4 numbers of a row of the 4x4 pose")
    if rows.shape != (4, 4):
        raise DatasetError(f"{path}: expected 4 rows of 4 numbers, got {len(rows)} rows")
    if not np.allclose(rows[3], [0, 0, 0, 1]):
        raise DatasetError(f"{path}:4: last row of the pose must be 0 0 0 1, got {rows[3]}")
    r = rows[:3, :3]
    if not np.allclose(r @ r.T, np.eye(3), atol=1e-4):
        raise DatasetError(f"{path}: the pose's 3x3 block is not a rotation")
    return rows


def write_xyz(path, points) -> None:
    pts = np.asarray(points, dtype=np.float64)
    if pts.ndim != 2 or pts.shape[1] != 3:
        raise ValueError(f"points must have shape (N, 3), got {pts.shape}")
    if not np.all(np.isfinite(pts)):
        raise ValueError("points must be finite")
    np.savetxt(path, pts, fmt="%.6f")


def write_gt(path, pose) -> None:
    t = np.asarray(pose, dtype=np.float64)
    if t.shape != (4, 4) or not np.all(np.isfinite(t)):
        raise ValueError(f"pose must be a finite 4x4 matrix, got shape {t.shape}")
    np.savetxt(path, t, fmt="%.12g")


@dataclass
class Scan:
    """One location of a set: its points (sensor frame) and world<-sensor pose."""

    index: int
    name: str
    world_from_sensor: np.ndarray
    xyz_path: Path
    _points: np.ndarray | None = field(default=None, repr=False)

    @property
    def points(self) -> np.ndarray:
        if self._points is None:
            self._points = read_xyz(self.xyz_path)
        return self._points

    @property
    def position(self) -> np.ndarray:
        return self.world_from_sensor[:3, 3].copy()

    @property
    def pose2(self) -> tuple[float, float, float]:
        """(x, y, yaw) of the sensor."""
        t = self.world_from_sensor
        return (float(t[0, 3]), float(t[1, 3]), float(math.atan2(t[1, 0], t[0, 0])))

    def world_points(self) -> np.ndarray:
        t = self.world_from_sensor
        return self.points @ t[:3, :3].T + t[:3, 3]

    def to_bubble(
        self,
        grid,
        max_range: float,
        heading: float | None = None,
        pose=None,
        levelled: bool = True,
    ):
        """A bubble of this scan, pan measured from ``heading`` (default the sensor's yaw);
        cells with no point are NaN. ``pose`` (default the sensor's (x, y, heading)) is stored
        in the bubble.

        ``levelled`` (default): in a level frame at the sensor (the recorded pitch and roll
        removed, tilts are true elevations). ``levelled=False``: in the sensor's own frame, as
        the thesis used the scans (3.4.1), only turned about the sensor's z axis by
        ``heading - yaw``; on a pitched scan the tilt window then keeps the cells the sensor
        itself recorded in it."""
        from bubble_explore.bubble import Bubble

        x, y, yaw = self.pose2
        heading = yaw if heading is None else float(heading)
        if levelled:
            c, s = math.cos(heading), math.sin(heading)
            d = self.world_points() - self.position
        else:
            da = heading - yaw
            c, s = math.cos(da), math.sin(da)
            d = self.points
        local = np.column_stack([c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1], d[:, 2]])
        pose = (x, y, heading) if pose is None else tuple(float(v) for v in pose)
        bubble = Bubble.from_points(local, grid, max_range)
        bubble.pose = pose
        return bubble


_NUMBERED = re.compile(r"^(?P<set>.+)_(?P<num>\d+)$")


class Cpet3dmDataset:
    """A scan set in the CPET3DM layout. ``root`` is the set's folder (``.../<set>``). The
    poses are read at once, the points on first use (``dataset[i].points``)."""

    def __init__(self, root):
        root = Path(root)
        if not root.is_dir():
            raise DatasetError(f"{root}: dataset folder is missing")
        self.root = root
        self.name = root.name
        found = []
        for sub in root.iterdir():
            m = _NUMBERED.match(sub.name)
            if sub.is_dir() and m and m.group("set") == self.name:
                found.append((int(m.group("num")), sub))
        if not found:
            raise DatasetError(f"{root}: no scan folders named {self.name}_NNN")
        self.scans: list[Scan] = []
        for num, sub in sorted(found):
            gt = sub / f"{sub.name}.gt"
            xyz = sub / f"{sub.name}.xyz"
            if not xyz.exists():
                raise DatasetError(f"{xyz}: file is missing")
            self.scans.append(Scan(num, sub.name, read_gt(gt), xyz))
        self.positions = np.array([s.position for s in self.scans])

    def __len__(self) -> int:
        return len(self.scans)

    def __getitem__(self, i) -> Scan:
        return self.scans[i]

    def __iter__(self):
        return iter(self.scans)

    def __repr__(self):
        return f"Cpet3dmDataset({str(self.root)!r}, scans={len(self)})"

    def nearest(self, x: float, y: float) -> int:
        """Index of the scan recorded nearest (in x, y) to (x, y)."""
        d = np.hypot(self.positions[:, 0] - x, self.positions[:, 1] - y)
        return int(np.argmin(d))


def write_cpet3dm(root, set_name: str, scans) -> Path:
    """Write ``scans`` (iterable of (points (N, 3) sensor frame, world<-sensor 4x4)) as
    ``root/<set_name>/<set_name>_NNN/...``; returns the set's folder."""
    if not re.fullmatch(r"[A-Za-z0-9_.-]+", set_name):
        raise ValueError(f"set_name must be a plain folder name, got {set_name!r}")
    folder = Path(root) / set_name
    folder.mkdir(parents=True, exist_ok=True)
    for i, (points, pose) in enumerate(scans):
        name = f"{set_name}_{i:03d}"
        sub = folder / name
        sub.mkdir(exist_ok=True)
        write_xyz(sub / f"{name}.xyz", points)
        write_gt(sub / f"{name}.gt", pose)
    return folder


class NearestScanSensor:
    """The thesis' dataset mode: the robot is served the scan recorded nearest to it.

    :meth:`scan` (same call as :meth:`bubble_explore.sim.Laser3D.scan`; the world is not used)
    returns the nearest scan's bubble, with pans measured from the robot's heading and the
    robot's pose stored in it; :attr:`last_index` and :attr:`last_offset` (metres between the
    robot and the recording position) tell what was served. ``levelled`` (default True) as in
    :meth:`Scan.to_bubble`: False serves the scans in the sensor frame, as the thesis did.
    """

    def __init__(self, dataset: Cpet3dmDataset, grid, max_range: float, levelled: bool = True):
        if not isinstance(dataset, Cpet3dmDataset):
            raise TypeError(f"dataset must be a Cpet3dmDataset, got {type(dataset).__name__}")
        self.dataset = dataset
        self.grid = grid
        self.max_range = float(max_range)
        self.levelled = bool(levelled)
        self.last_index: int | None = None
        self.last_offset: float | None = None

    def scan(self, world, pose):
        x, y, alpha = (float(v) for v in pose)
        i = self.dataset.nearest(x, y)
        scan = self.dataset[i]
        self.last_index = i
        self.last_offset = float(np.hypot(*(scan.position[:2] - (x, y))))
        return scan.to_bubble(
            self.grid, self.max_range, heading=alpha, pose=(x, y, alpha), levelled=self.levelled
        )
