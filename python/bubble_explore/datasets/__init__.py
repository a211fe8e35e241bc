"""Scan datasets: the CPET3DM folder layout (reader, writer, nearest-scan mode) and generators
of p2at_met-like and a100_dome-like sets over the simulator's worlds."""

from bubble_explore.datasets.cpet3dm import (
    Cpet3dmDataset,
    DatasetError,
    NearestScanSensor,
    Scan,
    read_gt,
    read_xyz,
    write_cpet3dm,
    write_gt,
    write_xyz,
)
from bubble_explore.datasets.generate import generate_a100_dome, generate_p2at_met

__all__ = [
    "Cpet3dmDataset",
    "DatasetError",
    "NearestScanSensor",
    "Scan",
    "generate_a100_dome",
    "generate_p2at_met",
    "read_gt",
    "read_xyz",
    "write_cpet3dm",
    "write_gt",
    "write_xyz",
]
