"""The simulator: triangle-mesh worlds, a 3D laser and the Hokuyo URG-04LX, a tracked robot.

from bubble_explore import sim
world = sim.planetary(seed=1)          # or sim.load_world("worlds/planetary.yaml")
laser = sim.Laser3D(grid, max_range=30.0, noise_std=0.01, seed=3)
bubble = laser.scan(world, (0.0, 0.0, 0.0))
"""

from bubble_explore.sim.mesh import HeightField, Mesh, RayCaster
from bubble_explore.sim.worlds import (
    GENERATORS,
    Obstacle,
    World,
    dem,
    dome,
    flat,
    incline,
    office,
    planetary,
    ramp,
    webots_outdoor,
)

__all__ = [
    "GENERATORS",
    "HeightField",
    "Mesh",
    "Obstacle",
    "RayCaster",
    "World",
    "dem",
    "dome",
    "flat",
    "incline",
    "office",
    "planetary",
    "ramp",
    "webots_outdoor",
]

from bubble_explore.sim.sensors import Hokuyo, Laser3D  # noqa: E402

__all__ += ["Hokuyo", "Laser3D"]

from bubble_explore.sim.robot import MotionResult, Robot  # noqa: E402

__all__ += ["MotionResult", "Robot"]

from bubble_explore.sim.world_file import WorldFileError, load_world, load_world_file  # noqa: E402

__all__ += ["WorldFileError", "load_world", "load_world_file"]
