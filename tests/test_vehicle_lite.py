"""The lite block step (issue 20, item 4): what a default vehicle never uses is not compiled.

``vehicle.block.step_prepared_lite`` is ``step_prepared`` without the load-dependent tyre
(1.6b), the Bosch cycle (1.10b) and PAC2002 (1.6c); the engine (its C callback) and the
brake drivers take it for a batch whose rows use none of them
(``vehicle.block.needs_full_step``), so a cold Case 2 run compiles none of those
features.  It must then step every lane bit for bit as the full step does: checked here
against the frozen row oracle and against the full step itself, and the choice is
checked to follow the rows (a Bosch, PAC2002 or load-dependent row gets the full step).
"""

from __future__ import annotations

import numpy as np
import pytest

from tests.reference import row_kernel_39dd5d4 as ref
from tests.test_vehicle_block import FEATURES, VP, _bits, _stops
from v2xsafety.experiments import simulate_platoon
from v2xsafety.experiments.engine import batch as engine_batch
from v2xsafety.experiments.paper import case_scenario
from v2xsafety.vehicle import kernels as k
from v2xsafety.vehicle.braking import run_braking_batch

BS = k.BS
#: the rows of the pool that need the full step: Bosch, PAC2002, load-dependent tyre
FULL_ROWS = {r for r in range(VP.shape[0]) if VP[r, k.P_ABS_BOSCH] or VP[r, k.P_PAC]} | {
    r for r in range(VP.shape[0]) if VP[r, k.P_LOAD_DEP]
}
LITE_ROWS = sorted(set(range(VP.shape[0])) - FULL_ROWS)


def _same(x):
    """``x`` to compare bit for bit: a float array as its bits."""
    x = np.ascontiguousarray(x)
    return x.astype(np.float64).view(np.int64) if x.dtype.kind == "f" else x


def test_needs_full_step_follows_the_features_the_lite_step_leaves_out():
    assert {r for r, col in FEATURES.items() if col != k.P_EBD_ON} <= FULL_ROWS
    assert len(LITE_ROWS) >= 6 and 0 in LITE_ROWS
    for r in range(VP.shape[0]):
        assert k.needs_full_step(VP[r : r + 1]) == (r in FULL_ROWS), r
    assert not k.needs_full_step(VP[LITE_ROWS])
    for r in FULL_ROWS:  # one such row among lite ones asks for the full step
        assert k.needs_full_step(VP[[*LITE_ROWS, r]])


