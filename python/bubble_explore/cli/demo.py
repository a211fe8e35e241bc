"""`bubble-explore demo`: the main job on the built-in default world, writing its figures."""

from pathlib import Path

import typer

from bubble_explore.cli import app


@app.command()
def demo(out: Path = typer.Option(Path("demo_out"), help="Folder for the figures and tables.")):
    """Run the main job on the built-in default world and write its figures."""
    out.mkdir(parents=True, exist_ok=True)
    raise typer.Exit(code=_run_demo(out))


def _run_demo(out: Path) -> int:
    typer.echo("demo: not built yet", err=True)
    return 1
