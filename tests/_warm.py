"""Compile the package's kernels once before the xdist workers start (``make test``).

On an empty numba cache every pytest-xdist worker compiles the kernels it meets first, so
two workers compile the same platoon engine and braking kernels side by side.  With
``-n 2`` or more, ``tests/conftest.py`` runs this module first, as two processes at once,
one per group below (they compile disjoint kernels, so they never write the same cache
entry); the workers then load every kernel from the cache.  The groups go through the
same public functions the tests call, so they compile the same specialisations.  It
changes no test and no result: with a warm cache it costs the two processes' start-up
(about 3 s); ``V2X_TEST_WARM=0`` skips it.

    python tests/_warm.py engine|vehicle
"""

from __future__ import annotations

import subprocess
import sys
import tempfile
import time
import warnings
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
GROUPS = ("engine", "vehicle")


def _engine() -> None:
    """The platoon engine (one kernel, the vehicle step and every built-in law as C
    callbacks), a traced run, contacts, and every delivery model's draw."""
    from v2xsafety.experiments import simulate_platoon
    from v2xsafety.experiments.paper import case_scenario

    for law in ("consensus", "acc", "cacc", "aeb"):
        sc = case_scenario("case2", [f"controller.law={law}"])
        for scheme in ("NC", "V2I", "SV2I"):
            simulate_platoon(sc, scheme=scheme, n_runs=2, n_trace=1, warn=False)


def _vehicle() -> None:
    """The braking drivers (batch, serial, trace) as ``brake`` and the vehicle tests run
    them, and the NCAP cell replay."""
    import contextlib
    import io

    import numpy as np

    from v2xsafety.cli import main
    from v2xsafety.vehicle import pack_vehicle_params
    from v2xsafety.vehicle.braking import run_braking_batch

    vp = pack_vehicle_params()[None, :]
    run_braking_batch(vp, np.full(64, 27.0), np.full(64, -np.inf), 0.001)  # the parallel one
    with contextlib.redirect_stdout(io.StringIO()), tempfile.TemporaryDirectory() as tmp:
        main(["brake", "--json"])
        main(["brake", "--json", "--surface", "wet", "--trace", str(Path(tmp) / "trace.csv")])
        main(["ncap", "--protocol", "r152", "--runs", "1", "--phases", "1", "--json"])


def warm(timeout_s: float = 600.0) -> float:
    """Run every group in its own process, side by side; the wall time [s] they took.

    A group that fails is reported on stderr and otherwise ignored: the tests then compile
    what it would have (and fail themselves if something is wrong)."""
    t0 = time.perf_counter()
    procs = [
        subprocess.Popen(
            [sys.executable, str(Path(__file__)), g],
            cwd=ROOT,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.PIPE,
            text=True,
        )
        for g in GROUPS
    ]
    for g, p in zip(GROUPS, procs, strict=True):
        try:
            _out, err = p.communicate(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            p.kill()
            err = "timed out"
        if p.returncode:
            tail = (err or "").strip().splitlines()[-1:] or ["?"]
            print(f"warning: kernel warm-up group {g!r} failed: {tail[0]}", file=sys.stderr)
    return time.perf_counter() - t0


if __name__ == "__main__":
    sys.path.insert(0, str(ROOT))
    warnings.simplefilter("ignore")
    {"engine": _engine, "vehicle": _vehicle}[sys.argv[1]]()
