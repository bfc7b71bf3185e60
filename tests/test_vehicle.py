"""Validation of the vehicle braking model (issue 3; equations in docs/model.md, section 1).

Reference data (docs/assumptions.md, "Vehicle"):

* Magic Formula presets: MathWorks, "Tire-Road Interaction (Magic Formula)"
  (Simscape Driveline documentation), table of typical B, C, D, E values;
  the page states peak slips of about 0.18 (dry) and 0.09 (wet) and
  mu(1) of about 0.92 on dry tarmac.
* ADAC braking tests of 500+ cars, 100 -> 0 km/h on dry asphalt with ABS:
  mean 36.4 m, best 31.3 m, worst 47.8 m (a van).
* Wet-grip tyre tests at 80.5 km/h (50 mph): 35.7-46.5 m, about 5.4-7.0 m/s^2.
* UN Regulation 13-H: mean fully developed deceleration between 0.8 v0 and 0.1 v0.
* ABS target slip 0.1-0.3, modulation 2-15 Hz (MATLAB ABS example: 0.2);
  the paper (Sec. 5) reports ABS cycling near 22 % slip on a dry road.
"""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys

import numba as nb
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from scipy.optimize import minimize_scalar

from tests.helpers import run_main
from v2xsafety.errors import InputError
from v2xsafety.scenario import Scenario, load_scenario
from v2xsafety.vehicle import (
    MAGIC_FORMULA,
    SURFACES,
    AbsParams,
    TyreParams,
    VehicleParams,
    pack_vehicle_params,
    peak_slip,
    simulate_braking,
)
from v2xsafety.vehicle import kernels as k
from v2xsafety.vehicle.braking import magic_formula_np, run_braking_batch

V100 = 100.0 / 3.6


def scen(*overrides: str) -> Scenario:
    return load_scenario(None, list(overrides))


def stop_m(sc: Scenario, kph: float = 100.0, **kw) -> float:
    return float(simulate_braking(sc, [kph], **kw).metrics["stopping_distance_m"][0])


# ------------------------------------------------------------------ tyre (closed forms)


@pytest.mark.parametrize("surface", SURFACES)
def test_peak_slip_matches_numerical_maximum(surface):
    """eq. (1.7) closed form vs scipy's bounded maximisation of eq. (1.6); tol 1e-6."""
    b, c, d, e = MAGIC_FORMULA[surface]
    res = minimize_scalar(
        lambda x: -magic_formula_np(x, b, c, d, e)[0],
        bounds=(1e-6, 1.0),
        method="bounded",
        options={"xatol": 1e-10},
    )
    kp = peak_slip(b, c, d, e)
    assert kp == pytest.approx(res.x, abs=1e-6)
    assert magic_formula_np(kp, b, c, d, e)[0] == pytest.approx(d, rel=1e-12)


def test_magic_formula_matches_mathworks_statements():
    """MathWorks page: dry peak near 0.18 and mu(1) near 0.92; wet peak near 0.09 (+-0.01)."""
    assert peak_slip(*MAGIC_FORMULA["dry"]) == pytest.approx(0.18, abs=0.01)
    assert peak_slip(*MAGIC_FORMULA["wet"]) == pytest.approx(0.09, abs=0.01)
    assert magic_formula_np(1.0, *MAGIC_FORMULA["dry"])[0] == pytest.approx(0.92, abs=0.01)


@nb.njit(cache=True)
def _table_eval(vp, ks, out):
    for j in range(ks.size):
        out[j, 0], out[j, 1] = k.mf_table(vp, 0, ks[j])


@pytest.mark.parametrize("surface", SURFACES)
def test_tabulated_magic_formula_matches_formula(surface):
    """eq. (1.6a) interpolation vs eq. (1.6): |d mu| < 2e-6, |d slope| < 2e-3 on [-1, 1]."""
    tyre = TyreParams(surface=surface)
    vp = pack_vehicle_params(tyre=tyre)[None, :]
    ks = np.linspace(-1.0, 1.0, 100_001)
    out = np.empty((ks.size, 2))
    _table_eval(vp, ks, out)
    mu, dmu = magic_formula_np(ks, *tyre.coefficients)
    assert np.max(np.abs(out[:, 0] - mu)) < 2e-6
    assert np.max(np.abs(out[:, 1] - dmu)) < 2e-3
    # the exact njit formula agrees with the numpy one
    assert k.magic_formula(0.1, *tyre.coefficients)[0] == pytest.approx(
        magic_formula_np(0.1, *tyre.coefficients)[0], rel=1e-14
    )


