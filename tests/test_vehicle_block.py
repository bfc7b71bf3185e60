"""The block step of the braking model (issue 20): every lane bit-identical to the row step.

The oracle is a frozen copy of the pre-block AoS row kernel
(``tests/reference/row_kernel_39dd5d4.py``, main at 39dd5d4).  Hypothesis draws states,
requests, time steps and a parameter row per lane from rows that switch on every feature
of the step: pitch mode (1.3b), Bosch cycle (1.10b), a PAC2002 ``.tir`` tyre (1.6c), a
load-dependent tyre (1.6b), EBD (1.9b), drive with power limit, traction control and rev
limit (1.8b)-(1.8d), an automatic-acceleration ceiling, fast actuators with internal steps
(1.11b), ABS off.  Lanes of one block mix rows; dead lanes must stay bit for bit untouched.
Then the batch drivers: metrics equal to the oracle's and independent of batch size,
BS-misaligned batches, order and thread count.
"""

from __future__ import annotations

from pathlib import Path

import numba as nb
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as hs

from tests.reference import row_kernel_39dd5d4 as ref
from v2xsafety.vehicle import (
    AbsParams,
    BrakeParams,
    TyreParams,
    VehicleParams,
    pack_vehicle_params,
)
from v2xsafety.vehicle import kernels as k

TIR = Path(__file__).parent / "data" / "pac2002_msc_245_40r18.tir"
BS = k.BS


def _rows() -> np.ndarray:
    fast = BrakeParams(tau_p_s=0.001, max_torque_rate_nmps=1e7)
    ld = TyreParams(p_dx2=-0.1, p_kx2=2.0, p_kx3=0.2, nominal_load_n=4000.0)
    drive = VehicleParams(traction_control=True, max_power_w=40e3, max_wheel_speed_mps=30.0)
    rows = [
        pack_vehicle_params(),
        pack_vehicle_params(vehicle=VehicleParams(load_transfer="quasi_static")),
        pack_vehicle_params(abs=AbsParams(cycle="bosch")),
        pack_vehicle_params(tyre=TyreParams(tir_file=str(TIR))),
        pack_vehicle_params(tyre=ld),
        pack_vehicle_params(brakes=BrakeParams(distribution="ebd")),
        pack_vehicle_params(vehicle=drive),
        pack_vehicle_params(brakes=fast),
        pack_vehicle_params(abs=AbsParams(enabled=False)),
        pack_vehicle_params(
            vehicle=VehicleParams(load_transfer="quasi_static", traction_control=False),
            tyre=ld,
            brakes=BrakeParams(distribution="ebd", tau_p_s=0.002, max_torque_rate_nmps=1e6),
            abs=AbsParams(cycle="bosch"),
        ),
        pack_vehicle_params(abs=AbsParams(cycle="bosch"), brakes=fast),
        pack_vehicle_params(tyre=TyreParams(surface="ice")),
        pack_vehicle_params(vehicle=VehicleParams(traction_control=False)),
    ]
    vp = np.vstack(rows)
    vp[6, k.P_ACCEL_CAP] = 2.0  # the engine's automatic-acceleration ceiling (ISO 15622)
    return _as_packed_before(vp)


def _as_packed_before(vp: np.ndarray) -> np.ndarray:
    """The rows as packed before the exact lags (1.11b): explicit lags, and the internal
    step the frozen oracle was packed with, ``min(h_max, tau_p / 10, tau_d / 10,
    R_e M g / (40 rate_max))`` (the pool's reapply rates are below rate_max).  The oracle
    cannot know the exact update; it is tested in tests/test_vehicle_fast_actuators.py."""
    vp = vp.copy()
    h_rate = vp[:, k.P_RE] * vp[:, k.P_MASS] * k.G / (40.0 * vp[:, k.P_TB_RATE])
    h = np.minimum(np.minimum(vp[:, k.P_H_MAX], h_rate),
                   np.minimum(vp[:, k.P_TAU_P], vp[:, k.P_TAU_D]) / 10.0)  # fmt: skip
    vp[:, k.P_H_MAX] = h
    vp[:, k.P_EXACT_P] = 0.0
    vp[:, k.P_EXACT_D] = 0.0
    return vp


