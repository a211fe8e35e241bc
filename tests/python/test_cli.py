"""The command line starts, proves the compiled core imports, and lists its commands."""

import subprocess
import sys

from typer.testing import CliRunner

from bubble_explore import __version__
from bubble_explore.cli import app


def test_version_reports_package_version():
    result = CliRunner().invoke(app, ["--version"])
    assert result.exit_code == 0
    assert result.stdout.strip() == f"bubble-explore {__version__}"


def test_module_entry_point_runs():
    out = subprocess.run(
        [sys.executable, "-m", "bubble_explore.cli", "--help"],
        capture_output=True,
        text=True,
        check=True,
    )
    assert "reproduce" in out.stdout


def test_unknown_command_fails():
    result = CliRunner().invoke(app, ["no-such-command"])
    assert result.exit_code != 0
