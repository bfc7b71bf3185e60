"""The block braking kernel against stored outputs of the frozen pre-block row kernel.

``tests/test_vehicle_block.py`` compares the block step with the oracle
(``tests/reference/row_kernel_39dd5d4.py``, main at 39dd5d4) by running both.  The oracle's
own cold compile costs about 60 CPU-seconds, so the default tier compares with what the
oracle wrote instead: ``tests/data/vehicle_oracle_golden.npz``, made by this file's
``__main__`` from the ORACLE only (never from the kernel under test)::

    PYTHONPATH=. python tests/test_vehicle_golden.py

The slow tier (``test_the_golden_file_is_what_the_oracle_writes``) re-runs the oracle and
checks that the stored file is exactly its output, so the file cannot drift from it.

What is stored, at full bits:

* a whole-course stop of every row of the feature pool (``test_vehicle_block.VP``: pitch,
  Bosch cycle, PAC2002, load-dependent tyre, EBD, drive limits, fast actuators, ABS off,
  ice): 32 lanes, 6,000 steps of 1 ms, to the stop and into the standstill hold.  Kept as
  the SHA-256 of the whole state history plus the states at every 250th step, which name
  the first sampled step that differs when the digest does;
* ``brake_batch_serial`` metrics of 35 stops sharing one row (stride 0) under step budgets
  0, 1, 700 and 100,000 (stops ended early by the budget and complete ones).
"""

from __future__ import annotations

import hashlib
from pathlib import Path

import numba as nb
import numpy as np
import pytest

from tests.test_vehicle_block import N_ROWS, VP
from v2xsafety.vehicle import kernels as k

GOLDEN = Path(__file__).parent / "data" / "vehicle_oracle_golden.npz"
BS = k.BS
N_STEPS = 6000
EVERY = 250
BUDGETS = (0, 1, 700, 100000)


def _course_inputs():
    """The whole-course stop: rows, initial speeds and per-step requests (seeded)."""
    rng = np.random.default_rng(20)
    krow = np.arange(BS, dtype=np.int64) % N_ROWS
    v0 = 5.0 + 0.6 * np.arange(BS)
    a_req = np.empty((N_STEPS, BS))
    a_req[:] = rng.choice([-np.inf, -6.0, -4.0], BS)
    a_req[:500, :4] = 1.5  # some lanes drive first
    return krow, v0, a_req


@nb.njit(cache=True)
def _block_course(st, pl, krow, a_req, vp, dt, hist):
    """Steps the block with :func:`step_block`; hist[s] = the state, lane innermost."""
    live = np.ones(BS, dtype=np.bool_)
    for s in range(hist.shape[0]):
        k.step_block(st, pl, vp, krow, a_req[s], dt, live)
        hist[s] = st


def _block_history() -> np.ndarray:
    """(N_STEPS, BS, NS): the kernel under test over the whole course."""
    krow, v0, a_req = _course_inputs()
    pl = np.empty(k.NPL * BS)
    st = np.empty(k.NS * BS)
    k.lane_params(pl, VP, krow)
    k.init_lanes(st, v0, pl)
    hist = np.zeros((N_STEPS, k.NS * BS))
    _block_course(st, pl, krow, a_req, VP, 0.001, hist)
    return hist.reshape(N_STEPS, k.NS, BS).transpose(0, 2, 1)


def _oracle_history() -> np.ndarray:
    """(N_STEPS, BS, NS): the frozen row kernel over the same course."""
    from tests.reference import row_kernel_39dd5d4 as ref

    krow, v0, a_req = _course_inputs()
    state = np.zeros((BS, k.NS))
    for i in range(BS):
        ref.init_state_row(state, i, v0[i], VP, krow[i])
    hist = np.zeros((N_STEPS, BS, k.NS))
    _oracle_course(ref.vehicle_step_row)(state, krow, a_req, VP, 0.001, hist)
    return hist


def _oracle_course(step_row):
    @nb.njit
    def run(state, krow, a_req, vp, dt, hist):
        for s in range(hist.shape[0]):
            for i in range(state.shape[0]):
                step_row(state, i, a_req[s, i], vp, krow[i], dt)
            hist[s] = state

    return run


def _budget_inputs():
    vp = VP[:1].copy()
    v0 = np.linspace(5.0, 35.0, BS + 3)
    return vp, v0, np.full(v0.size, -np.inf)


def _budget_metrics(brake_batch_serial) -> np.ndarray:
    """(len(BUDGETS), 35, NM): the metrics of the shared-row stops per step budget."""
    vp, v0, a_req = _budget_inputs()
    out = np.zeros((len(BUDGETS), v0.size, k.NM))
    for b, max_steps in enumerate(BUDGETS):
        brake_batch_serial(vp, v0, a_req, 0.001, max_steps, out[b])
    return out


def _digest(hist: np.ndarray) -> str:
    return hashlib.sha256(np.ascontiguousarray(hist).tobytes()).hexdigest()


def _bits(x):
    return np.ascontiguousarray(x).view(np.int64)


def _golden():
    with np.load(GOLDEN) as z:
        return {name: z[name] for name in z.files}


def test_a_stop_of_every_row_matches_the_oracle_over_its_whole_course():
    got = _block_history()
    want = _golden()
    assert (got[-1, :, k.S_V] == 0.0).mean() > 0.8  # most lanes reached their hold
    sampled = got[::EVERY]
    bad = np.argwhere(_bits(sampled) != _bits(want["sampled"]))
    assert bad.size == 0, (
        f"first difference at step {bad[0][0] * EVERY}, lane {bad[0][1]}, "
        f"field {k.STATE_NAMES[bad[0][2]]}"
    )
    assert np.array_equal(_bits(got[-1]), _bits(want["last"]))
    assert _digest(got) == str(want["digest"]), "a step between two samples differs"


def test_brake_batch_shared_row_and_step_budget_match_the_oracle():
    """One shared row (stride 0), and a budget that ends stops early (not stopped)."""
    got = _budget_metrics(k.brake_batch_serial)
    want = _golden()["budget"]
    for b, max_steps in enumerate(BUDGETS):
        assert np.array_equal(_bits(got[b]), _bits(want[b])), max_steps
    assert got[-1][:, k.M_STOPPED].all() and not got[0][:, k.M_STOPPED].any()


def _oracle_golden() -> dict[str, np.ndarray]:
    from tests.reference import row_kernel_39dd5d4 as ref

    hist = _oracle_history()
    return {
        "digest": np.array(_digest(hist)),
        "sampled": hist[::EVERY].copy(),
        "last": hist[-1].copy(),
        "budget": _budget_metrics(ref.brake_batch_serial),
    }


@pytest.mark.slow
def test_the_golden_file_is_what_the_oracle_writes():
    want = _oracle_golden()
    have = _golden()
    assert sorted(have) == sorted(want)
    assert str(have["digest"]) == str(want["digest"])
    for name in ("sampled", "last", "budget"):
        assert np.array_equal(_bits(have[name]), _bits(want[name])), name


if __name__ == "__main__":
    data = _oracle_golden()
    tmp = GOLDEN.with_suffix(".tmp.npz")
    np.savez_compressed(tmp, **data)
    tmp.replace(GOLDEN)
    print(f"wrote {GOLDEN} ({GOLDEN.stat().st_size} bytes), digest {data['digest']}")
