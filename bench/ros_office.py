"""The full office mission through the ROS stack (roscore, sim.launch: emulators, jaguar_base,
hokuyo, explorer) against the pure-Python run of the same world, seed and config.

Reports both graphs' sizes ([ROS, pure Python]), whether they have the same places (matched by
node id, within 0.35 m) and edges, the longest prefix of places that agree, the largest place
offset, and the ROS run's wall time and moves. Writes
bench/results/ros_office.json and .md. Run: ``.venv/bin/python -m bench.ros_office``.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
DRIVER = ROOT / "ros1_driver"


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _env(port: int, home: Path) -> dict:
    env = dict(os.environ)
    env.update(
        ROS_MASTER_URI=f"http://127.0.0.1:{port}",
        ROS_IP="127.0.0.1",
        ROS_HOSTNAME="127.0.0.1",
        ROS_HOME=str(home),
        ROS_LOG_DIR=str(home / "log"),
        ROS_PACKAGE_PATH=str(DRIVER),
        PATH=f"{Path(sys.executable).parent}:{env.get('PATH', '/usr/bin:/bin')}",
        BUBBLE_EXPLORE_PYTHON=sys.executable,
    )
    return env


def _stop(p: subprocess.Popen) -> None:
    if p.poll() is None:
        os.killpg(p.pid, signal.SIGINT)
        try:
            p.wait(15)
        except subprocess.TimeoutExpired:
            os.killpg(p.pid, signal.SIGKILL)


def pure_python(max_moves: int, seed: int = 0):
    from bubble_explore import sim
    from bubble_explore.config import load_config
    from bubble_explore.explorer import SimBackend, explore

    cfg = load_config(DRIVER / "config" / "explore.yaml")
    cfg.explorer.max_moves = max_moves

    def backend(w, s, c, sd):
        b = SimBackend(w, s, c, sd, hokuyo=True)
        b.sensor.noise = False
        return b

    t0 = time.perf_counter()
    res = explore(sim.office(seed=seed), starts=[(1.0, 0.0, 0.0)], seed=seed, config=cfg,
                  backend_factory=backend)  # fmt: skip
    return res.graph, time.perf_counter() - t0, res.runs[0].time_s


def ros_run(max_moves: int, timeout: float, work: Path):
    from bubble_explore.topomap import MAP_JSON, TopoMap

    home = work / "ros_home"
    (home / "log").mkdir(parents=True)
    port = _free_port()
    env = _env(port, home)
    core = subprocess.Popen(["roscore", "-p", str(port)], env=env, stdout=subprocess.DEVNULL,
                            stderr=subprocess.STDOUT, start_new_session=True)  # fmt: skip
    time.sleep(3.0)
    map_dir = work / "map"
    log = open(work / "sim.log", "wb")
    args = [
        f"jaguar_port:={_free_port()}",
        f"hokuyo_port:={_free_port()}",
        "max_linear:=2.0",
        "max_angular:=4.0",
        f"max_moves:={max_moves}",
        f"map_dir:={map_dir}",
    ]
    cmd = ["roslaunch", "bubble_explore_driver", "sim.launch", *args]
    launch = subprocess.Popen(
        cmd, env=env, stdout=log, stderr=subprocess.STDOUT, start_new_session=True
    )
    t0 = time.monotonic()
    tmap, extra = None, {}
    try:
        while time.monotonic() - t0 < timeout:
            time.sleep(1.0)
            if (map_dir / MAP_JSON).is_file():
                try:
                    tmap, extra = TopoMap.load(map_dir)
                except (ValueError, OSError, json.JSONDecodeError):
                    continue  # being written
                ex = extra.get("explorer", {})
                if ex.get("done") or ex.get("moves", 0) >= max_moves:
                    break
    finally:
        wall = time.monotonic() - t0
        _stop(launch)
        _stop(core)
    return tmap, extra, wall


def compare(a, b, tol: float = 0.35) -> dict:
    ga, gb = a.graph, b.graph
    same_nodes = ga.number_of_nodes() == gb.number_of_nodes()
    edges_a = {tuple(sorted(e)) for e in ga.edges}
    edges_b = {tuple(sorted(e)) for e in gb.edges}
    common = [n for n in gb.nodes if n in ga.nodes]
    offsets = [float(((a.place(n).c[:2] - b.place(n).c[:2]) ** 2).sum() ** 0.5) for n in common]
    # The longest prefix of places (by node id) that agree in position and in their edges.
    prefix = 0
    for k in range(min(ga.number_of_nodes(), gb.number_of_nodes())):
        if k not in ga.nodes or k not in gb.nodes:
            break
        if float(((a.place(k).c[:2] - b.place(k).c[:2]) ** 2).sum() ** 0.5) >= tol:
            break
        ea = {e for e in edges_a if max(e) <= k}
        eb = {e for e in edges_b if max(e) <= k}
        if ea != eb:
            break
        prefix = k + 1
    return {
        "matching_prefix_places": prefix,
        "nodes": [ga.number_of_nodes(), gb.number_of_nodes()],
        "edges": [ga.number_of_edges(), gb.number_of_edges()],
        "same_nodes": same_nodes,
        "same_edges": edges_a == edges_b,
        "max_place_offset_m": max(offsets) if offsets else None,
        "same_structure": bool(same_nodes and edges_a == edges_b and max(offsets or [0]) < tol),
    }


def main(out_dir, max_moves: int = 12, timeout: float = 300.0) -> dict:
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    ref, py_s, sim_s = pure_python(max_moves)
    with tempfile.TemporaryDirectory() as d:
        tmap, extra, wall = ros_run(max_moves, timeout, Path(d))
    if tmap is None:
        result = {"error": "the ROS run saved no map", "ros_wall_s": wall}
    else:
        result = compare(tmap, ref)
        result.update(
            ros_moves=extra.get("explorer", {}).get("moves"),
            ros_done=extra.get("explorer", {}).get("done"),
            ros_wall_s=round(wall, 1),
            pure_python_s=round(py_s, 2),
            pure_python_robot_time_s=round(sim_s, 1),
            limits="emulated base at 2.0 m/s, 4.0 rad/s (the Jaguar: 1.0, 0.4)",
        )
    (out_dir / "ros_office.json").write_text(json.dumps(result, indent=2) + "\n")
    md = ["# Office through ROS vs pure Python", ""]
    md += [f"- {k}: {v}" for k, v in result.items()]
    (out_dir / "ros_office.md").write_text("\n".join(md) + "\n")
    return result


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--max-moves", type=int, default=12, help="400: the full mission")
    ap.add_argument("--out", default=str(Path(__file__).parent / "results"))
    a = ap.parse_args()
    print(json.dumps(main(a.out, a.max_moves), indent=2))
