"""The vehicle's block step is compiled once for every caller (issue 20, item 4).

The chain below ``step_prepared`` (``_lanes_step_common`` and ``_lanes_step_rare`` alone
cost about 4 CPU-s of compiling) is called by the engine (its C callback), by the brake
drivers (``_run_block``), by ``step_block`` / ``step_block_ws`` and by the row API
(``vehicle_step_row``); and in its lite form (``step_prepared_lite``, the same lane loops
without the load-dependent tyre, the Bosch cycle and PAC2002) by the engine's other
callback and the lite brake drivers (``_run_block_lite``), for rows that need no more.
numba compiles one specialisation per distinct argument types (a literal lane count
``BS`` and a run-time ``nl`` are two, so are a read-only and a writable array), so every
caller must pass the same types. numba's on-disk cache keeps an index per function of
every signature compiled from the current sources (the directory is keyed by them,
:mod:`v2xsafety._cache`), whichever process compiled it: after the callers have run
here, each function of the chain lists exactly one.
"""

from __future__ import annotations

import numpy as np

from v2xsafety.experiments import simulate_platoon
from v2xsafety.experiments.paper import case_scenario
from v2xsafety.vehicle import block
from v2xsafety.vehicle import kernels as k
from v2xsafety.vehicle.braking import pack_vehicle_params, run_braking_batch, simulate_braking

CHAIN = (
    block.step_prepared,
    block.step_prepared_lite,
    block.prepare_lanes,
    block.block_flags,
    block._lanes_step_common,
    block._lanes_step_rare,
    block._lanes_control,
    block._gather,
    k._run_block,
    k._run_block_lite,
)


def _cached_signatures(disp) -> set:
    """The argument types of every overload of ``disp`` in numba's cache index."""
    index = disp._cache._cache_file._load_index()
    return {key[0] for key in index}


def test_the_block_step_chain_has_one_signature_for_every_caller():
    vp = pack_vehicle_params()[None, :]
    run_braking_batch(vp, np.full(3, 20.0), np.full(3, -np.inf), 0.001)  # lite brake drivers
    run_braking_batch(vp, np.full(30, 20.0), np.full(30, -np.inf), 0.001)  # parallel
    simulate_braking(speeds_kph=72.0, trace=True)  # brake_trace_lite
    for driver in (k.brake_batch, k.brake_batch_serial):  # the full drivers
        driver(vp, np.full(3, 20.0), np.full(3, -np.inf), 0.001, 20000, np.zeros((3, k.NM)))
    k.brake_trace(vp, 20.0, -np.inf, 0.001, 20000, 10, np.zeros((1, k.NM)), np.zeros((9, k.NS + 1)))
    state = np.zeros((1, k.NS))
    k.init_state(state, 0, 20.0, vp)
    k.vehicle_step(state, 0, -np.inf, vp, 0.001)  # the row API
    pl = np.zeros(k.NPL * k.BS)
    krow = np.zeros(k.BS, dtype=np.int64)
    k.lane_params(pl, vp, krow)
    st = np.zeros(k.NS * k.BS)
    k.init_lanes(st, np.full(k.BS, 20.0), pl)
    live = np.ones(k.BS, dtype=np.bool_)
    k.step_block(st, pl, vp, krow, np.full(k.BS, -np.inf), 0.001, live)  # tests' block step
    sc = case_scenario("case2", [])
    simulate_platoon(sc, scheme="SV2I", n_runs=2, n_trace=1, warn=False)  # the engine (lite)
    sc = case_scenario("case2", ["abs.cycle=bosch"])
    simulate_platoon(sc, scheme="SV2I", n_runs=2, n_trace=1, warn=False)  # (full)
    for disp in CHAIN:
        sigs = _cached_signatures(disp)
        # a driver inlined at numba's IR level (inline="always": step_prepared,
        # prepare_lanes) is copied into its callers and has no compiled entry of its own
        inlined = disp.targetoptions.get("inline") == "always"
        assert len(sigs) == 1 or (inlined and not sigs), (disp.py_func.__name__, sigs)