def _lite_drivers_against(serial, trace, drivers):
    """Stops of lite rows (a batch that is not a multiple of BS, and two traces): each of
    ``drivers`` and the lite trace give the reference's (``serial``, ``trace``) bit for bit;
    returns the batch and its reference stops."""
    rng = np.random.default_rng(5)
    n = 2 * BS + 9  # not a multiple of BS
    vp, v0, a_req = _stops(n, rng)
    vp = np.ascontiguousarray(VP[rng.choice(LITE_ROWS, n)])
    dt, max_steps = 0.001, 20000
    want = np.zeros((n, k.NM))
    serial(vp, v0, a_req, dt, max_steps, want)
    assert want[:, k.M_ABS_S].max() > 0.0 and want[:, k.M_STOPPED].sum() > n / 2
    for driver in drivers:
        got = np.zeros((n, k.NM))
        driver(vp, v0, a_req, dt, max_steps, got)
        assert np.array_equal(_bits(got), _bits(want)), driver
    nt = 8000
    for row in (0, LITE_ROWS[-1]):
        vp1 = VP[row : row + 1].copy()
        outs = [np.zeros((1, k.NM)) for _ in range(2)]
        trs = [np.zeros((nt // 3 + 2, k.NS + 1)) for _ in range(2)]
        m1 = k.brake_trace_lite(vp1, 25.0, -np.inf, dt, nt, 3, outs[0], trs[0])
        m2 = trace(vp1, 25.0, -np.inf, dt, nt, 3, outs[1], trs[1])
        assert m1 == m2 > 10
        assert np.array_equal(_bits(trs[0]), _bits(trs[1]))
    return (vp, v0, a_req, dt, max_steps), want


def _bosch_against(serial):
    """A Bosch row: the lite driver's stops differ from the reference's (``serial``), the
    full driver's and the Python entry point's are the reference's."""
    vp = VP[[r for r in sorted(FULL_ROWS) if VP[r, k.P_ABS_BOSCH]][:1]].copy()
    v0 = np.linspace(15.0, 35.0, 5)
    a_req = np.full(v0.size, -np.inf)
    want, lite, full = (np.zeros((v0.size, k.NM)) for _ in range(3))
    serial(vp, v0, a_req, 0.001, 20000, want)
    k.brake_batch_serial_lite(vp, v0, a_req, 0.001, 20000, lite)
    k.brake_batch_serial(vp, v0, a_req, 0.001, 20000, full)
    assert np.array_equal(_bits(full), _bits(want))
    assert not np.array_equal(_bits(lite), _bits(want))
    assert np.array_equal(_bits(run_braking_batch(vp, v0, a_req, 0.001, 20000)), _bits(want))


def test_the_lite_brake_drivers_are_the_oracle_on_rows_that_need_no_more():
    drivers = (k.brake_batch_serial_lite, k.brake_batch_lite, k.brake_batch_serial)
    args, want = _lite_drivers_against(ref.brake_batch_serial, ref.brake_trace, drivers)
    # the Python entry point takes the lite drivers here, the full ones with a Bosch row
    assert np.array_equal(_bits(run_braking_batch(*args)), _bits(want))


def test_the_lite_step_is_not_the_full_one_on_a_bosch_row():
    """Teeth: a Bosch row stepped by the lite drivers gives other stops (so the choice by
    needs_full_step matters), the full drivers the oracle's."""
    _bosch_against(ref.brake_batch_serial)


def test_the_lite_brake_drivers_are_the_full_ones_on_rows_that_need_no_more():
    """The default tier's check (the two above run the frozen oracle, whose cold compile
    is about 50 CPU-s: slow tier): on rows without the load-dependent tyre, the Bosch cycle
    and PAC2002 the lite drivers are the full drivers bit for bit (these the oracle's
    stored stops, tests/test_vehicle_golden.py), and on a Bosch row they are not."""
    _lite_drivers_against(k.brake_batch_serial, k.brake_trace,
                          (k.brake_batch_serial_lite, k.brake_batch_lite))  # fmt: skip
    _bosch_against(k.brake_batch_serial)


@pytest.mark.parametrize("override", [[], ["abs.cycle=bosch"]])
def test_the_engine_takes_the_lite_step_exactly_when_it_suffices(monkeypatch, override):
    """Case 2 runs the lite callback, a Bosch Case 2 the full one; forced onto the full
    callback, Case 2 gives the same results bit for bit."""
    sc = case_scenario("case2", override)
    asked = []
    real = engine_batch._step_address

    def spy(full=True):
        asked.append(full)
        return real(full)

    monkeypatch.setattr(engine_batch, "_step_address", spy)
    res = simulate_platoon(sc, scheme="SV2I", n_runs=40, n_trace=1, warn=False)
    assert asked == [bool(override)]
    if override:
        return
    monkeypatch.setattr(engine_batch, "_step_address", lambda full=True: real(True))
    forced = simulate_platoon(sc, scheme="SV2I", n_runs=40, n_trace=1, warn=False)
    assert res.metrics.keys() == forced.metrics.keys()
    for name, m in res.metrics.items():
        assert np.array_equal(_same(m), _same(forced.metrics[name])), name
    assert np.array_equal(_bits(res.traces), _bits(forced.traces))
    assert np.nanmax(res.traces) > 0.0  # a trace was recorded


def test_each_callback_has_a_cache_entry_of_its_own():
    """numba's cache index is named by a function's file and name and keyed by its
    signature and bytecode, not by the globals it calls: the lite and the full block
    step's C callbacks (one source, one file) must differ in name, or the one saved first
    is loaded for both (found at review: a Bosch run on a cache a default run had filled
    got the lite step, and ignored the Bosch cycle).  The same for the built-in laws'
    callbacks."""
    from v2xsafety.control.laws._dispatch import BUILTIN_LAWS
    from v2xsafety.experiments.engine import callback

    callback._step_address(True)
    callback._step_address(False)
    steps = [callback._step_c_cache[f]._cache._cache_file._index_path for f in (True, False)]
    assert steps[0] != steps[1]
    laws = [callback.law_cfunc(law, cache=True)._cache._cache_file._index_path
            for law in BUILTIN_LAWS]  # fmt: skip
    assert len(set(laws)) == len(laws)


_TWO_PROCESSES = """
import json, sys
import numpy as np
from v2xsafety.experiments import simulate_platoon
from v2xsafety.experiments.paper import case_scenario
out = {}
for name in sys.argv[1:]:
    sc = case_scenario("case1", [] if name == "slip" else ["abs.cycle=bosch"])
    res = simulate_platoon(sc, scheme="NC", n_runs=3, n_trace=0, warn=False)
    out[name] = {k: np.asarray(v, float).tolist() for k, v in res.metrics.items()}
print(json.dumps(out))
"""


@pytest.mark.slow  # two processes on a new cache. Default tier: the test above (the cause)
def test_a_bosch_run_on_a_cache_a_default_run_filled_is_the_bosch_run(tmp_path):
    """Case 1 under NC (the ABS engages): a process compiles the lite step (a default run)
    and then the full one (a Bosch run) into an empty cache; a second process loads the
    full step from that cache, and its Bosch run is the first process's, bit for bit,
    and not the slip cycle's."""
    import json
    import os
    import subprocess
    import sys

    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "cache")}

    def run(*names):
        p = subprocess.run([sys.executable, "-c", _TWO_PROCESSES, *names], env=env,
                           capture_output=True, text=True, check=True)  # fmt: skip
        return json.loads(p.stdout.strip().splitlines()[-1])

    def same(a, b):  # every metric equal, nan where nan
        return a.keys() == b.keys() and all(
            np.array_equal(np.asarray(a[m]), np.asarray(b[m]), equal_nan=True) for m in a
        )

    first = run("slip", "bosch")
    second = run("bosch")
    assert same(second["bosch"], first["bosch"])
    assert not same(first["bosch"], first["slip"])  # the Bosch cycle engaged