def test_slip_ratio_is_the_papers_definition():
    """kappa = (R_e omega - v) / max(R_e omega, v) (paper Sec. 5), 0 at standstill."""
    r = 0.3
    assert k.slip_ratio(0.0, 10.0, r) == -1.0
    assert k.slip_ratio(10.0 / r, 10.0, r) == 0.0
    assert k.slip_ratio(8.0 / r, 10.0, r) == pytest.approx(-0.2)
    assert k.slip_ratio(12.5 / r, 10.0, r) == pytest.approx(0.2)
    assert k.slip_ratio(0.0, 0.0, r) == 0.0


# ------------------------------------------------------------- chassis (closed form)


@pytest.mark.parametrize("a", [2.0, 4.0, 6.0])
def test_constant_deceleration_stop_matches_closed_form(a):
    """Below the tyre limit the stop is s = v0^2/(2a) plus the brake lag's delay.

    With a first-order torque lag tau_p the deceleration is a (1 - exp(-t/tau_p)),
    so s = v0 tau_p + v0^2 / (2 a) - a tau_p^2 / 2 (exact once t >> tau_p).
    Tolerance 0.3 % (slip, wheel inertia and the lag's exponential tail).
    """
    sc = scen()
    tau = sc.brakes.tau_p_s
    res = simulate_braking(sc, [100.0], decel_request=a)
    s_ref = V100 * tau + V100**2 / (2 * a) - a * tau**2 / 2
    assert res.metrics["stopping_distance_m"][0] == pytest.approx(s_ref, rel=3e-3)
    # UN R13-H mean fully developed deceleration equals the request (0.2 %)
    assert res.metrics["mfdd_mps2"][0] == pytest.approx(a, rel=2e-3)
    assert res.metrics["abs_active_s"][0] == 0.0


# -------------------------------------------------------------- real-world braking data


def test_dry_100_kph_abs_within_adac_range():
    """ADAC, 500+ cars, 100 -> 0 km/h dry with ABS: 31.3-47.8 m (mean 36.4 m)."""
    s = stop_m(scen())
    assert 31.3 <= s <= 47.8, s
    # and within 15 % of the fleet mean (the preset's mu_peak = 1.0 is below the
    # mean fleet's implied ~1.08, so we expect to be somewhat longer than 36.4 m)
    assert abs(s - 36.4) / 36.4 < 0.15, s


def test_wet_preset_vs_wet_tyre_tests_documented_gap():
    """Wet tyre tests at 80.5 km/h: 35.7-46.5 m. The MathWorks wet preset (D = 0.82) is
    grippier than those tests: we stop about 9 % shorter than the best tyre. The test
    pins the gap (within 20 % of the lower end, never longer than the upper end) so that
    a change in the model shows up here; see docs/assumptions.md, "Vehicle"."""
    s = stop_m(scen("tyre.surface=wet"), 80.5)
    assert 35.7 * 0.8 <= s <= 46.5, s


@pytest.mark.parametrize("scale,lo,hi", [(0.8, 35.7, 46.5), (0.7, 35.7, 46.5)])
def test_wet_dynamics_reproduce_tyre_tests_with_their_friction(scale, lo, hi):
    """With the wet peak friction in the range the tyre tests imply (5.4-7.0 m/s^2 ->
    mu_peak ~0.57-0.72, i.e. friction_scale 0.7-0.8 on D = 0.82), ABS efficiency and brake
    lag give distances inside the published 35.7-46.5 m at 80.5 km/h."""
    s = stop_m(scen("tyre.surface=wet", f"tyre.friction_scale={scale}"), 80.5)
    assert lo <= s <= hi, s


