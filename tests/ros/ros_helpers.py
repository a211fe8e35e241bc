"""Helpers of the ROS tests (the fixtures are in conftest.py): free ports, the environment that
points rospack at ``ros1_driver/`` and the nodes at the venv's interpreter, child processes and
topic recorders (test 2's pure-Python reference is
``bubble_explore.explorer.backends.recorded.follow``).

``ROS_PACKAGE_PATH`` points at ``ros1_driver/`` itself (rospack takes a folder holding a
package.xml as that package, whatever the folder's name), and ``PATH`` starts with the venv's
``bin`` so nodes and ``bubble-explore`` run under the project's interpreter.
"""

from __future__ import annotations

import os
import shutil
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
DRIVER = ROOT / "ros1_driver"


def free_port() -> int:
    """A free TCP port, for roscore only (it binds it itself at once); devices bind port 0."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _require(tool: str) -> str:
    path = shutil.which(tool)
    if path is None:
        raise RuntimeError(
            f"{tool} not found: install Debian's python3-roslaunch and rosbash (make setup)"
        )
    return path


def ros_env(master_port: int, home: Path) -> dict:
    env = dict(os.environ)
    env.update(
        ROS_MASTER_URI=f"http://127.0.0.1:{master_port}",
        ROS_IP="127.0.0.1",
        ROS_HOSTNAME="127.0.0.1",
        ROS_HOME=str(home),
        ROS_LOG_DIR=str(home / "log"),
        ROS_PACKAGE_PATH=str(DRIVER),
        PATH=f"{Path(sys.executable).parent}:{env.get('PATH', '/usr/bin:/bin')}",
        BUBBLE_EXPLORE_PYTHON=sys.executable,
        PYTHONUNBUFFERED="1",
    )
    env.pop("ROS_NAMESPACE", None)
    return env


class Processes:
    """Child processes (nodes, launch files) stopped in reverse order at teardown."""

    def __init__(self, env: dict, log_dir: Path):
        self.env = env
        self.log_dir = log_dir
        self.procs: list[tuple[str, subprocess.Popen]] = []

    def start(self, name: str, *cmd: str) -> subprocess.Popen:
        log = open(self.log_dir / f"{name}.log", "wb")
        p = subprocess.Popen(
            cmd, env=self.env, stdout=log, stderr=subprocess.STDOUT, start_new_session=True
        )
        self.procs.append((name, p))
        return p

    def stop(self, p: subprocess.Popen, timeout: float = 5.0) -> None:
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGINT)
            try:
                p.wait(timeout)
            except subprocess.TimeoutExpired:
                os.killpg(p.pid, signal.SIGKILL)
                p.wait()

    def log(self, name: str) -> str:
        return (self.log_dir / f"{name}.log").read_text(errors="replace")

    def stop_all(self) -> None:
        for _, p in reversed(self.procs):
            self.stop(p)
        self.procs.clear()


def wait_for(pred, timeout=5.0, step=0.02):
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout:
        if pred():
            return True
        time.sleep(step)
    return bool(pred())


def delivering(topics, to: str) -> bool:
    """Whether every topic of ``topics`` has a publisher that holds an established connection to
    the subscriber ``to`` (a node name ending): asked of the publishers (XML-RPC getBusInfo,
    outbound links), which list a subscriber once its connection header is exchanged. The
    master lists a subscription as soon as it is registered, and a subscriber lists a link as
    soon as it starts connecting: a message published before the handshake is not delivered."""
    import xmlrpc.client

    import rosgraph

    master = rosgraph.Master("/pytest_bus")
    pubs = dict(master.getSystemState()[0])
    for topic in topics:
        ok = False
        for node in pubs.get(topic, []):
            try:
                code, _, info = xmlrpc.client.ServerProxy(master.lookupNode(node)).getBusInfo(
                    "/pytest_bus"
                )
            except (OSError, rosgraph.MasterError):
                continue  # the node is going away
            ok |= code == 1 and any(
                c[2] == "o" and c[4] == topic and str(c[1]).endswith(to) for c in info
            )
        if not ok:
            return False
    return True


class Topic:
    """Keeps the latest message (and a count) of a topic."""

    def __init__(self, rospy, name, msg_type):
        import threading

        self.msg = None
        self.count = 0
        self.all = []
        self._lock = threading.Lock()
        self.sub = rospy.Subscriber(name, msg_type, self._cb, queue_size=50)

    def _cb(self, msg):
        with self._lock:
            self.msg = msg
            self.count += 1
            self.all.append(msg)

    def close(self):
        self.sub.unregister()


KEEP_PARAMS = ("/rosdistro", "/rosversion", "/run_id", "/roslaunch")


def clear_params() -> None:
    """Delete what nodes and launch files left on the parameter server (private ``_x:=``
    parameters outlive their node), so one test's settings never leak into the next."""
    import rosgraph

    master = rosgraph.Master("/pytest_cleanup")
    tops = {"/" + n.strip("/").split("/")[0] for n in master.getParamNames()}
    for top in sorted(tops):
        if not top.startswith(KEEP_PARAMS):
            try:
                master.deleteParam(top)
            except rosgraph.MasterError:
                pass


# The emulated base is faster than the Jaguar (1 m/s, 0.4 rad/s) to keep the tests short.
SIM_SPEED = ("max_linear:=2.0", "max_angular:=4.0")


def start_sim(procs, *args, speed=SIM_SPEED, name: str = "sim"):
    """``roslaunch bubble_explore_driver sim.launch`` (emulators, driver, explorer), the base at
    ``speed``, with the launch ``args``. Ports 0: the emulator binds free ports itself and
    announces them, and the driver nodes wait for them (nothing picks a port another binds)."""
    return procs.start(name, "roslaunch", "bubble_explore_driver", "sim.launch",
                       "jaguar_port:=0", "hokuyo_port:=0", *speed, *args)  # fmt: skip
