"""`bubble-explore directions`: the thesis' Figure 3.1 steps for one bubble — ranges, the adaptive
threshold tau_1 per parallel, the binarized bubble kappa (explored / blocked / candidate), the
components merged across the pan seam, and the candidate directions with their utilities drawn
on the world from above."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Annotated

import numpy as np
import typer

from bubble_explore.cli import app, reproduce_app


def _parse_pose(text: str):
    try:
        x, y, a = (float(v) for v in text.split(","))
    except ValueError:
        raise typer.BadParameter(
            f"--pose must be x,y,a (metres, metres, degrees), got {text!r}"
        ) from None
    return (x, y, math.radians(a))


@app.command("directions")
def directions_cmd(
    world: Annotated[str, typer.Option(help="World generator name or YAML file.")] = "office",
    pose: Annotated[
        str | None,
        typer.Option(help="x,y,a: metres, metres, heading in degrees (default: world start)."),
    ] = None,
    pan_step_deg: float = typer.Option(0.36, min=0.01),
    tilt_min_deg: float = typer.Option(-30.0),
    tilt_max_deg: float = typer.Option(25.0),
    tilt_step_deg: float = typer.Option(1.0, min=0.01),
    max_range: float = typer.Option(30.0, min=0.1),
    mast_height: float = typer.Option(0.8, min=0.01),
    noise: float = typer.Option(0.01, min=0.0, help="Range noise std (m)."),
    robot_width: float = typer.Option(0.6, min=0.0, help="tau_3's robot width (m)."),
    f_h_deg: float = typer.Option(0.0, help="Highest accessible tilt f_H (deg)."),
    block_rule: str = typer.Option("ground_aware", help="ground_aware or thesis."),
    terrain: bool = typer.Option(True, help="Drop directions the terrain map marks impassable."),
    seed: int = typer.Option(0),
    out: Annotated[
        Path | None, typer.Option(help="Figure (default: directions_<world>.png).")
    ] = None,
):
    """Find the local exploration directions of one bubble (thesis 3.2.1) and draw every step."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from bubble_explore import BubbleGrid, sim
    from bubble_explore import directions as D

    try:
        w = sim.load_world(world)
    except (ValueError, OSError) as exc:
        raise typer.BadParameter(str(exc)) from exc
    p = tuple(w.starts[0]) if pose is None else _parse_pose(pose)
    try:
        grid = BubbleGrid.from_degrees(pan_step_deg, tilt_min_deg, tilt_max_deg, tilt_step_deg)
        laser = sim.Laser3D(grid, max_range, noise, 0.0, seed, mast_height)
        bubble = laser.scan(w, p)
        params = D.DirectionParams(
            f_h=math.radians(f_h_deg), robot_width=robot_width, block_rule=block_rule
        )
        trav = None
        if terrain and grid.tilt_min < 0:
            from bubble_explore import terrain as T

            trav = T.traversable_directions(bubble, mast_height).traversable
        res = D.find(bubble, params, traversable=trav)
    except (ValueError, TypeError) as exc:
        raise typer.BadParameter(str(exc)) from exc

    pans = np.degrees(np.asarray(grid.pans))
    tilts = np.degrees(np.asarray(grid.tilts))
    ext = [pans[0], pans[-1], tilts[0], tilts[-1]]
    r = np.asarray(bubble.ranges)
    fig, axes = plt.subplots(3, 2, figsize=(16, 12))
    (a1, a2), (a3, a4), (a5, a6) = axes
    img = a1.imshow(np.where(np.isfinite(r), r, np.nan), origin="lower", aspect="auto", extent=ext)
    fig.colorbar(img, ax=a1, label="range (m)")
    a1.set_title("1. bubble ranges (white: open space, +inf)")
    a2.plot(res.tau1, tilts, "k.-")
    a2.set_xlabel("tau_1 = mean + std (m)")
    a2.set_ylabel("tilt (deg)")
    a2.axhline(math.degrees(params.f_h), color="r", ls="--", label="f_H")
    a2.axhline(tilts[res.horizon_row], color="b", ls=":", label="parallel for nu")
    a2.legend()
    a2.set_title("2. adaptive threshold per parallel")
    code = np.zeros(r.shape)
    code[res.explored] = 1
    code[res.blocked] = 2
    code[res.binary] = 3
    cmap = matplotlib.colors.ListedColormap(["lightgrey", "tab:blue", "tab:orange", "gold"])
    a3.imshow(code, origin="lower", aspect="auto", extent=ext, cmap=cmap, vmin=-0.5, vmax=3.5)
    a3.set_title("3. kappa: grey none/above f_H, blue explored, orange blocked, gold candidate")
    lab = np.where(res.labels > 0, res.labels, np.nan)
    a4.imshow(lab, origin="lower", aspect="auto", extent=ext, cmap="tab20", interpolation="none")
    a4.set_title(f"4. {res.num_components} components (merged across the pan seam)")
    for ax in (a1, a3, a4):
        ax.set_xlabel("pan (deg)")
        ax.set_ylabel("tilt (deg)")
        for d in res.directions:
            ax.plot(math.degrees(d.pan), math.degrees(d.tilt), "r*", ms=12)
        for d in res.narrow + res.inaccessible:
            ax.plot(math.degrees(d.pan), math.degrees(d.tilt), "kx", ms=8)
    a5.axis("off")
    rows = [["#", "pan (deg)", "nu (deg)", "rho* (m)", "width (m)", "utility", "status"]]
    for i, d in enumerate(res.directions + res.inaccessible + res.narrow[:8]):
        rows.append([str(i + 1), f"{math.degrees(d.pan):.1f}", f"{math.degrees(d.extension):.1f}",
                     f"{d.range:.2f}", f"{d.width:.2f}", f"{d.utility:.2f}", d.status])  # fmt: skip
    a5.table(cellText=rows, loc="upper center")
    a5.set_title("5. candidates sorted by utility phi = nu rho(b*) (3.3)")
    pts = bubble.to_points()
    c, s = math.cos(p[2]), math.sin(p[2])
    keep = np.abs(pts[:, 2]) < 0.3
    wx, wy = p[0] + c * pts[keep, 0] - s * pts[keep, 1], p[1] + s * pts[keep, 0] + c * pts[keep, 1]
    a6.plot(wx, wy, ",", color="grey")
    a6.plot(p[0], p[1], "c*", ms=14)
    for i, d in enumerate(res.directions):
        L = min(d.range, 8.0)
        a6.arrow(p[0], p[1], L * math.cos(p[2] + d.pan), L * math.sin(p[2] + d.pan),
                 width=0.05, color="r", length_includes_head=True)  # fmt: skip
        a6.annotate(
            str(i + 1), (p[0] + L * math.cos(p[2] + d.pan), p[1] + L * math.sin(p[2] + d.pan))
        )
    a6.set_aspect("equal")
    a6.set_title("6. directions from above (points within 0.3 m of the sensor's height)")
    fig.suptitle(f"{w.name}: local exploration at ({p[0]:.2f}, {p[1]:.2f}, "
                 f"{math.degrees(p[2]):.1f} deg)")  # fmt: skip
    fig.tight_layout()
    out = out or Path(f"directions_{w.name}.png")
    fig.savefig(out, dpi=90)
    plt.close(fig)
    summary = {
        "world": w.name,
        "pose": list(p),
        "directions": [d._asdict() for d in res.directions],
        "inaccessible": [d._asdict() for d in res.inaccessible],
        "narrow": len(res.narrow),
        "figure": str(out),
    }
    out.with_suffix(".json").write_text(json.dumps(summary, indent=2) + "\n")
    typer.echo(f"{len(res.directions)} direction(s), {len(res.inaccessible)} inaccessible, "
               f"{len(res.narrow)} narrow; figure {out}")  # fmt: skip