@pytest.mark.parametrize("surface", ["wet", "dry"])
def test_abs_stops_shorter_than_locked_wheels(surface):
    """On wet asphalt ABS must stop shorter than locked wheels (issue 3); also on dry."""
    s_abs = stop_m(scen(f"tyre.surface={surface}"))
    s_lock = stop_m(scen(f"tyre.surface={surface}", "abs.enabled=false"))
    assert s_abs < s_lock
    if surface == "wet":
        assert s_abs < 0.9 * s_lock  # mu_peak / mu(1) = 0.82 / 0.64 on the wet preset


@pytest.mark.parametrize("surface", ["dry", "wet"])
def test_abs_holds_slip_near_the_peak(surface):
    """While ABS acts (v > 5 m/s), per axle: the mean |slip| lies within 0.5-1.2 x the
    preset's peak slip and the mean friction used is >= 85 % of the peak; the ABS cycles
    at 2-20 Hz (typical ABS: 2-15 Hz; our idealised valves cycle faster on the steep wet
    curve, ~16-19 Hz); no wheel locks above the cut-off."""
    sc = scen(f"tyre.surface={surface}")
    res = simulate_braking(sc, [100.0], trace=True, trace_every=1)
    tr = res.trace
    coef = sc.tyre.coefficients
    kp = peak_slip(*coef)
    for axle in ("front", "rear"):
        act = (tr[f"abs_{axle}"] != k.ABS_OFF) & (tr["v_mps"] > 5.0)
        assert act.sum() > 1000
        slip = -tr[f"slip_{axle}"][act]
        assert 0.5 * kp < float(np.mean(slip)) < 1.2 * kp, (axle, np.mean(slip), kp)
        mu = magic_formula_np(slip, *coef)[0]
        assert np.mean(mu) >= 0.85 * coef[2], (axle, np.mean(mu))
        releases = np.sum(np.diff((tr[f"abs_{axle}"] == k.ABS_RELEASE).astype(int)) == 1)
        hz = releases / (act.sum() * sc.sim.dt_s)
        assert 2.0 <= hz <= 20.0, hz
    assert res.metrics["wheel_locked_s"][0] == 0.0
    assert res.metrics["max_slip_front"][0] < 0.5
    assert res.metrics["max_slip_rear"][0] < 0.5


A_HARSH = 9.0  # [m/s^2] a harsh stop just below the dry road's capacity


def test_load_transfer_raises_rear_slip():
    """Paper Sec. 5: in a harsh stop load transfer reduces the rear tyres' capacity, so rear
    slip exceeds front slip. At a 9 m/s^2 request with the 80/20 brake split (the ideal
    split is (b + h a/g)/L = 0.82 there): rear > front with the default CG height; with
    h -> 0.05 m (almost no transfer, ideal split 0.62) the order reverses."""
    hi = simulate_braking(scen(), [100.0], decel_request=A_HARSH, trace=True, trace_every=1)
    lo = simulate_braking(
        scen("vehicle.cg_height_m=0.05"), [100.0], decel_request=A_HARSH, trace=True,
        trace_every=1,
    )  # fmt: skip
    m = hi.trace["v_mps"] > 10.0
    assert np.mean(-hi.trace["slip_rear"][m]) > 1.1 * np.mean(-hi.trace["slip_front"][m])
    m = lo.trace["v_mps"] > 10.0
    assert np.mean(-lo.trace["slip_rear"][m]) < np.mean(-lo.trace["slip_front"][m])
    # quasi-static transfer M a h / L (eq. 1.3) at the steady deceleration
    veh = VehicleParams()
    m = hi.trace["v_mps"] > 10.0
    fz_f = np.median(hi.trace["fz_front_n"][m])
    static = veh.mass_kg * k.G * (veh.wheelbase_m - veh.cg_to_front_axle_m) / veh.wheelbase_m
    expected = static + veh.mass_kg * A_HARSH * veh.cg_height_m / veh.wheelbase_m
    assert fz_f == pytest.approx(expected, rel=0.01)


# ----------------------------------------------------------------------------- numerics