VP = _rows()
N_ROWS = VP.shape[0]
FEATURES = {  # row -> what it switches on (checked, so that the pool stays honest)
    2: k.P_ABS_BOSCH, 3: k.P_PAC, 4: k.P_LOAD_DEP, 5: k.P_EBD_ON,
    9: k.P_ABS_BOSCH,
}  # fmt: skip


def test_the_row_pool_covers_every_feature():
    for r, col in FEATURES.items():
        assert VP[r, col] == 1.0 and VP[0, col] == 0.0
    assert VP[1, k.P_PITCH_ON] == 0.0 and VP[0, k.P_PITCH_ON] == 1.0  # (1.3) and (1.3b)
    assert VP[8, k.P_ABS_ON] == 0.0 and VP[0, k.P_ABS_ON] == 1.0
    assert VP[12, k.P_TC_ON] == 0.0 and VP[0, k.P_TC_ON] == 1.0  # traction control off
    assert VP[6, k.P_POWER] < VP[0, k.P_POWER] and np.isfinite(VP[6, k.P_ACCEL_CAP])
    assert 0.001 / VP[7, k.P_H_MAX] > 50  # fast actuators: many internal steps per ms
    assert 0.001 < VP[0, k.P_H_MAX]  # the default: one internal step at dt = 1 ms
    assert np.isfinite(VP[7, k.P_ABS_A_END]) and np.isinf(VP[0, k.P_ABS_A_END])


@nb.njit(cache=True)
def _oracle(state, krow, a_req, vp, dt, live, hist):
    """Steps every live row ``n`` times with the frozen row kernel; hist[s] = state."""
    for s in range(hist.shape[0]):
        for i in range(state.shape[0]):
            if live[s, i]:
                ref.vehicle_step_row(state, i, a_req[s, i], vp, krow[i], dt)
        hist[s] = state


@nb.njit(cache=True)
def _blocks(st, krow, a_req, vp, dt, live, hist):
    """The same with :func:`step_block`; hist[s] = the block state, back in rows."""
    pl = np.empty(k.NPL * BS)
    k.lane_params(pl, vp, krow)
    for s in range(hist.shape[0]):
        k.step_block(st, pl, vp, krow, a_req[s], dt, live[s])
        for c in range(k.NS):
            for j in range(BS):
                hist[s, j, c] = st[c * BS + j]


def _random_states(rng, krow, vp):
    """States a stop can reach: rolling, braking, slipping, locked, stopped, pitched."""
    n = krow.size
    state = np.zeros((n, k.NS))
    v0 = rng.choice([0.0, 0.3, 2.0, 10.0, 27.8, 40.0], n) * rng.uniform(0.5, 1.0, n)
    v0[rng.random(n) < 0.1] = 0.0
    for i in range(n):
        ref.init_state_row(state, i, v0[i], vp, krow[i])
    r_e = vp[krow, k.P_RE]
    for axle, (s_om, s_ka, s_tb, s_ab, s_aw, s_t) in enumerate(
        [
            (k.S_OMEGA_F, k.S_KAPPA_F, k.S_TB_F, k.S_ABS_F, k.S_AW_F, k.S_ABS_T_F),
            (k.S_OMEGA_R, k.S_KAPPA_R, k.S_TB_R, k.S_ABS_R, k.S_AW_R, k.S_ABS_T_R),
        ]
    ):
        kappa = -rng.choice([0.0, 0.02, 0.08, 0.15, 0.4, 1.0], n) * rng.random(n)
        kappa[rng.random(n) < 0.15] *= -0.5  # driving slip
        om = state[:, k.S_V] * (1.0 + kappa) / r_e
        om[kappa == -1.0] = 0.0
        state[:, s_om] = np.maximum(om, 0.0)
        state[:, s_ka] = [ref.slip_ratio(state[i, s_om], state[i, k.S_V], r_e[i]) for i in range(n)]
        tmax = vp[krow, k.P_TB_MAX_F if axle == 0 else k.P_TB_MAX_R]
        state[:, s_tb] = tmax * rng.choice([0.0, 0.3, 1.0], n) * rng.random(n)
        bosch = vp[krow, k.P_ABS_BOSCH] > 0.5
        state[:, s_ab] = np.where(bosch, rng.integers(0, 7, n), rng.integers(0, 4, n))
        state[:, s_aw] = rng.normal(0.0, 60.0, n)
        state[:, s_t] = np.where(bosch, rng.uniform(0.0, 0.05, n), 0.0)
    state[:, k.S_A] = rng.uniform(-11.0, 3.0, n)
    state[:, k.S_TD] = rng.choice([0.0, 0.0, 500.0, 2000.0], n)
    pitch = vp[krow, k.P_PITCH_ON] > 0.5
    state[:, k.S_PITCH] = np.where(pitch, rng.normal(0.0, 0.02, n), 0.0)
    state[:, k.S_PITCH_RATE] = np.where(pitch, rng.normal(0.0, 0.2, n), 0.0)
    state[:, k.S_X] = rng.uniform(0.0, 50.0, n)
    return state


