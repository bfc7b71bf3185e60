"""Shared test helpers: run the CLI as a new user would, in a subprocess."""

from __future__ import annotations

import os
import subprocess
import sys

CLI = [sys.executable, "-m", "v2xsafety.cli"]


def run_cli(*args: str, cwd=None, timeout: float = 300.0) -> subprocess.CompletedProcess:
    """Run ``v2xsafety ARGS`` in a subprocess; stdout/stderr captured as text."""
    env = dict(os.environ)
    env.pop("COLUMNS", None)
    return subprocess.run(
        [*CLI, *args], capture_output=True, text=True, cwd=cwd, timeout=timeout, env=env
    )


def assert_input_error(proc: subprocess.CompletedProcess, *needles: str) -> None:
    """Exit status 2, one line on stderr starting with 'error:', no traceback, mentions needles."""
    assert proc.returncode == 2, (proc.returncode, proc.stdout, proc.stderr)
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, proc.stderr
    assert lines[0].startswith("error: "), proc.stderr
    assert "Traceback" not in proc.stderr
    for n in needles:
        assert n in lines[0], (n, lines[0])