@pytest.mark.parametrize(
    "overrides,decel",
    [((), None), (("tyre.surface=wet",), None), (("abs.enabled=false",), None),
     (("tyre.surface=wet", "abs.enabled=false"), None), ((), 4.0)],
)  # fmt: skip
def test_halving_the_step_changes_stopping_distance_below_1_percent(overrides, decel):
    sc = scen(*overrides)
    s1 = stop_m(sc, decel_request=decel, dt=0.001)
    s2 = stop_m(sc, decel_request=decel, dt=0.0005)
    assert abs(s2 - s1) / s1 < 0.01, (s1, s2)


@pytest.mark.parametrize("a", [1.0, 3.0])
def test_low_speed_is_not_stiff(a):
    """Below 3 m/s the wheel mode's eigenvalue (~ -8500/v 1/s) is far beyond explicit
    Euler's 2/dt; the linearly implicit step (1.11) keeps the measured deceleration at the
    request (1e-2 m/s^2) with no slip oscillation (no sign changes) down to the stop."""
    res = simulate_braking(scen(), [20.0], decel_request=a, trace=True, trace_every=1)
    tr = res.trace
    m = (tr["v_mps"] > 0.0) & (tr["v_mps"] < 3.0) & (tr["time_s"] > 0.5)
    assert m.sum() > 100
    assert np.max(np.abs(tr["a_mps2"][m] + a)) < 1e-2
    assert np.all(np.diff(np.sign(tr["slip_front"][m])) == 0)
    assert np.all(np.diff(np.sign(tr["slip_rear"][m])) == 0)


def _mixed_batch(n: int):
    rows, v0, ar = [], [], []
    for j in range(n):
        surf = SURFACES[j % 4]
        sc = scen(f"tyre.surface={surf}", f"abs.enabled={'true' if j % 3 else 'false'}")
        rows.append(pack_vehicle_params(sc))
        v0.append((40.0 + 7.0 * j % 120) / 3.6)
        ar.append(-np.inf if j % 5 else -3.0)
    return np.vstack(rows), np.array(v0), np.array(ar)


def test_bit_identical_across_repeats_batch_sizes_and_threads():
    vp, v0, ar = _mixed_batch(23)
    dt, steps = 0.001, 60_000
    ref = run_braking_batch(vp, v0, ar, dt, steps)
    assert np.array_equal(ref, run_braking_batch(vp, v0, ar, dt, steps))
    for j in (0, 7, 22):
        one = run_braking_batch(vp[j : j + 1], v0[j : j + 1], ar[j : j + 1], dt, steps)
        assert np.array_equal(one[0], ref[j])
    big = run_braking_batch(np.vstack([vp, vp]), np.r_[v0, v0], np.r_[ar, ar], dt, steps)
    assert np.array_equal(big[:23], ref) and np.array_equal(big[23:], ref)
    old = nb.get_num_threads()
    try:
        for th in sorted({1, nb.config.NUMBA_NUM_THREADS}):
            nb.set_num_threads(th)
            assert np.array_equal(run_braking_batch(vp, v0, ar, dt, steps), ref)
    finally:
        nb.set_num_threads(old)


@pytest.mark.parametrize(
    ("v0", "a_req", "dt", "field"),
    [
        (20.0, 0.0, 0.001, r"a_req\[1\] = 0.0 "),  # holds its speed: no stop, no end
        (20.0, 2.5, 0.001, r"a_req\[1\] = 2.5 "),  # a drive request
        (20.0, -1e-300, 0.001, r"a_req\[1\] = -1e-300 "),  # stops after ~1e301 s
        (20.0, np.nan, 0.001, r"a_req\[1\] = nan "),
        (-1.0, -3.0, 0.001, r"v0_mps\[1\] = -1.0 "),
        (np.inf, -3.0, 0.001, r"v0_mps\[1\] = inf "),
        (20.0, -3.0, 0.0, "dt = 0.0 "),
        (20.0, -3.0, "1 ms", "dt = '1 ms' is not a number"),
    ],
)
def test_internal_batch_refuses_what_never_stops_before_running(v0, a_req, dt, field):
    # before, a request >= 0 ran to a step budget of ~1.3e8 steps (it looked like a hang)
    vp = pack_vehicle_params(scen())[None, :]
    with pytest.raises(InputError, match=rf"^{field}.*allowed"):
        run_braking_batch(vp, np.array([20.0, v0]), np.array([-3.0, a_req]), dt)
    # the bounds themselves run: full braking (-inf) and the smallest request
    out = run_braking_batch(vp, np.array([20.0, 20.0]), np.array([-np.inf, -0.1]), 0.001)
    assert np.all(out[:, k.M_STOPPED] == 1.0)


