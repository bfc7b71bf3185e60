"""Fast first-order lags updated exactly instead of by internal steps (issue 20, item 2).

A lag (the brake's (1.9), the powertrain's (1.8)) whose ``tau / 10`` is below the internal
step the rest of the model needs (1.11b) is advanced exactly over each internal step h
(its share ``1 - exp(-h / tau)`` of the gap, the rate limit clipping the step's change);
slower lags keep the explicit update, bit for bit the earlier kernel.  Checked here:

* packing: the default and the paper's rows keep their internal step and explicit lags,
  a fast actuator (tau_p = 1 ms, 1e7 N m/s) no longer forces 87 internal steps per ms;
* closed forms: the step response ``T_max (1 - exp(-t / tau))`` of the lag (to 1e-12
  relative), the ramp ``rate t`` under the rate limit (1e-12), and after the ramp the
  exponential approach ``T_max - rate tau exp(-(t - t_1) / tau)``, which the update never
  lags and leads by at most one step's ramp (``rate dt``);
* a fine-step reference: the old scheme (the frozen oracle, tests/reference) at dt / 100
  against the new one at dt = 1 ms: stopping distance within 0.5 %, largest slip within
  0.01 (the slip cycle and no ABS, both load transfers), and a drive with a fast
  powertrain (speed after 3 s within 0.5 %); the Bosch cycle keeps resolving a fast
  build-up by internal steps (its phase 2 interrupts it), bit for bit as before;
* hypothesis: the brake torque stays within [0, T_max] and approaches a constant request
  monotonically, never crossing it, for any tau_p, rate and dt, explicit or exact.
"""

from __future__ import annotations

import importlib.resources
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as hs

from tests.reference import row_kernel_39dd5d4 as ref
from v2xsafety.scenario import load_scenario
from v2xsafety.vehicle import (
    AbsParams,
    BrakeParams,
    VehicleParams,
    pack_vehicle_params,
)
from v2xsafety.vehicle import kernels as k
from v2xsafety.vehicle.braking import exact_lags, internal_step

FAST = BrakeParams(tau_p_s=0.001, max_torque_rate_nmps=1e7)
NO_ABS = AbsParams(enabled=False)


def _old_packing(row: np.ndarray) -> np.ndarray:
    """The row as packed before this change: explicit lags and the earlier internal step
    ``min(h_max, tau_p / 10, tau_d / 10, R_e M g / (40 rate_max))`` (rate_max >= the
    reapply rate here)."""
    row = row.copy()
    h_rate = row[k.P_RE] * row[k.P_MASS] * k.G / (40.0 * row[k.P_TB_RATE])
    row[k.P_H_MAX] = min(row[k.P_H_MAX], h_rate, row[k.P_TAU_P] / 10, row[k.P_TAU_D] / 10)
    row[k.P_EXACT_P] = row[k.P_EXACT_D] = 0.0
    return row


def _trace(row, v0, a_req, dt, seconds):
    n = int(round(seconds / dt))
    out = np.zeros((1, k.NM))
    buf = np.zeros((n + 2, k.NS + 1))
    m = k.brake_trace(row[None, :], v0, a_req, dt, n, 1, out, buf)
    return buf[:m]


# ------------------------------------------------------------------------------ packing
def test_the_default_and_the_papers_rows_keep_their_step_and_explicit_lags():
    row = pack_vehicle_params()
    veh = VehicleParams()
    assert row[k.P_H_MAX] == veh.wheel_radius_m * veh.mass_kg * k.G / (40.0 * 1.0e5)
    assert row[k.P_EXACT_P] == row[k.P_EXACT_D] == 0.0
    for case in ("case1", "case2"):
        sc = load_scenario(importlib.resources.files("v2xsafety") / "data" / f"{case}.toml")
        for i in range(sc.platoon.n_vehicles):
            r = pack_vehicle_params(sc.vehicle_sections(i))
            assert r[k.P_EXACT_P] == r[k.P_EXACT_D] == 0.0
            assert r[k.P_H_MAX] == _old_packing(r)[k.P_H_MAX]