def _requests(rng, n_steps, n):
    a = rng.choice(
        [-np.inf, k.FULL_BRAKE_MPS2, -9.0, -4.0, -1.0, -0.1, 0.0, 0.5, 2.0], (n_steps, n)
    )
    hold = rng.random((n_steps, n)) < 0.7  # mostly constant requests, sometimes switching
    for s in range(1, n_steps):
        a[s] = np.where(hold[s], a[s - 1], a[s])
    return a


def _bits(x):
    return np.ascontiguousarray(x).view(np.int64)


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    seed=hs.integers(0, 2**32 - 1),
    pool=hs.lists(hs.integers(0, N_ROWS - 1), min_size=1, max_size=N_ROWS, unique=True),
    dt=hs.sampled_from([0.001, 0.001, 0.0005, 0.002, 0.005, 0.02]),
    p_dead=hs.sampled_from([0.0, 0.0, 0.2, 0.6]),
)
def test_every_lane_of_step_block_is_the_row_step_bit_for_bit(seed, pool, dt, p_dead):
    rng = np.random.default_rng(seed)
    n_steps = 40
    krow = rng.choice(np.array(pool, dtype=np.int64), BS)
    state = _random_states(rng, krow, VP)
    a_req = _requests(rng, n_steps, BS)
    live = rng.random((n_steps, BS)) >= p_dead
    live[:, rng.random(BS) < p_dead / 2] = False  # some lanes dead throughout
    # the block state: the rows' fields, lane innermost; dead lanes hold garbage
    st = np.ascontiguousarray(state.T).reshape(-1).copy()
    dead = ~live.any(axis=0)
    for c in range(k.NS):
        st[c * BS : (c + 1) * BS][dead] = np.nan
    before = st.copy()
    want = np.zeros((n_steps, BS, k.NS))
    got = np.zeros((n_steps, BS, k.NS))
    _oracle(state, krow, a_req, VP, dt, live, want)
    _blocks(st, krow, a_req, VP, dt, live, got)
    for c in range(k.NS):  # never-live lanes: untouched bit for bit (nan payloads too)
        lanes = st[c * BS : (c + 1) * BS][dead]
        assert np.array_equal(_bits(lanes), _bits(before[c * BS : (c + 1) * BS][dead]))
    got[:, dead, :] = want[:, dead, :]
    bad = np.argwhere(_bits(got) != _bits(want))
    assert bad.size == 0, (
        f"first difference at step {bad[0][0]}, lane {bad[0][1]} (row {krow[bad[0][1]]}), "
        f"field {k.STATE_NAMES[bad[0][2]]}: {got[tuple(bad[0])]!r} != {want[tuple(bad[0])]!r}"
    )