@nb.njit(cache=True)
def _stop_then_hold(vp, v0, dt, n_hold, a_after):
    state = np.zeros((1, k.NS))
    k.init_state(state, 0, v0, vp)
    n = 0
    while state[0, k.S_V] > 0.0 and n < 200_000:
        k.vehicle_step(state, 0, -np.inf, vp, dt)
        n += 1
    hist = np.empty((n_hold, 4))
    for j in range(n_hold):
        k.vehicle_step(state, 0, -np.inf, vp, dt)
        hist[j, 0] = state[0, k.S_X]
        hist[j, 1] = state[0, k.S_V]
        hist[j, 2] = state[0, k.S_A]
        hist[j, 3] = state[0, k.S_OMEGA_F] + state[0, k.S_OMEGA_R]
    drive = np.empty(n_hold)
    for j in range(n_hold):
        k.vehicle_step(state, 0, a_after, vp, dt)
        drive[j] = state[0, k.S_A]
    return hist, drive, state[0, k.S_V]


def test_standstill_is_held_without_chatter_and_throttle_drives_off():
    """vehicle_step is callable from other njit code; at the stop the vehicle is held
    exactly (x constant, v = a = omega = 0 for 2 s); a positive request then drives it
    off and the measured acceleration settles at the request (2 %)."""
    vp = pack_vehicle_params()[None, :]
    hist, drive, v_end = _stop_then_hold(vp, V100, 0.001, 2000, 1.5)
    assert np.all(hist[:, 0] == hist[0, 0])
    assert np.all(hist[:, 1:] == 0.0)
    assert v_end > 0.0
    assert drive[-1] == pytest.approx(1.5, rel=0.02)


def test_full_brake_convention():
    """a_req <= FULL_BRAKE_MPS2 (e.g. -inf) applies the largest torque on both axles."""
    sc = scen("abs.enabled=false")
    vp = pack_vehicle_params(sc)[None, :]
    for a in (-np.inf, k.FULL_BRAKE_MPS2, -1e9):
        state = np.zeros((1, k.NS))
        k.init_state(state, 0, V100, vp)
        for _ in range(1000):
            k.vehicle_step(state, 0, a, vp, 0.001)
        assert state[0, k.S_TB_F] == pytest.approx(sc.brakes.max_torque_front_nm)
        assert state[0, k.S_TB_R] == pytest.approx(sc.brakes.max_torque_rear_nm)


# ------------------------------------------------------------ physical properties (hypothesis)

_settings = settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])


@_settings
@given(
    kph=st.floats(3.0, 200.0),
    surface=st.sampled_from(SURFACES),
    abs_on=st.booleans(),
    scale=st.floats(0.3, 1.5),
    mass=st.floats(800.0, 3500.0),
    h=st.floats(0.3, 0.9),
    decel=st.one_of(st.none(), st.floats(0.5, 12.0)),
)
def test_trajectories_are_physical(kph, surface, abs_on, scale, mass, h, decel):
    sc = scen(
        f"tyre.surface={surface}",
        f"abs.enabled={'true' if abs_on else 'false'}",
        f"tyre.friction_scale={scale!r}",
        f"vehicle.mass_kg={mass!r}",
        f"vehicle.cg_height_m={h!r}",
    )
    res = simulate_braking(sc, [kph], decel_request=decel, trace=True, trace_every=1)
    tr = res.trace
    assert res.stopped[0]
    for name, col in tr.items():
        if name != "requested_accel_mps2":
            assert np.all(np.isfinite(col)), name
    # null (NaN) exactly where full braking is requested, the constant request elsewhere
    assert np.array_equal(np.isnan(tr["requested_accel_mps2"]), tr["full_braking"])
    assert tr["full_braking"].all() == (decel is None)
    assert np.all(tr["v_mps"] >= 0.0)
    assert np.all(tr["omega_front_radps"] >= 0.0) and np.all(tr["omega_rear_radps"] >= 0.0)
    assert np.all(np.diff(tr["x_m"]) >= 0.0)
    assert np.all(np.abs(tr["slip_front"]) <= 1.0) and np.all(np.abs(tr["slip_rear"]) <= 1.0)
    assert all(math.isfinite(v) for v in res.summary().values())