def _leg_plan(start, legs):
    """Planned poses after each (turn, distance) leg from ``start``."""
    poses = [np.array(start, dtype=float)]
    for turn, dist in legs:
        x, y, a = poses[-1]
        a = math.remainder(a + turn, 2 * math.pi)
        poses.append(np.array([x + dist * math.cos(a), y + dist * math.sin(a), a]))
    return poses


def run_pose_correction(world, laser, start, legs, encoder_noise, slip, seed, correct):
    """Drive the planned legs; with ``correct`` the pose estimate comes from the bubbles (heading
    by circular correlation after each turn, ``pose.align`` after each drive) and each command
    aims at the next planned pose from that estimate; without, from odometry. Returns (planned,
    true, estimated) arrays (n, 3)."""
    from bubble_explore import pose as P
    from bubble_explore import sim

    planned = _leg_plan(start, legs)
    robot = sim.Robot(world, start, slip=slip, encoder_noise=encoder_noise, seed=seed)
    est = np.array(start, dtype=float)
    true_path, est_path = [robot.true_pose], [est.copy()]
    bubble = laser.scan(world, robot.true_pose)
    for target in planned[1:]:
        # Turn towards the next planned pose, then drive to it, from the current estimate.
        dx, dy = target[0] - est[0], target[1] - est[1]
        heading = math.atan2(dy, dx)
        turn = math.remainder(heading - est[2], 2 * math.pi)
        o0 = robot.odometry
        robot.rotate(turn)
        o1 = robot.odometry
        turned = laser.scan(world, robot.true_pose)
        odo_turn = math.remainder(o1[2] - o0[2], 2 * math.pi)
        if correct:
            h = P.heading_offset(bubble.rotated(odo_turn), turned)
            est[2] = math.remainder(est[2] + odo_turn + h.dalpha, 2 * math.pi)
        else:
            est[2] = math.remainder(est[2] + odo_turn, 2 * math.pi)
        dist = math.hypot(target[0] - est[0], target[1] - est[1])
        o1 = robot.odometry
        robot.translate(dist)
        o2 = robot.odometry
        after = laser.scan(world, robot.true_pose)
        c, s = math.cos(o1[2]), math.sin(o1[2])
        d = o2[:2] - o1[:2]
        odo = (
            c * d[0] + s * d[1],
            -s * d[0] + c * d[1],
            math.remainder(o2[2] - o1[2], 2 * math.pi),
        )
        motion = P.align(turned, after, odo).motion if correct else odo
        est = np.array(P.compose(est, motion))
        bubble = after
        true_path.append(robot.true_pose)
        est_path.append(est.copy())
    return np.array(planned), np.array(true_path), np.array(est_path)


