"""Fixtures shared by the hardware tests."""

import pytest
from _waits import wait_for
from bubble_explore.hardware import emulated_world as ew
from bubble_explore.hardware import emulator as em
from bubble_explore.hardware import hokuyo as hk
from bubble_explore.hardware import jaguar_client as jcl


@pytest.fixture
def robot():
    """The emulated Jaguar and Hokuyo in a walled room, on ports of its own (127.0.0.1)."""
    e = em.RobotEmulator(ew.room(), pose=(-2.0, 0.5, 0.3)).start()
    yield e
    e.close()


@pytest.fixture
def turnscan_rig():
    """``make(world, params, host=None, **emulator)`` -> (emulator, backend): the turn-and-scan
    backend over a Jaguar client (with ``host`` parameters, default ``params``) and a Hokuyo
    client of an emulated robot in ``world``, both links up; all closed at teardown."""
    from bubble_explore.explorer.backends import turnscan

    opened = []

    def make(world, params, host=None, **emulator):
        e = em.RobotEmulator(world, params=params, **emulator).start()
        jc = jcl.JaguarClient("127.0.0.1", e.jaguar.port, host or params)
        hc = hk.HokuyoClient("127.0.0.1", e.hokuyo.port)
        opened.append((jc, hc, e))
        jc.start()
        hc.start()
        assert wait_for(lambda: jc.connected and hc.connected, 10.0), "emulator links not up"
        return e, turnscan.backend_from_clients(jc, hc, sensor_height=0.4)

    yield make
    for jc, hc, e in opened:
        jc.close()
        hc.close()
        e.close()
