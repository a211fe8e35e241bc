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

from bubble_explore.cli import app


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
