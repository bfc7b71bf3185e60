"""Compile the package's kernels once before the xdist workers start (``make test``).

On an empty numba cache every pytest-xdist worker compiles the kernels it meets first, so
two workers compile the same platoon engine and braking kernels side by side.  With
``-n 2`` or more, ``tests/conftest.py`` runs this module first, as two processes at once,
one per group below (they compile disjoint kernels, so they never write the same cache
entry, but for the vehicle step's C callback if the engine group reaches it first); the
workers then load every kernel from the cache.  The groups go through the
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
    """The platoon engine (one kernel, every built-in law as a C callback), a traced run,
    and every delivery model's draw; the vehicle step last.

    The vehicle's block step is one compilation shared with the brake drivers (the
    ``vehicle`` group compiles it): the engine's runs here step an idle stand-in (an
    uncached C callback of the same signature: the vehicles stand still), so the two
    groups stay disjoint, and the one real run at the end loads the step from the cache
    (or compiles it, if the other group has not yet)."""
    from numba import njit

    from v2xsafety.experiments import simulate_platoon
    from v2xsafety.experiments.engine import callback
    from v2xsafety.experiments.paper import case_scenario

    @njit
    def idle(st, pl, vp, krow, a_req, live, ws, nl, nmax, any_ld, any_bosch):
        return None

    stand_in = callback.block_step_cfunc(idle, cache=False)
    callback._step_c_cache.update({True: stand_in, False: stand_in})  # full and lite step
    try:
        for law in ("consensus", "acc", "cacc", "aeb"):
            sc = case_scenario("case2", [f"controller.law={law}"])
            for scheme in ("NC", "V2I", "SV2I"):
                simulate_platoon(sc, scheme=scheme, n_runs=2, n_trace=1, warn=False)
    finally:
        callback._step_c_cache.clear()
    # the real callbacks: the lite step (a default vehicle), the full one (a Bosch cycle)
    for over in ([], ["abs.cycle=bosch"]):
        sc = case_scenario("case2", over)
        simulate_platoon(sc, scheme="NC", n_runs=2, n_trace=1, warn=False)


def _vehicle() -> None:
    """The braking drivers (batch, serial, trace) as ``brake`` and the vehicle tests run
    them, and the NCAP cell replay."""
    import contextlib
    import io

    import numpy as np

    from v2xsafety.cli import main
    from v2xsafety.vehicle import AbsParams, pack_vehicle_params
    from v2xsafety.vehicle.braking import run_braking_batch

    vp = pack_vehicle_params()[None, :]
    run_braking_batch(vp, np.full(64, 27.0), np.full(64, -np.inf), 0.001)  # the parallel one
    with contextlib.redirect_stdout(io.StringIO()), tempfile.TemporaryDirectory() as tmp:
        # the lite drivers (default rows), then the full ones (a Bosch row)
        for over in ([], ["--set", "abs.cycle=bosch"]):
            main(["brake", "--json", *over])
            main(["brake", "--json", "--surface", "wet", *over, "--trace",
                  str(Path(tmp) / "trace.csv")])  # fmt: skip
        main(["ncap", "--protocol", "r152", "--runs", "1", "--phases", "1", "--json"])
    bosch = pack_vehicle_params(abs=AbsParams(cycle="bosch"))[None, :]
    run_braking_batch(bosch, np.full(64, 27.0), np.full(64, -np.inf), 0.001)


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
