"""Fixtures shared by the hardware tests."""

import pytest
from bubble_explore.hardware import emulated_world as ew
from bubble_explore.hardware import emulator as em


@pytest.fixture
def robot():
    """The emulated Jaguar and Hokuyo in a walled room, on ports of its own (127.0.0.1)."""
    e = em.RobotEmulator(ew.room(), pose=(-2.0, 0.5, 0.3)).start()
    yield e
    e.close()