@_settings
@given(
    kph=st.floats(10.0, 180.0),
    dk=st.floats(5.0, 60.0),
    surface=st.sampled_from(SURFACES),
    abs_on=st.booleans(),
)
def test_stopping_distance_rises_with_speed(kph, dk, surface, abs_on):
    sc = scen(f"tyre.surface={surface}", f"abs.enabled={'true' if abs_on else 'false'}")
    d = simulate_braking(sc, [kph, kph + dk]).metrics["stopping_distance_m"]
    assert d[1] > d[0]


@_settings
@given(
    scale=st.floats(0.3, 1.3),
    ratio=st.floats(1.1, 2.0),
    surface=st.sampled_from(SURFACES),
    abs_on=st.booleans(),
    kph=st.floats(30.0, 150.0),
)
def test_stopping_distance_falls_with_friction(scale, ratio, surface, abs_on, kph):
    hi = min(scale * ratio, 1.5)
    common = (f"tyre.surface={surface}", f"abs.enabled={'true' if abs_on else 'false'}")
    s_lo = stop_m(scen(*common, f"tyre.friction_scale={scale!r}"), kph)
    s_hi = stop_m(scen(*common, f"tyre.friction_scale={hi!r}"), kph)
    assert s_hi < s_lo


# --------------------------------------------------------------------------- API and params


def test_pack_vehicle_params_layout_and_batches():
    sc = scen("tyre.surface=snow", "tyre.friction_scale=0.5", "abs.enabled=false")
    row = pack_vehicle_params(sc)
    assert row.shape == (k.NP,)
    assert row[k.P_MASS] == 1580.0 and row[k.P_RE] == 0.30 and row[k.P_WHEELBASE] == 2.34
    assert row[k.P_MF_D] == pytest.approx(0.15)
    assert row[k.P_ABS_ON] == 0.0
    assert row[k.P_KAPPA_PEAK] == pytest.approx(peak_slip(*MAGIC_FORMULA["snow"]))
    both = np.vstack([row, pack_vehicle_params(abs=AbsParams(enabled=True))])
    assert both.shape == (2, k.NP)
    assert len(k.STATE_NAMES) == k.NS


def test_simulate_braking_rejects_bad_input():
    from v2xsafety.errors import InputError

    with pytest.raises(InputError, match="speeds_kph"):
        simulate_braking(None, [-1.0])
    with pytest.raises(InputError, match="decel_request"):
        simulate_braking(None, [50.0], decel_request=0.0)
    # before, 1e-6 m/s^2 ran ~18 s to the step budget and returned stopped=False
    for tiny in (1e-6, 0.099, True):
        with pytest.raises(InputError, match=r"decel_request = .* allowed \[0.1, 50\] m/s\^2"):
            simulate_braking(None, [50.0], decel_request=tiny)
    # the smallest request stops as the closed form v^2 / (2 a) says (0.1 %: the lag's share)
    smallest = simulate_braking(None, [50.0], decel_request=0.1).metrics["stopping_distance_m"]
    assert smallest[0] == pytest.approx((50.0 / 3.6) ** 2 / 0.2, rel=1e-3)
    with pytest.raises(InputError, match=r"dt = 0.06 is out of range: allowed \(0, 0.05\]"):
        simulate_braking(None, [50.0], dt=0.06)
    with pytest.raises(InputError, match="abs.reapply_slip_factor"):
        scen("abs.reapply_slip_factor=1.5")
    # a vehicle index means something only with a scenario's platoon (it was ignored)
    for source in (None, scen().vehicle_sections(0)):
        for bad in (5, 1, True, 0.0):
            with pytest.raises(InputError, match=r"^vehicle .* out of range: allowed 0 \("):
                simulate_braking(source, [50.0], vehicle=bad)
    with pytest.raises(InputError, match=r"vehicle 5 is out of range: allowed 0 to 1"):
        simulate_braking(scen(), [50.0], vehicle=5)