def test_a_stop_of_every_row_is_bit_identical_over_its_whole_course():
    """Long courses (to the stop and past it into the standstill hold) for every row."""
    rng = np.random.default_rng(20)
    n_steps = 6000
    krow = np.arange(BS, dtype=np.int64) % N_ROWS
    state = np.zeros((BS, k.NS))
    for i in range(BS):
        ref.init_state_row(state, i, 5.0 + 0.6 * i, VP, krow[i])
    a_req = np.empty((n_steps, BS))
    a_req[:] = rng.choice([-np.inf, -6.0, -4.0], BS)
    a_req[:500, :4] = 1.5  # some lanes drive first
    live = np.ones((n_steps, BS), dtype=bool)
    st = np.ascontiguousarray(state.T).reshape(-1).copy()
    want = np.zeros((n_steps, BS, k.NS))
    got = np.zeros((n_steps, BS, k.NS))
    _oracle(state, krow, a_req, VP, 0.001, live, want)
    _blocks(st, krow, a_req, VP, 0.001, live, got)
    assert (want[-1, :, k.S_V] == 0.0).mean() > 0.8  # most lanes reached their hold
    assert np.array_equal(_bits(got), _bits(want))


def test_step_block_ws_is_step_block():
    """The caller's work array (any contents) gives step_block's lanes bit for bit."""
    rng = np.random.default_rng(5)
    krow = rng.integers(0, N_ROWS, BS).astype(np.int64)
    state = _random_states(rng, krow, VP)
    st1 = np.ascontiguousarray(state.T).reshape(-1).copy()
    st2 = st1.copy()
    pl = np.empty(k.NPL * BS)
    k.lane_params(pl, VP, krow)
    ws = np.full(k.NW * BS, np.nan)
    live = rng.random(BS) < 0.8
    for s in range(50):
        a = np.full(BS, [-np.inf, -3.0, 1.0][s % 3])
        k.step_block(st1, pl, VP, krow, a, 0.002, live)
        k.step_block_ws(st2, pl, VP, krow, a, 0.002, live, ws)
    assert np.array_equal(_bits(st1), _bits(st2))


