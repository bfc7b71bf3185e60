"""The pitch mode of the sprung body as the load-transfer model (docs/model.md, eq. 1.3b).

Typical values (Gillespie, *Fundamentals of Vehicle Dynamics*, SAE 1992, ch. 5-6):
passenger-car ride frequencies about 1.0-1.5 Hz (front below rear), suspension damping
ratios 0.2-0.4, pitch dynamic index k^2 / (l_f l_r) near 1.  The defaults are 1.2 / 1.4 Hz,
damping ratio 0.3 and index 1 (docs/assumptions.md, "Vehicle").

Tolerances (stated once, used below):

* steady deceleration (transient decayed, e^(-zeta omega t) < 1e-5): front load within
  1e-4 of the transfer M |a| h / L from the quasi-static one at the measured a, and within
  2e-3 of the closed form at the requested a (the feed-forward tracks the request to
  about 1e-3); pitch angle within 1e-3 (relative) of (1 - eps) M |a| h / K;
* step in deceleration (brake lag 2 ms, rate 1e7 N m/s: a step to within ~5 ms): peak of
  the rear-load dip within 0.5 % of the peak of H(s) = (K + C s) / (I_y s^2 + C s + K),
  and its time within 15 ms;
* ``load_transfer = "quasi_static"``: bit for bit the values main computed before the pitch
  mode existed (commit 54a087f, recorded below);
* axle loads: in [0, M g], summing to M g within 1e-9 M g;
* platoon: slip on the driving side at most kappa* + 0.02 (as tests/test_physics.py),
  deceleration at most CAP_TOL mu_peak g + F_res(v_max) / M (+1e-9), speed at most
  v0 + max_drive_accel_mps2 t (+1e-9).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st
from scipy import signal

from v2xsafety.errors import InputError
from v2xsafety.experiments import simulate_platoon
from v2xsafety.experiments.paper import case_scenario
from v2xsafety.scenario import load_scenario
from v2xsafety.vehicle import (
    SURFACES,
    VehicleParams,
    pack_vehicle_params,
    peak_slip,
    simulate_braking,
)
from v2xsafety.vehicle import kernels as k
from v2xsafety.vehicle.braking import internal_step, pack_platoon_vehicles, pitch_mode
from v2xsafety.vehicle.params import AbsParams, BrakeParams, TyreParams

G = k.G
SLIP_TOL = 0.02
FAST = ("brakes.tau_p_s=0.002", "brakes.max_torque_rate_nmps=1e7")


def scen(*overrides: str):
    return load_scenario(None, list(overrides))


def _trace(sc, kph, decel, dt=1e-3):
    return simulate_braking(sc, [kph], decel_request=decel, trace=True, trace_every=1, dt=dt)


def _geometry(veh):
    lw, lf = veh.wheelbase_m, veh.cg_to_front_axle_m
    return veh.mass_kg, veh.cg_height_m, lw, lf, veh.mass_kg * G * (lw - lf) / lw


# ------------------------------------------------------------------- parameters


def test_defaults_are_typical_passenger_car_values():
    """Gillespie ch. 5-6: ride 1.0-1.5 Hz, damping ratio 0.2-0.4, dynamic index ~1."""
    for preset in ("car", "van"):
        veh = VehicleParams.from_preset(preset)
        m, _h, lw, lf, fz0_f = _geometry(veh)
        m_f, m_r = fz0_f / G, m - fz0_f / G
        f_f = math.sqrt(veh.suspension_rate_front_npm / m_f) / (2 * math.pi)
        f_r = math.sqrt(veh.suspension_rate_rear_npm / m_r) / (2 * math.pi)
        assert f_f == pytest.approx(1.2, abs=0.005) and f_r == pytest.approx(1.4, abs=0.005)
        for c, kk, mm in ((veh.suspension_damping_front_nspm, veh.suspension_rate_front_npm,
                           m_f), (veh.suspension_damping_rear_nspm,
                                  veh.suspension_rate_rear_npm, m_r)):  # fmt: skip
            assert c / (2 * math.sqrt(kk * mm)) == pytest.approx(0.3, abs=0.005)
        i_y, k_p, c_p = pitch_mode(veh)
        assert i_y == pytest.approx(m * lf * (lw - lf))  # dynamic index 1
        assert 1.0 <= math.sqrt(k_p / i_y) / (2 * math.pi) <= 1.5
        assert 0.2 <= c_p / (2 * math.sqrt(k_p * i_y)) <= 0.4
    assert VehicleParams().load_transfer == "pitch" and VehicleParams().anti_dive == 0.0


def test_packed_columns_and_internal_step():
    veh = VehicleParams(pitch_inertia_kgm2=2500.0, anti_dive=0.25)
    row = pack_vehicle_params(vehicle=veh)
    i_y, k_p, c_p = pitch_mode(veh)
    assert i_y == 2500.0
    assert row[k.P_PITCH_ON] == 1.0 and row[k.P_INV_IY] == 1.0 / 2500.0
    assert (row[k.P_K_PITCH], row[k.P_C_PITCH], row[k.P_EPS_AD]) == (k_p, c_p, 0.25)
    assert row[k.P_MH_PITCH] == pytest.approx(0.75 * 1580.0 * 0.55)
    assert row[k.P_AD_MH_L] == pytest.approx(0.25 * 1580.0 * 0.55 / 2.34)
    assert (
        pack_vehicle_params(vehicle=VehicleParams(load_transfer="quasi_static"))[k.P_PITCH_ON]
        == 0.0
    )
    assert k.P_TAB > k.P_INV_L and k.P_EXACT_P == k.P_TAB + 2 * (k.N_TAB + 1)
    assert k.NP == k.P_EXACT_D + 1 == k.P_EXACT_P + 2
    assert k.STATE_NAMES[k.S_PITCH] == "pitch_rad" and len(k.STATE_NAMES) == k.NS
    # (1.11b): the default pitch mode (1.32 Hz) never binds; a stiff one does
    parts = (BrakeParams(), AbsParams(), TyreParams())
    assert internal_step(VehicleParams(), *parts) == internal_step(
        VehicleParams(load_transfer="quasi_static"), *parts
    )
    # a light body on the stiffest accepted springs (omega_p = 601 rad/s), slow brakes
    stiff = VehicleParams(
        mass_kg=300.0, suspension_rate_front_npm=1e7, suspension_rate_rear_npm=1e7,
        pitch_inertia_kgm2=0.2 * 300 * 0.936 * 1.404,
    )  # fmt: skip
    _i, k_s, _c = pitch_mode(stiff)
    slow = (BrakeParams(max_torque_rate_nmps=1e4), AbsParams(), TyreParams())
    h = internal_step(stiff, *slow)
    assert h == pytest.approx(2 * math.pi / (20 * math.sqrt(k_s / stiff.pitch_inertia)))
    assert h < 0.6e-3 < internal_step(stiff.replace(load_transfer="quasi_static"), *slow)


@pytest.mark.parametrize(
    ("override", "needle"),
    [
        ("vehicle.load_transfer=static", "vehicle.load_transfer = 'static' is not allowed"),
        ("vehicle.anti_dive=1.5", "vehicle.anti_dive = 1.5 is out of range: allowed [0, 1]"),
        ("vehicle.suspension_rate_front_npm=10", "vehicle.suspension_rate_front_npm = 10"),
        ("vehicle.suspension_damping_rear_nspm=-1", "vehicle.suspension_damping_rear_nspm"),
        ("vehicle.pitch_inertia_kgm2=10", "pitch_inertia_kgm2 = 10.0 is out of range for this"),
    ],
)
def test_bad_values_are_refused_naming_the_field(override, needle):
    with pytest.raises(InputError, match=needle.replace("[", r"\[").replace("]", r"\]")):
        scen(override)


# ---------------------------------------------------------- steady state, (a) and (c)


@pytest.mark.parametrize("eps", [0.0, 0.5])
def test_steady_deceleration_gives_the_quasi_static_loads_and_pitch(eps):
    """(a), (c): at a steady deceleration theta' = 0, K theta = (1 - eps) M |a| h, and the
    front load is the quasi-static M g (L - l_f) / L + M |a| h / L of eq. (1.3)."""
    decel = 4.0
    sc = scen(f"vehicle.anti_dive={eps}")
    veh = sc.vehicle
    m, h, lw, _lf, fz0_f = _geometry(veh)
    i_y, k_p, c_p = pitch_mode(veh)
    sigma = c_p / (2 * i_y)  # decay rate zeta omega of the pitch mode [1/s]
    tr = _trace(sc, 150.0, decel).trace
    t = tr["time_s"]
    s = (t > math.log(1e5) / sigma) & (tr["v_mps"] > 5.0)  # e^(-sigma t) < 1e-5
    assert s.sum() > 2000
    transfer = m * decel * h / lw
    qs = fz0_f - m * h / lw * tr["a_mps2"][s]
    assert np.max(np.abs(tr["fz_front_n"][s] - qs)) <= 1e-4 * transfer
    assert np.max(np.abs(tr["fz_front_n"][s] - (fz0_f + transfer))) <= 2e-3 * transfer
    assert np.all(tr["fz_front_n"][s] + tr["fz_rear_n"][s] == pytest.approx(m * G, rel=1e-12))
    theta_ss = (1.0 - eps) * m * decel * h / k_p
    assert np.max(np.abs(tr["pitch_rad"][s] / theta_ss - 1.0)) <= 1e-3
    assert theta_ss == pytest.approx((1 - eps) * 0.0242, rel=0.01)  # 1.4 deg at 0.4 g


def test_full_anti_dive_is_the_quasi_static_model_bit_for_bit():
    """eps = 1: the linkages carry the whole transfer, the body never pitches and (1.3b) is
    (1.3) exactly."""
    a = simulate_braking(scen("vehicle.anti_dive=1.0"), [100.0], trace=True).trace
    b = simulate_braking(scen("vehicle.load_transfer=quasi_static"), [100.0], trace=True).trace
    assert np.all(a["pitch_rad"] == 0.0)
    for name in k.STATE_NAMES:
        np.testing.assert_array_equal(a[name], b[name], err_msg=name)


# --------------------------------------------------------------------- step, (b)


def _step_peak(i_y, k_p, c_p):
    """Peak and peak time of the step response of H(s) = (K + C s) / (I_y s^2 + C s + K),
    from scipy.signal.step and from the closed form (they agree to 1e-6)."""
    t = np.linspace(0.0, 3.0, 300_001)
    _, y = signal.step(([c_p, k_p], [i_y, c_p, k_p]), T=t)
    j = int(np.argmax(y))
    w = math.sqrt(k_p / i_y)
    s = c_p / (2.0 * i_y)
    wd = math.sqrt(w * w - s * s)
    # y = 1 - e^(-s t) (cos wd t - s / wd sin wd t); y' = 0 at tan(wd t) = -2 s wd / (wd^2 - s^2)
    tp = (math.atan2(-2.0 * s * wd, wd * wd - s * s) % math.pi) / wd
    yp = 1.0 - math.exp(-s * tp) * (math.cos(wd * tp) - s / wd * math.sin(wd * tp))
    assert y[j] == pytest.approx(yp, rel=1e-6) and t[j] == pytest.approx(tp, abs=1e-4)
    return yp, tp


@pytest.mark.parametrize(
    "extra", [(), ("vehicle.pitch_inertia_kgm2=3000", "vehicle.suspension_damping_rear_nspm=6000")]
)
def test_step_in_deceleration_overshoots_as_the_second_order_mode(extra):
    """(b): a near-step of the deceleration (fast brakes, 4 m/s^2, eps = 0) dips the rear
    load by M |a| h / L times the step response of H(s); the default car overshoots 45 %
    at 0.32 s."""
    sc = scen(*FAST, *extra)
    veh = sc.vehicle
    m, h, lw, lf, _fz0_f = _geometry(veh)
    i_y, k_p, c_p = pitch_mode(veh)
    y_peak, t_peak = _step_peak(i_y, k_p, c_p)
    if not extra:
        assert y_peak == pytest.approx(1.4515, abs=1e-4)
        assert t_peak == pytest.approx(0.319, abs=1e-3)
    tr = _trace(sc, 100.0, 4.0).trace
    t = tr["time_s"]
    a_ss = -np.median(tr["a_mps2"][(t > 2.0) & (t < 3.0)])
    assert a_ss == pytest.approx(4.0, rel=1e-3)
    win = t < 2.0
    dip = (m * G * lf / lw - tr["fz_rear_n"][win]) / (m * a_ss * h / lw)
    j = int(np.argmax(dip))
    assert dip[j] == pytest.approx(y_peak, rel=0.005)
    assert t[win][j] == pytest.approx(t_peak, abs=0.015)
    # the quasi-static model has no overshoot: the dip never exceeds its steady value by 1 %
    qs = _trace(scen(*FAST, *extra, "vehicle.load_transfer=quasi_static"), 100.0, 4.0).trace
    dip_qs = (m * G * lf / lw - qs["fz_rear_n"][qs["time_s"] < 2.0]) / (m * a_ss * h / lw)
    assert dip_qs.max() < 1.01


# ------------------------------------------------------------- bit identity, (d)

#: Recorded from main at commit 54a087f (quasi-static load transfer, before the pitch mode
#: existed), 100 km/h etc., dt = 1 ms: (overrides, km/h, decel request or None (full)) ->
#: stopping distance [m], stopping time [s], max decel [m/s^2], max |slip| front, rear,
#: ABS-active time [s], least rear load of the trace [N], sum of the trace's x [m].
MAIN_54A087F = [
    ((), 100.0, None, 40.91153685140068, 2.92, 10.086112406039405, 0.24997227189014615,
     0.2720172472326723, 2.753, 2456.2497862731543, 7986.947331094672),
    (("tyre.surface=wet",), 80.0, None, 32.03117935894725, 2.879, 8.245045515128169,
     0.13485931229063505, 0.13486250196607594, 2.685, 3142.58459415415, 6193.160016069899),
    (("abs.enabled=false",), 60.0, None, 15.494934412849112, 1.848, 9.898936164933758, 1.0,
     1.0, 0.0, 2526.445478309406, 1920.7165772620206),
    ((), 100.0, 6.0, 65.66807882055045, 4.678, 6.00473704861349, 0.041359349014015986,
     0.025926457807444556, 0.0, 3969.955685792682, 20522.952211188975),
    (("vehicle.preset=van",), 100.0, None, 47.834900912076684, 3.411, 8.442040702387743,
     0.05931133275780678, 0.23233502491650937, 3.133, 5033.031979330259, 10947.139469562262),
    (("tyre.p_dx2=-0.1", "tyre.p_kx2=2.0", "tyre.p_kx3=0.2"), 90.0, None, 34.60369741472469,
     2.741, 9.667702060315975, 0.20416398501511712, 0.3469440659490401, 2.563,
     2611.023927151542, 6374.078803887323),
]  # fmt: skip


@pytest.mark.parametrize("case", MAIN_54A087F, ids=lambda c: ",".join(c[0]) or "default")
def test_quasi_static_reproduces_main_bit_for_bit(case):
    """(d): ``vehicle.load_transfer = "quasi_static"`` is the old kernel exactly."""
    ov, kph, decel, *ref = case
    res = simulate_braking(scen(*ov, "vehicle.load_transfer=quasi_static"), [kph],
                           decel_request=decel, trace=True)  # fmt: skip
    m = res.summary(0)
    got = [m["stopping_distance_m"], m["stopping_time_s"], m["max_decel_mps2"],
           m["max_slip_front"], m["max_slip_rear"], m["abs_active_s"],
           float(res.trace["fz_rear_n"].min()), float(res.trace["x_m"].sum())]  # fmt: skip
    assert got == ref
    assert np.all(res.trace["pitch_rad"] == 0.0) and np.all(res.trace["pitch_rate_radps"] == 0.0)


def test_pitch_default_moves_the_dry_stop_by_about_half_a_metre():
    """The measured effect of the new default on the default stop (docs/assumptions.md):
    40.912 m quasi-static, 41.464 m with the pitch mode (+1.3 %), still inside ADAC's
    31.3-47.8 m."""
    d = simulate_braking(scen(), [100.0]).summary(0)["stopping_distance_m"]
    assert d == pytest.approx(41.464, abs=0.01)


# ------------------------------------------------------------ properties, (e) and 5.


@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    surface=st.sampled_from(SURFACES),
    kph=st.floats(10.0, 200.0),
    decel=st.one_of(st.none(), st.floats(0.5, 15.0)),
    k_f=st.floats(1.0e4, 3.0e5),
    k_r=st.floats(1.0e4, 3.0e5),
    zeta=st.floats(0.0, 1.5),
    index=st.floats(0.5, 2.0),
    eps=st.floats(0.0, 1.0),
    h=st.floats(0.3, 1.2),
    dt=st.sampled_from([1e-3, 5e-4]),
    abs_on=st.booleans(),
)
def test_axle_loads_stay_in_range_and_sum_to_the_weight(
    surface, kph, decel, k_f, k_r, zeta, index, eps, h, dt, abs_on
):
    """(e): with any accepted suspension, 0 <= F_z,f, F_z,r <= M g and F_z,f + F_z,r = M g
    at every step of a stop."""
    veh = VehicleParams()
    m_f = veh.mass_kg * (veh.wheelbase_m - veh.cg_to_front_axle_m) / veh.wheelbase_m
    m_r = veh.mass_kg - m_f
    i_y = index * veh.mass_kg * veh.cg_to_front_axle_m * (veh.wheelbase_m - veh.cg_to_front_axle_m)
    sc = scen(
        f"tyre.surface={surface}", f"vehicle.suspension_rate_front_npm={k_f}",
        f"vehicle.suspension_rate_rear_npm={k_r}",
        f"vehicle.suspension_damping_front_nspm={2 * zeta * math.sqrt(k_f * m_f)}",
        f"vehicle.suspension_damping_rear_nspm={2 * zeta * math.sqrt(k_r * m_r)}",
        f"vehicle.pitch_inertia_kgm2={i_y}", f"vehicle.anti_dive={eps}",
        f"vehicle.cg_height_m={h}", f"abs.enabled={'true' if abs_on else 'false'}",
    )  # fmt: skip
    vp = pack_vehicle_params(sc)[None, :]
    dec = 0.3 * sc.tyre.coefficients[2] * G if decel is None else min(decel, 0.3 * G)
    n = int((5.0 + 3.0 * kph / 3.6 / dec) / dt)
    out = np.zeros((1, k.NM))
    buf = np.zeros((n + 2, k.NS + 1))
    a_req = -math.inf if decel is None else -decel
    rows = k.brake_trace(vp, kph / 3.6, a_req, dt, n, 1, out, buf)
    tr = buf[:rows]
    mg = veh.mass_kg * G
    fz_f, fz_r = tr[:, 1 + k.S_FZ_F], tr[:, 1 + k.S_FZ_R]
    assert out[0, k.M_STOPPED] == 1.0
    assert np.all((fz_f >= 0.0) & (fz_f <= mg) & (fz_r >= 0.0) & (fz_r <= mg))
    assert np.max(np.abs(fz_f + fz_r - mg)) <= 1e-9 * mg
    assert np.all(np.isfinite(tr[:, 1 + k.S_PITCH]))


GAIN = st.floats(0.0, 3.0)  # consensus gains per g (consensus.gain_unit = "g")


@settings(max_examples=40, deadline=None,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much])  # fmt: skip
@given(
    surface=st.sampled_from(SURFACES),
    j=st.floats(0.05, 5.0),
    gains=st.tuples(GAIN, GAIN, GAIN, GAIN, st.floats(0.0, 1.5), st.floats(0.0, 1.5)),
    speeds=st.lists(st.floats(20.0, 140.0), min_size=2, max_size=3),
    gap=st.floats(10.0, 40.0),
    lead_decel=st.floats(1.0, 9.0),
    scheme=st.sampled_from(["NC", "V2I", "SV2I"]),
    dt=st.sampled_from([1e-3, 5e-4]),
    load_transfer=st.sampled_from(["pitch", "pitch", "quasi_static"]),
    abs_cycle=st.sampled_from(["slip", "bosch"]),
)
def test_random_platoons_stay_physical(
    surface, j, gains, speeds, gap, lead_decel, scheme, dt, load_transfer, abs_cycle
):
    """Issue 14, "done when": over random valid platoons no wheel outruns the road beyond
    the tyre's peak slip, no measured deceleration exceeds the road's capacity and no
    vehicle gets faster than its initial speed plus max_drive_accel_mps2 t (before any
    impact: a collision may push a vehicle and leave its wheels spinning faster than the
    road; after it the fastest vehicle's bound applies)."""
    n = len(speeds)
    cp, cv, cp0, cv0, dcp, dcv = gains
    ov = [
        f"platoon.initial_speeds_kph={list(speeds)}", f"platoon.initial_gaps_m={[gap] * (n - 1)}",
        f"tyre.surface={surface}", f"vehicle.wheel_inertia_front_kgm2={j}",
        f"vehicle.wheel_inertia_rear_kgm2={j}", f"vehicle.load_transfer={load_transfer}",
        f"abs.cycle={abs_cycle}",
        f"consensus.cp={cp}", f"consensus.cv={cv}", f"consensus.cp0={cp0}",
        f"consensus.cv0={cv0}", f"consensus.delta_cp={dcp}", f"consensus.delta_cv={dcv}",
        f"danger.lead_decel_mps2={lead_decel}", f"sim.dt_s={dt}", "sim.horizon_s=6.0",
        "sim.trace_every=1",
    ]  # fmt: skip
    try:
        sc = case_scenario("case2", ov)
        res = simulate_platoon(sc, scheme=scheme, n_runs=1, warn=False)
    except InputError as exc:
        assume("unstable closed loop" not in str(exc))
        raise
    b, c, d, e = sc.tyre.coefficients
    kp = peak_slip(b, c, d, e)
    veh = sc.vehicle_sections(0).vehicle
    drag = 0.5 * veh.air_density_kgpm3 * veh.drag_coefficient * veh.frontal_area_m2
    v0 = np.array(speeds) / 3.6
    v_top = v0.max() + veh.max_drive_accel_mps2 * sc.sim.horizon_s
    cap = k.CAP_TOL * d * G + (drag * v_top**2 + veh.rolling_resistance * veh.mass_kg * G) / (
        veh.mass_kg
    )
    t = res.time_s
    hit = np.nanmin(res.metrics["collision_time_s"][0], initial=np.inf)
    before = t < hit - 1e-9
    for i in range(n):
        tr = res.vehicle_trace(i)
        assert -tr["accel_mps2"].min() <= cap + 1e-9, i
        moving = before & (tr["speed_mps"] > 0.0)
        assert tr["slip_front"][moving].max(initial=0.0) <= kp + SLIP_TOL, i
        assert tr["slip_rear"][moving].max(initial=0.0) <= kp + SLIP_TOL, i
        bound = np.where(before, v0[i], v0.max()) + veh.max_drive_accel_mps2 * t
        assert np.all(tr["speed_mps"] <= bound + 1e-9), i


def test_load_transfer_follows_the_list_rule():
    """One model per vehicle: the lead quasi-static, the follower pitching (Case 2, SV2I:
    its rear axle then reaches the ABS, docs/assumptions.md)."""
    sc = case_scenario("case2", ['vehicle.load_transfer=["quasi_static", "pitch"]'])
    vp, vrow = pack_platoon_vehicles(sc)
    assert vp[vrow, k.P_PITCH_ON].tolist() == [0.0, 1.0]
    mixed = simulate_platoon(sc, scheme="SV2I", warn=False).metrics["max_slip_rear"][0]
    qs = simulate_platoon(case_scenario("case2"), scheme="SV2I", warn=False)
    qs = qs.metrics["max_slip_rear"][0]
    assert mixed[0] == qs[0]  # the lead: the same model and the same request
    assert qs[1] < 0.09 < 0.15 < mixed[1]


@pytest.mark.parametrize("load_transfer", ["pitch", "quasi_static"])
def test_platoon_traces_carry_axle_loads_and_pitch(load_transfer):
    """The platoon trace's fz_front_n + fz_rear_n = M g in every sample; the body pitches
    nose down while braking with the pitch mode (and its steady angle is the closed form
    (1 - eps) M |a| h / K at the last braking samples' deceleration), 0 without it."""
    sc = case_scenario("case2", [f"vehicle.load_transfer={load_transfer}", "sim.trace_every=1"])
    res = simulate_platoon(sc, scheme="SV2I", n_runs=1, warn=False)
    veh = sc.vehicle_sections(1).vehicle
    tr = res.vehicle_trace(1)
    mg = veh.mass_kg * G
    np.testing.assert_allclose(tr["fz_front_n"] + tr["fz_rear_n"], mg, rtol=1e-12)
    braking = tr["accel_mps2"] < -3.0
    assert braking.any()
    if load_transfer == "quasi_static":
        assert np.all(tr["pitch_rad"] == 0.0)
        return
    assert tr["pitch_rad"][braking].max() > 0.0  # nose down
    _, k_p, _ = pitch_mode(veh)
    # steady braking: the follower holds about the lead's deceleration before it stops
    j = np.flatnonzero(braking)[-200]
    a = -tr["accel_mps2"][j]
    steady = (1.0 - veh.anti_dive) * veh.mass_kg * a * veh.cg_height_m / k_p
    assert math.isclose(tr["pitch_rad"][j], steady, rel_tol=0.05)