def test_the_bosch_cycle_keeps_resolving_a_fast_build_up():
    """Its phase 2 interrupts the build-up on the wheel's deceleration (1.10b): the
    actuator's rate bounds the step as before, the lags stay explicit, the row unchanged."""
    row = pack_vehicle_params(brakes=FAST, abs=AbsParams(cycle="bosch"))
    assert row[k.P_EXACT_P] == row[k.P_EXACT_D] == 0.0
    assert row[k.P_H_MAX] == _old_packing(row)[k.P_H_MAX] < 1.2e-5


@pytest.mark.parametrize("abs_", [AbsParams(), NO_ABS, AbsParams(cycle="bosch", enabled=False)])
def test_a_fast_actuator_forces_no_internal_steps(abs_):
    veh = VehicleParams()
    row = pack_vehicle_params(brakes=FAST, abs=abs_)
    assert exact_lags(veh, FAST, abs_) == (True, False)
    assert (row[k.P_EXACT_P], row[k.P_EXACT_D]) == (1.0, 0.0)
    h = internal_step(veh, FAST, abs_)
    assert row[k.P_H_MAX] == h >= 1e-3  # dt = 1 ms is one internal step
    assert 0.001 / _old_packing(row)[k.P_H_MAX] > 80  # before: 87 internal steps per ms
    # the ABS's own gradients still bound the step where they are fast
    quick = AbsParams(release_rate_nmps=1e7)
    t_ref = veh.wheel_radius_m * veh.mass_kg * k.G
    assert internal_step(veh, FAST, quick) == pytest.approx(t_ref / 4e8, rel=1e-12)
    # a fast powertrain lag likewise
    assert exact_lags(VehicleParams(powertrain_tau_s=0.005), BrakeParams(), AbsParams()) == (
        False,
        True,
    )


# ------------------------------------------------------------------------- closed forms
@pytest.mark.parametrize("dt", [1e-3, 2e-3])
def test_step_response_of_the_lag_is_the_closed_form(dt):
    """ABS off, full braking: T_req = T_max constant, the rate limit never binds
    (rate tau = 1e4 N m > T_max), so T_b(t) = T_max (1 - exp(-t / tau_p)) at every step,
    also with two internal steps per dt."""
    row = pack_vehicle_params(brakes=FAST, abs=NO_ABS)
    assert row[k.P_EXACT_P] == 1.0
    tr = _trace(row, 20.0, -math.inf, dt, 0.02)
    t = tr[:, 0]
    for col, tmax in ((k.S_TB_F, 6000.0), (k.S_TB_R, 3000.0)):
        want = -tmax * np.expm1(-t / 0.001)
        np.testing.assert_allclose(tr[:, 1 + col], want, rtol=1e-12, atol=1e-9)


def test_ramp_under_the_rate_limit_then_the_exponential_approach():
    """tau_p = 1 ms, rate 2e5 N m/s: T_b = rate t until T_max - T_b = rate tau (t_1), then
    T_max - rate tau exp(-(t - t_1) / tau)."""
    tau, rate, dt = 0.001, 2.0e5, 1e-3
    row = pack_vehicle_params(
        brakes=BrakeParams(tau_p_s=tau, max_torque_rate_nmps=rate), abs=NO_ABS
    )
    assert row[k.P_EXACT_P] == 1.0 and row[k.P_H_MAX] >= dt
    tr = _trace(row, 20.0, -math.inf, dt, 0.06)
    t = tr[:, 0]
    for col, tmax in ((k.S_TB_F, 6000.0), (k.S_TB_R, 3000.0)):
        got = tr[:, 1 + col]
        t1 = (tmax - rate * tau) / rate
        exact = np.where(t <= t1, rate * t, tmax - rate * tau * np.exp(-(t - t1) / tau))
        ramp = t + dt <= t1
        np.testing.assert_allclose(got[ramp], rate * t[ramp], rtol=1e-12)
        lead = got - exact
        assert lead.min() >= -1e-9 * tmax  # never behind the exact solution
        assert lead.max() <= rate * dt  # at most one step's ramp ahead
        assert got.max() <= tmax and abs(got[-1] - tmax) < 1e-6 * tmax


# ------------------------------------------------------------- the fine-step reference
def _oracle_stop(row, dt):
    out = np.zeros((1, k.NM))
    ref.brake_batch_serial(row[None, :].copy(), np.array([100 / 3.6]), np.array([-np.inf]), dt,
                           10**7, out)  # fmt: skip
    return out[0]