def test_the_row_api_is_one_lane_of_a_block():
    """vehicle_step_row / vehicle_step / init_state (thin wrappers) equal the oracle."""
    rng = np.random.default_rng(3)
    krow = np.arange(N_ROWS, dtype=np.int64)
    s1 = _random_states(rng, krow, VP)
    s2 = s1.copy()
    for step in range(30):
        for i in range(N_ROWS):
            a = [-np.inf, -3.0, 1.0][(i + step // 10) % 3]
            k.vehicle_step_row(s1, i, a, VP, krow[i], 0.002)
            ref.vehicle_step_row(s2, i, a, VP, krow[i], 0.002)
    assert np.array_equal(_bits(s1), _bits(s2))
    a1 = np.zeros((2, k.NS))
    a2 = np.zeros((2, k.NS))
    k.init_state(a1, 1, 20.0, VP)
    ref.init_state(a2, 1, 20.0, VP)
    k.vehicle_step(a1, 1, -np.inf, VP, 0.001)
    ref.vehicle_step(a2, 1, -np.inf, VP, 0.001)
    assert np.array_equal(_bits(a1), _bits(a2))


def test_init_lanes_is_init_state_row_per_lane():
    krow = np.arange(BS, dtype=np.int64) % N_ROWS
    v0 = np.linspace(-1.0, 40.0, BS)
    pl = np.empty(k.NPL * BS)
    st = np.full(k.NS * BS, np.nan)
    k.lane_params(pl, VP, krow)
    k.init_lanes(st, v0, pl)
    state = np.zeros((BS, k.NS))
    for j in range(BS):
        ref.init_state_row(state, j, v0[j], VP, krow[j])
    assert np.array_equal(st.reshape(k.NS, BS).T, state)
    cols = [k.param_column(c) for c in range(k.NPL)]
    assert np.array_equal(pl.reshape(k.NPL, BS).T, VP[krow][:, cols])
    assert cols[: k.P_TAB] == list(range(k.P_TAB))
    assert cols[k.L_EXACT_P] == k.P_EXACT_P and cols[k.L_EXACT_D] == k.P_EXACT_D
    assert cols[k.L_MU1] == k.P_TAB + 2 * k.N_TAB  # mu(1), the table's last node


# --------------------------------------------------------------------------- drivers
def _stops(n, rng):
    rows = rng.integers(0, N_ROWS, n)
    vp = np.ascontiguousarray(VP[rows])
    v0 = rng.uniform(0.0, 40.0, n)
    v0[::7] = 0.0
    a_req = rng.choice([-np.inf, -8.0, -3.0, -0.5], n)
    return vp, v0, a_req


def test_brake_batch_is_the_oracle_and_independent_of_batch_size_and_threads():
    rng = np.random.default_rng(11)
    n = 2 * BS + 5  # not a multiple of BS
    vp, v0, a_req = _stops(n, rng)
    dt, max_steps = 0.001, 20000
    want = np.zeros((n, k.NM))
    ref.brake_batch_serial(vp, v0, a_req, dt, max_steps, want)
    # most stop, some run out of the budget (slow requests), ABS and lock are met
    assert n / 2 < want[:, k.M_STOPPED].sum() < n and want[:, k.M_ABS_S].max() > 0.0
    assert want[:, k.M_LOCK_S].max() > 0.0
    got = np.zeros((n, k.NM))
    k.brake_batch_serial(vp, v0, a_req, dt, max_steps, got)
    assert np.array_equal(_bits(got), _bits(want))
    threads = nb.get_num_threads()
    try:
        for t in sorted({1, threads}):
            nb.set_num_threads(t)
            par = np.zeros((n, k.NM))
            k.brake_batch(vp, v0, a_req, dt, max_steps, par)
            assert np.array_equal(_bits(par), _bits(want)), f"{t} threads"
    finally:
        nb.set_num_threads(threads)
    perm = rng.permutation(n)
    for lo, hi in [(0, 1), (3, 3 + BS - 1), (1, 1 + BS), (5, n)]:  # sizes and offsets
        idx = perm[lo:hi]
        part = np.zeros((idx.size, k.NM))
        k.brake_batch_serial(
            np.ascontiguousarray(vp[idx]), v0[idx].copy(), a_req[idx].copy(), dt, max_steps, part
        )
        assert np.array_equal(_bits(part), _bits(want[idx]))


def test_brake_batch_shared_row_and_step_budget():
    """One shared row (stride 0), and a budget that ends stops early (not stopped)."""
    vp = VP[:1].copy()
    v0 = np.linspace(5.0, 35.0, BS + 3)
    a_req = np.full(v0.size, -np.inf)
    for max_steps in (0, 1, 700, 100000):
        want = np.zeros((v0.size, k.NM))
        got = np.zeros((v0.size, k.NM))
        ref.brake_batch_serial(vp, v0, a_req, 0.001, max_steps, want)
        k.brake_batch_serial(vp, v0, a_req, 0.001, max_steps, got)
        assert np.array_equal(_bits(got), _bits(want)), max_steps
    assert want[:, k.M_STOPPED].all()


@pytest.mark.parametrize("row", [0, 2, 7, 9])
def test_brake_trace_is_the_oracle(row):
    vp = VP[row : row + 1].copy()
    n = 8000
    out1, out2 = np.zeros((1, k.NM)), np.zeros((1, k.NM))
    tr1, tr2 = np.zeros((n // 3 + 2, k.NS + 1)), np.zeros((n // 3 + 2, k.NS + 1))
    m1 = k.brake_trace(vp, 25.0, -np.inf, 0.001, n, 3, out1, tr1)
    m2 = ref.brake_trace(vp, 25.0, -np.inf, 0.001, n, 3, out2, tr2)
    assert m1 == m2 > 10
    assert np.array_equal(_bits(tr1), _bits(tr2)) and np.array_equal(_bits(out1), _bits(out2))