# ---------------------------------------------------------------------------------- CLI


def run_cli(*args: str) -> subprocess.CompletedProcess:
    env = dict(os.environ)
    env.pop("COLUMNS", None)
    return subprocess.run(
        [sys.executable, "-m", "v2xsafety.cli", *args],
        capture_output=True,
        text=True,
        timeout=1200,  # a hang guard only (a cold compile under load)
        env=env,
    )


def test_cli_brake_json_keys_and_values():
    proc = run_cli("brake", "--json", "--surface", "wet", "--speed-kph", "80")
    assert proc.returncode == 0, proc.stderr
    out = json.loads(proc.stdout)
    assert list(out) == [
        "stopping_distance_m", "stopping_time_s", "max_decel_mps2", "mfdd_mps2",
        "average_decel_mps2", "max_slip_front", "max_slip_rear", "abs_active_s",
        "wheel_locked_s", "lateral_reserve_front", "lateral_reserve_rear",
        "mean_decel_mps2",  # deprecated alias of mfdd_mps2
    ]  # fmt: skip
    sc = scen("tyre.surface=wet")
    assert out["stopping_distance_m"] == pytest.approx(stop_m(sc, 80.0), rel=1e-12)
    assert out["abs_active_s"] > 0 and out["wheel_locked_s"] == 0.0
    locked = json.loads(run_cli("brake", "--json", "--no-abs", "--surface", "wet").stdout)
    assert locked["wheel_locked_s"] > 1.0 and locked["max_slip_front"] == 1.0
    # ABS keeps some cornering force; a locked axle keeps almost none (eq. 1.13)
    assert out["lateral_reserve_front"] > 0.3 and locked["lateral_reserve_front"] < 0.05


def test_cli_brake_trace_and_resolved_scenario(tmp_path):
    import pyarrow.csv as pcsv
    import pyarrow.parquet as pq

    pqf = tmp_path / "t.parquet"
    proc = run_cli(
        "brake", "--trace", str(pqf), "--decel-request", "5", "--set", "sim.trace_every=5"
    )
    assert proc.returncode == 0, proc.stderr
    table = pq.read_table(pqf)
    for col in ("time_s", "x_m", "v_mps", "a_mps2", "omega_front_radps", "omega_rear_radps",
                "slip_front", "slip_rear", "brake_torque_front_nm", "brake_torque_rear_nm",
                "abs_front", "abs_rear"):  # fmt: skip
        assert col in table.column_names
    assert table.column("v_mps").to_numpy()[-1] == 0.0
    sc = load_scenario(str(pqf) + ".scenario.toml")
    assert sc.sim.trace_every == 5
    csvf = tmp_path / "t.csv"
    assert run_cli("brake", "--trace", str(csvf), "--speed-kph", "30").returncode == 0
    assert pcsv.read_csv(csvf).num_rows > 10
    assert (tmp_path / "t.csv.scenario.toml").exists()


@pytest.mark.parametrize(
    "args,needles",
    [
        (("--speed-kph", "0"), ("--speed-kph", "(0, 300] km/h")),
        (("--speed-kph", "abc"), ("--speed-kph", "not a number")),
        (("--decel-request", "-2"), ("--decel-request", "[0.1, 50] m/s^2")),
        (("--decel-request", "1e-6"), ("--decel-request", "[0.1, 50] m/s^2", "road load")),
        (("--dt", "0.07"), ("--dt", "sim.dt_s", "[1e-05, 0.05] s")),
        (("--surface", "mud"), ("--surface", "dry, wet, snow, ice")),
        (("--set", "abs.cutoff_speed_mps=20"), ("abs.cutoff_speed_mps", "[0, 10] m/s")),
        (("--trace", "x.txt"), ("x.txt", ".parquet or .csv")),
        (("missing.toml",), ("missing.toml", "does not exist")),
    ],
)
def test_cli_brake_bad_input(args, needles):
    proc = run_main("brake", *args)  # in process (tests/helpers.py): the checks need no new one
    assert proc.returncode == 2, (proc.stdout, proc.stderr)
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ")
    assert "Traceback" not in proc.stderr
    for n in needles:
        assert n in lines[0], (n, lines[0])