def _new_stop(row, dt):
    out = np.zeros((1, k.NM))
    k.brake_batch_serial(row[None, :].copy(), np.array([100 / 3.6]), np.array([-np.inf]), dt,
                         10**6, out)  # fmt: skip
    return out[0]


@pytest.mark.parametrize(
    ("load_transfer", "abs_"),
    [
        ("pitch", AbsParams()),
        ("quasi_static", AbsParams()),
        ("pitch", NO_ABS),
        ("quasi_static", NO_ABS),
    ],
)
def test_exact_lags_at_1_ms_match_the_old_scheme_at_10_us(load_transfer, abs_):
    row = pack_vehicle_params(vehicle=VehicleParams(load_transfer=load_transfer), brakes=FAST,
                              abs=abs_)  # fmt: skip
    new = _new_stop(row, 1e-3)
    old = _oracle_stop(_old_packing(row), 1e-5)
    assert new[k.M_STOPPED] == old[k.M_STOPPED] == 1.0
    assert new[k.M_DIST] == pytest.approx(old[k.M_DIST], rel=0.005)
    for col in (k.M_SLIP_F, k.M_SLIP_R):
        assert new[col] == pytest.approx(old[col], abs=0.01)


def test_a_fast_powertrain_matches_the_old_scheme():
    row = pack_vehicle_params(vehicle=VehicleParams(powertrain_tau_s=0.005))
    assert (row[k.P_EXACT_P], row[k.P_EXACT_D]) == (0.0, 1.0)
    new = _trace(row, 1.0, 2.0, 1e-3, 3.0)
    old_row = _old_packing(row)
    n = 300000
    out = np.zeros((1, k.NM))
    buf = np.zeros((n + 2, k.NS + 1))
    m = ref.brake_trace(old_row[None, :], 1.0, 2.0, 1e-5, n, 1000, out, buf)
    old = buf[:m]
    assert new[-1, 0] == pytest.approx(old[-1, 0]) == pytest.approx(3.0)
    assert new[-1, 1 + k.S_V] == pytest.approx(old[-1, 1 + k.S_V], rel=0.005)
    assert new[:, 1 + k.S_TD].min() >= 0.0


# ------------------------------------------------------------------------- properties
@settings(max_examples=40, deadline=None)
@given(
    tau=hs.sampled_from([1e-4, 5e-4, 1e-3, 0.002, 0.01, 0.05, 0.3, 1.0]),
    rate=hs.sampled_from([1e3, 1e4, 1e5, 1e6, 1e7]),
    dt=hs.sampled_from([1e-4, 1e-3, 2e-3, 5e-3]),
    share=hs.floats(0.0, 1.0),
    brake=hs.booleans(),
    v0=hs.sampled_from([0.0, 5.0, 30.0]),
)
def test_brake_torque_stays_in_range_and_approaches_monotonically(tau, rate, dt, share, brake, v0):
    row = pack_vehicle_params(brakes=BrakeParams(tau_p_s=tau, max_torque_rate_nmps=rate),
                              abs=NO_ABS)  # fmt: skip
    assert row[k.P_EXACT_P] == (1.0 if tau / 10 < row[k.P_H_MAX] else 0.0)
    vp = row[None, :]
    state = np.zeros((1, k.NS))
    k.init_state(state, 0, v0, vp)
    tmax = (6000.0, 3000.0)
    state[0, k.S_TB_F] = share * tmax[0]
    state[0, k.S_TB_R] = (1.0 - share) * tmax[1]
    a_req = -math.inf if brake else 0.0  # T_req = T_max, or 0 (a release)
    for _ in range(300):
        before = state[0, [k.S_TB_F, k.S_TB_R]].copy()
        k.vehicle_step(state, 0, a_req, vp, dt)
        after = state[0, [k.S_TB_F, k.S_TB_R]]
        for axle in (0, 1):
            assert 0.0 <= after[axle] <= tmax[axle]
            if brake:
                assert before[axle] <= after[axle] <= tmax[axle]
            else:
                assert 0.0 <= after[axle] <= before[axle]
    n_dt = 300 * dt
    if brake and n_dt > 20 * tau and n_dt * rate > 2 * tmax[0]:  # the request is reached
        assert state[0, k.S_TB_F] == pytest.approx(tmax[0], rel=1e-6)