@reproduce_app.command("figure-3.5")
def figure_3_5(
    out: Annotated[Path, typer.Option(help="Output folder.")] = Path("reproduce_out"),
    seed: int = typer.Option(0),
    slip: float = typer.Option(0.1, min=0.0, max=0.9),
):
    """Thesis Figure 3.5: planned vs noisy vs corrected trajectories for 10 % and 20 % encoder
    noise in the office world (1000 x 56 bubbles, 1 cm range noise)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from bubble_explore import BubbleGrid, sim

    out.mkdir(parents=True, exist_ok=True)
    world = sim.office(seed=1)
    grid = BubbleGrid(1000, math.radians(-30), math.radians(25), 56)
    laser = sim.Laser3D(grid, max_range=30.0, noise_std=0.01, seed=seed)
    start = (1.5, 0.0, 0.0)
    legs = [(0.0, 5.0)] * 5 + [(math.pi, 5.0)] + [(0.0, 5.0)] * 4
    summary = {}
    fig, axes = plt.subplots(2, 2, figsize=(14, 7), sharex=True, sharey=True)
    for row, noise in enumerate((0.1, 0.2)):
        for col, correct in enumerate((False, True)):
            planned, true, est = run_pose_correction(
                world, laser, start, legs, noise, slip, seed + 10 * row, correct
            )
            length = float(np.sum(np.hypot(*np.diff(true[:, :2], axis=0).T)))
            final = float(np.hypot(*(true[-1, :2] - planned[-1, :2])))
            key = f"encoder {int(noise * 100)} %, {'corrected' if correct else 'odometry'}"
            summary[key] = {
                "path_length_m": length,
                "final_error_m": final,
                "final_error_percent_of_path": 100 * final / length,
                "estimate_error_m": float(np.hypot(*(true[-1, :2] - est[-1, :2]))),
            }
            ax = axes[row, col]
            ax.plot(planned[:, 0], planned[:, 1], "k.-", label="planned")
            ax.plot(true[:, 0], true[:, 1], "r.-", label="actual")
            ax.plot(est[:, 0], est[:, 1], "b.--", label="estimated")
            ax.set_title(f"{key}: final error {final:.2f} m ({100 * final / length:.1f} %)")
            ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out / "figure_3_5.png", dpi=90)
    plt.close(fig)
    (out / "figure_3_5.json").write_text(json.dumps(summary, indent=2) + "\n")
    for k, v in summary.items():
        pct, length = v["final_error_percent_of_path"], v["path_length_m"]
        typer.echo(f"{k}: final error {v['final_error_m']:.3f} m ({pct:.2f} % of {length:.1f} m)")
