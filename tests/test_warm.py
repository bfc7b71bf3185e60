"""The kernel warm-up of ``make test`` (tests/_warm.py) must not fail quietly.

A failing group is only a warning line (the workers then compile what it would have, on
both cores, and the default tier takes a minute longer): a change of the engine's
callback cache once broke the engine group that way unnoticed.  Each group runs here on
the session's cache, where it loads what it compiles (a few seconds)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from tests import _warm

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.parametrize("group", _warm.GROUPS)
def test_each_warm_up_group_runs_without_error(group):
    p = subprocess.run([sys.executable, str(ROOT / "tests" / "_warm.py"), group], cwd=ROOT,
                       capture_output=True, text=True, timeout=600)  # fmt: skip
    assert p.returncode == 0, p.stderr.strip().splitlines()[-3:]
