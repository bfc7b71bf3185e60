"""``stability`` follows the scenario's law and vehicles, on the loop the engine runs
(docs/model.md section 7; issue 23, items 1 and 2).

* the built-ins' closed-form linearisations equal central differences of the engine's
  own kernels;
* the continuous loop on ideal actuators against closed forms: (S.1)/(S.2) for consensus,
  Rajamani's constant time-gap transfer for ACC and the CACC transfer 1/(h s + 1) of
  Ploeg et al. (2011) / Naus et al. (2010);
* the held loop against an independent state-space rebuild (scipy's ZOH, the laws
  written out from their equations), and against the engine's own time-domain response
  to a sinusoidal lead (within 2 %);
* a law without a linearisation is refused by name, a plugin law may declare one.
"""

from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pytest
import scipy.signal
from numba import njit

from tests.helpers import assert_input_error, run_cli, run_main
from v2xsafety.control import linear as L
from v2xsafety.control.consensus import Gains, adjacency
from v2xsafety.control.laws import get_law, register_law, unregister_law
from v2xsafety.control.laws.base import N_OBS, O_GAP, O_V
from v2xsafety.control.string_stability import (
    law_string_stability,
    spacing_error_response,
    stability_report,
)
from v2xsafety.errors import InputError
from v2xsafety.experiments import case_scenario, simulate_platoon

W_GRID = np.logspace(-2, 1.5, 120)


def _sc(*sets):
    return case_scenario("case2", list(sets))


def _numeric_jacobian(law, sc, n, W, theta, time_gap_s, v_star):
    """Central differences of the kernel the engine runs, given what the engine hands the
    law (its section, the context of an n-vehicle string, [controller], the row the
    engine packs for ``sc`` and the string's lengths; control/linear.py)."""
    ctx = replace(sc.engine_context(), n_vehicles=n)
    return L.numeric_jacobian(law, law.own_params(sc), ctx, sc.controller, W, theta,
                              time_gap_s, v_star, "test", lengths=L.string_lengths(sc, n),
                              row=law.row(sc))  # fmt: skip


@pytest.mark.parametrize(
    "sets",
    [
        ("controller.topology=predecessor",),
        ("controller.topology=bidirectional", "controller.time_headway_s=0.4"),
        ("controller.topology=leader_predecessor",),
        ("controller.law=acc", "acc.warning_response=none"),
        ("controller.law=cacc", "cacc.time_gap_s=0.5", "cacc.warning_response=none"),
    ],
)
@pytest.mark.parametrize("theta", [0.0, 1.0])
def test_closed_form_jacobians_equal_the_engine_kernels(sets, theta):
    """d u_i / d obs[j, c] of linear.BUILTIN = central differences of the kernel the
    engine runs (the laws are affine in their observations: exact to round-off).  ACC and
    CACC without their warning response: a warned ACC/CACC is brake-only, not analysed
    (test_warned_acc_and_cacc_are_not_analysed)."""
    sc = _sc(*sets)
    n = 5
    W = adjacency(n, sc.controller.topology)
    lin = L.law_linearization(sc, n, W, theta, 23.6)
    assert lin.source == "closed form"
    law = get_law(sc.controller.law)
    num = _numeric_jacobian(law, sc, n, W, theta, lin.time_gap_s, 23.6)
    np.testing.assert_allclose(lin.jacobian, num, atol=1e-9)


@pytest.mark.parametrize("topology", ["predecessor", "bidirectional", "leader_predecessor"])
@pytest.mark.parametrize("h", [0.0, 0.5])
def test_continuous_consensus_loop_is_eq_S1(topology, h):
    """The generic continuous loop of the consensus law on ideal actuators is (S.1)."""
    sc = _sc(f"controller.topology={topology}", f"controller.time_headway_s={h}")
    n = 6
    veh = L.vehicle_lags(sc, n)
    for theta in (0.0, 1.0):
        lin = L.law_linearization(sc, n, adjacency(n, topology), theta, veh.speed_mps)
        e = L.loop_response(lin, veh, h, W_GRID, "continuous", 0.01)["e"]
        ref = spacing_error_response(
            Gains.from_params(sc.section_params("consensus")), adjacency(n, topology), W_GRID,
            theta, h,
        )
        np.testing.assert_allclose(e, ref, rtol=1e-8, atol=1e-9)  # round-off of 1/w^2 terms


def test_acc_continuous_is_rajamanis_constant_time_gap_transfer():
    """Ideal actuators, CTG law (A.1): X_i / X_{i-1} = (s + lambda) / (h s^2 + (1 + lambda
    h) s + lambda) (R. Rajamani, Vehicle Dynamics and Control, 2nd ed. 2012, Sec. 6.7), the
    same for the accelerations; the spacing error obeys de/dt = -lambda e, so no lead motion
    reaches it; ||.||_inf = 1 (at w -> 0): string stable for every h, lambda > 0."""
    sc = _sc("controller.law=acc", "acc.time_gap_s=1.2", "acc.gain_per_s=0.6")
    n = 5
    h, lam = 1.2, 0.6
    veh = L.vehicle_lags(sc, n)
    lin = L.law_linearization(sc, n, adjacency(n, "predecessor"), 0.0, veh.speed_mps)
    r = L.loop_response(lin, veh, 0.0, W_GRID, "continuous", 0.01)
    s = 1j * W_GRID
    ref = (s + lam) / (h * s * s + (1 + lam * h) * s + lam)
    for i in range(1, n):
        np.testing.assert_allclose(r["a"][:, i] / r["a"][:, i - 1], ref, rtol=1e-9)
    assert np.all(np.abs(r["e"]) < 1e-8 * np.abs(1 / s**2)[:, None])
    ss = law_string_stability(sc, n, 0.0, "continuous")
    assert ss["max_accel_ratio"] == pytest.approx(1.0, abs=1e-5)
    assert ss["max_accel_ratio"] <= 1.0 + 1e-12


def test_cacc_continuous_is_ploegs_transfer():
    """CACC (C.1) on ideal actuators without delay: A_i / A_{i-1} = 1 / (h s + 1)
    (Ploeg et al., ITSC 2011, eq. (11) with D(s) = 1; Naus et al., IEEE TVT 59(9), 2010),
    and the spacing errors vanish (the feed-forward tracks exactly)."""
    sc = _sc("controller.law=cacc", "cacc.time_gap_s=0.6", "cacc.kp_per_s2=0.3")
    n = 4
    veh = L.vehicle_lags(sc, n)
    lin = L.law_linearization(sc, n, adjacency(n, "predecessor"), 0.0, veh.speed_mps)
    assert lin.dynamic and lin.time_gap_s == 0.6
    r = L.loop_response(lin, veh, 0.0, W_GRID, "continuous", 0.01)
    ref = 1.0 / (1.0 + 1j * W_GRID * 0.6)
    for i in range(1, n):
        np.testing.assert_allclose(r["a"][:, i] / r["a"][:, i - 1], ref, rtol=1e-8)
    s = 1j * W_GRID
    assert np.all(np.abs(r["e"]) < 1e-8 * np.abs(1 / s**2)[:, None])


# ------------------------------------------------------------------ independent rebuild
def _held_rebuild(sc, law: str, n: int, omega: np.ndarray):
    """The engine's loop written out: state [x, v, a, u_prev] per vehicle (deviations),
    each vehicle scipy's ZOH of a' = (u - a)/tau - beta a, the law from its equation on
    the state at the sample, the lead's request r the input."""
    from v2xsafety.constants import KPH

    ts = sc.controller.sample_time_s
    vh = sc.vehicle_sections(0).vehicle
    meff = vh.mass_kg + (vh.wheel_inertia_front_kgm2 + vh.wheel_inertia_rear_kgm2) / (
        vh.wheel_radius_m**2
    )
    vstar = sc.platoon.initial_speeds_kph[0] * KPH
    cdrag = 0.5 * vh.air_density_kgpm3 * vh.drag_coefficient * vh.frontal_area_m2
    beta = 2 * cdrag * vstar / meff
    tau = vh.powertrain_tau_s
    Ac = np.array([[0, 1, 0], [0, 0, 1], [0, 0, -(1 / tau + beta)]], dtype=float)
    Bc = np.array([[0], [0], [1 / tau]])
    Ad1, Bd1, *_ = scipy.signal.cont2discrete((Ac, Bc, np.eye(3), np.zeros((3, 1))), ts, "zoh")
    N4 = 4 * n

    def X(k, j):  # index of state kind k (0 x, 1 v, 2 a, 3 u_prev) of vehicle j
        return k * n + j

    def law_u(vec, i):
        x, v, a, up = (vec[k * n:(k + 1) * n] for k in range(4))
        if law == "consensus":
            gg = Gains.from_params(sc.section_params("consensus"))
            hc = sc.controller.time_headway_s
            p = x - x[0] + hc * np.concatenate([[0.0], np.cumsum(v[1:])])
            ve = v - v[0]
            return (-gg.cp0 * p[i] - gg.cv0 * ve[i] - gg.cp * (p[i] - p[i - 1])
                    - gg.cv * (ve[i] - ve[i - 1]))  # fmt: skip
        if law == "acc":
            q = sc.section_params("acc")
            gap_err = x[i - 1] - x[i] - q.time_gap_s * v[i]
            return ((v[i - 1] - v[i]) + q.gain_per_s * gap_err) / q.time_gap_s
        q = sc.section_params("cacc")
        hh = q.time_gap_s
        e = x[i - 1] - x[i] - hh * v[i]
        de = v[i - 1] - v[i] - hh * a[i]
        return up[i] + ts * (-up[i] + q.kp_per_s2 * e + q.kd_per_s * de + up[i - 1]) / hh

    K = np.zeros((n, N4))
    for i in range(1, n):
        K[i] = [law_u(col, i) for col in np.eye(N4)]
    e0 = np.zeros(n)
    e0[0] = 1.0
    Ad = np.zeros((N4, N4))
    Bd = np.zeros((N4, n))
    for j in range(n):
        idx = [X(0, j), X(1, j), X(2, j)]
        Ad[np.ix_(idx, idx)] = Ad1
        Bd[idx, j] = Bd1[:, 0]
    Phi = Ad + Bd @ K
    Phi[3 * n:] = K
    Gam = Bd @ e0
    Gam[3 * n:] = e0
    h_law = {"consensus": sc.controller.time_headway_s,
             "acc": sc.section_params("acc").time_gap_s,
             "cacc": sc.section_params("cacc").time_gap_s}[law]  # fmt: skip
    E, A = [], []
    for w in omega:
        z = np.exp(1j * w * ts)
        st = np.linalg.solve(z * np.eye(N4) - Phi, Gam)
        x, v, a = st[:n], st[n:2 * n], st[2 * n:3 * n]
        E.append((x[:-1] - x[1:] - h_law * v[1:]) / a[0])
        A.append(a / a[0])
    return np.array(E), np.array(A)


@pytest.mark.parametrize(
    "law,sets",
    [
        ("consensus", ("controller.time_headway_s=0.3",)),
        ("acc", ("controller.law=acc",)),
        ("cacc", ("controller.law=cacc",)),
        ("consensus", ("controller.sample_time_s=0.1", "vehicle.powertrain_tau_s=0.5")),
    ],
)
def test_held_loop_equals_an_independent_state_space_rebuild(law, sets):
    sc = _sc(*sets)
    n = 4
    w = np.logspace(-2, np.log10(np.pi / sc.controller.sample_time_s) - 0.01, 60)
    E, A = _held_rebuild(sc, law, n, w)
    veh = L.vehicle_lags(sc, n)
    lin = L.law_linearization(sc, n, adjacency(n, "predecessor"), 0.0, veh.speed_mps)
    r = L.loop_response(lin, veh, sc.controller.time_headway_s, w, "held",
                        sc.controller.sample_time_s)  # fmt: skip
    np.testing.assert_allclose(r["a"], A, rtol=1e-7)
    scale = np.abs(1.0 / w**2)[:, None]
    np.testing.assert_allclose(r["e"], E, rtol=1e-6, atol=1e-9 * scale.max())


# ------------------------------------------------------------------ against the engine
def _engine_amplitudes(base_sets, n, omega, theta, amp, tmp_path, h_law):
    """Steady-state amplitudes of the spacing errors and accelerations of the engine's
    platoon behind a lead requesting amp sin(omega t) (lead.behaviour = accel_table)."""
    v = 85.0
    d = _sc(*base_sets).controller.standstill_spacing_m
    gap = d + h_law * v / 3.6
    horizon = 50.0
    t = np.arange(0.0, horizon + 1.0, 0.01)
    path = tmp_path / f"lead_{omega:.5f}.csv"
    rows = "\n".join(f"{ti:.6f},{amp * np.sin(omega * ti):.17g}" for ti in t)
    path.write_text("time_s,accel_mps2\n" + rows + "\n")
    danger = "danger.time_s=0.0" if theta == 1.0 else f"danger.time_s={horizon - 0.05}"
    sets = [
        f"platoon.initial_speeds_kph=[{','.join([str(v)] * n)}]",
        f"platoon.initial_gaps_m=[{','.join([str(gap)] * (n - 1))}]",
        "lead.behaviour=accel_table", f"lead.table_file={path}", "lead.time_origin=start",
        danger, f"sim.horizon_s={horizon}", "sim.trace_every=1", "comm.scheme=SV2I",
        "contact.enabled=false",
    ]  # fmt: skip
    res = simulate_platoon(_sc(*base_sets, *sets), n_trace=1, warn=False)
    T = res.time_s
    x = np.array([res.vehicle_trace(i)["position_m"] for i in range(n)])
    vv = np.array([res.vehicle_trace(i)["speed_mps"] for i in range(n)])
    a = np.array([res.vehicle_trace(i)["accel_mps2"] for i in range(n)])
    req = np.array([res.vehicle_trace(i)["requested_accel_mps2"] for i in range(1, n)])
    period = 2 * np.pi / omega
    t_end = horizon - 0.1
    k = int((t_end - 20.0) // period)
    sel = (t_end - k * period <= T) & (T < t_end)
    tt = T[sel]
    B = np.column_stack([np.sin(omega * tt), np.cos(omega * tt), np.ones_like(tt), tt])

    def amplitude(y):
        c = np.linalg.lstsq(B, y[sel], rcond=None)[0]
        return float(np.hypot(c[0], c[1]))

    e = x[:-1] - x[1:] - d - h_law * vv[1:]
    # the least request before the danger (theta = 0: the danger comes at horizon - 0.05 s,
    # and a warned ACC/CACC then brakes; those last samples are not the cruise's)
    return (np.array([amplitude(ei) for ei in e]), np.array([amplitude(ai) for ai in a]),
            float(np.nanmin(req[:, (T > 5.0) & (T < t_end)])))  # fmt: skip


@pytest.mark.parametrize(
    "sets,theta",
    [([], 0.0), (["controller.time_headway_s=0.5"], 1.0)],
    ids=["h0-base", "h0.5-addon"],
)
def test_held_peak_amplification_matches_the_engine(sets, theta, tmp_path):
    """The engine's platoon of 5 behind a lead requesting 0.01 sin(w t) m/s^2 at the held
    loop's peak frequency: the measured |E_i| / |E_{i-1}| at the peak equals the held
    loop's max_ratio within 2 % (measured: 1.2319 against 1.2258 and 1.3983 against
    1.4006), where the continuous loop's (0.8697, 1.0776) is 20-30 % off.  Requests stay
    within the drive path (above -drive_margin_mps2), where (L.1) holds."""
    sc = _sc(*sets)
    n = 5
    held = law_string_stability(sc, n, theta, "held")
    cont = law_string_stability(sc, n, theta, "continuous")
    w = held["max_ratio_frequency_rad_s"]
    E, A, min_req = _engine_amplitudes(sets, n, w, theta, 0.01, tmp_path, 0.0 if not sets else 0.5)
    assert min_req > -L.vehicle_lags(sc, n).drive_margin_mps2[0]
    measured = float(np.max(E[1:] / E[:-1]))
    assert measured == pytest.approx(held["max_ratio"], rel=0.02)
    assert abs(cont["max_ratio"] / measured - 1.0) > 0.1
    # the per-follower responses too (spacing error per lead acceleration): measured 0.5 %
    # off per vehicle, compounding down the string to 2-5 % at follower 4: the engine acts
    # as (L.1) with tau = 0.303 s instead of 0.300 s (the driven wheel's slip dynamics,
    # J v / (R^2 C) ~ 3 ms, which (L.1) leaves out)
    veh = L.vehicle_lags(sc, n)
    lin = L.law_linearization(sc, n, adjacency(n, "predecessor"), theta, veh.speed_mps)
    r = L.loop_response(lin, veh, sc.controller.time_headway_s, np.array([w]), "held", 0.01)
    np.testing.assert_allclose(E / A[0], np.abs(r["e"][0]), rtol=0.06)


@pytest.mark.parametrize("law", ["acc", "cacc"])
def test_held_acceleration_ratio_matches_the_engine(law, tmp_path):
    """ACC and CACC (their peak |A_i/A_{i-1}| = 1 is at w -> 0, no sinusoid reaches it): at
    1 rad/s the engine's acceleration ratios equal the held loop's within 2 %."""
    sets = [f"controller.law={law}", f"{law}.standstill_gap_m=5.3"]  # CG gap 10 + h v
    sc = _sc(*sets)
    n = 4
    veh = L.vehicle_lags(sc, n)
    lin = L.law_linearization(sc, n, adjacency(n, "predecessor"), 0.0, veh.speed_mps)
    r = L.loop_response(lin, veh, 0.0, np.array([1.0]), "held", 0.01)
    _, A, min_req = _engine_amplitudes(sets, n, 1.0, 0.0, 0.01, tmp_path, lin.time_gap_s)
    assert min_req > -veh.drive_margin_mps2[0]
    np.testing.assert_allclose(A[1:] / A[:-1], np.abs(r["a"][0, 1:] / r["a"][0, :-1]), rtol=0.02)


# ------------------------------------------------------------------ parts and refusals
@njit
def _pd_law(i, obs, W, theta_i, row):
    return row[0] * (obs[i, O_GAP] - 20.0 - row[2] * obs[i, O_V]) + row[1] * (
        obs[i - 1, O_V] - obs[i, O_V]
    )


def _pd_jacobian(scenario, n, W, theta):
    J = np.zeros((n, n, N_OBS))
    for i in range(1, n):
        J[i, i, O_GAP] = 0.3
        J[i, i, O_V] = -0.3 * 1.0 - 0.9
        J[i, i - 1, O_V] = 0.9
    return J, 1.0


def test_plugin_law_declares_its_linearisation():
    """A plugin law gets a string-stability analysis once it declares a linearisation
    (a matrix function, or "numeric"); both give the same answer; none: refused."""
    pack = lambda sc: [0.3, 0.9, 1.0]  # noqa: E731
    register_law("pd_declared", _pd_law, pack=pack, linearization=_pd_jacobian, replace=True)
    register_law("pd_numeric", _pd_law, pack=pack, linearization="numeric", replace=True)
    register_law("pd_none", _pd_law, pack=pack, replace=True)
    try:
        a = stability_report(_sc("controller.law=pd_declared"), 4)
        b = stability_report(
            _sc("controller.law=pd_numeric", "controller.time_headway_s=1.0"), 4
        )
        assert a["linearization"] == "declared" and b["linearization"] == "numeric"
        assert a["time_gap_s"] == b["time_gap_s"] == 1.0
        for key in ("max_ratio", "max_accel_ratio"):
            assert a["base"]["string"][key] == pytest.approx(b["base"]["string"][key], rel=1e-6)
        with pytest.raises(InputError, match="stability: control law 'pd_none' has no lineari"):
            stability_report(_sc("controller.law=pd_none"), 4)
        with pytest.raises(InputError, match="linearization = 'exact' is not allowed"):
            register_law("pd_bad", _pd_law, pack=pack, linearization="exact", replace=True)
    finally:  # the legacy plugins must not reach other tests (law_names())
        for name in ("pd_declared", "pd_numeric", "pd_none"):
            unregister_law(name)


def test_stability_follows_the_law_and_refuses_aeb():
    """Issue 23: --set controller.law=cacc no longer prints the consensus analysis."""
    r = run_cli("stability", "scenarios/case2.toml", "--vehicles", "5", "--set",
                "controller.law=cacc", "--json")  # fmt: skip
    assert r.returncode == 0, r.stderr
    d = json.loads(r.stdout)
    assert d["law"] == "cacc" and d["time_gap_s"] == 0.7
    assert d["base"]["string_continuous"]["max_accel_ratio"] == pytest.approx(1.0, abs=1e-5)
    assert "sampled_spectral_radius" not in d["base"]  # the consensus-only check
    assert "time gap 0.7 s" in run_main("stability", "scenarios/case2.toml", "--set",
                                       "controller.law=cacc").stdout  # fmt: skip
    assert_input_error(
        run_main("stability", "scenarios/case2.toml", "--set", "controller.law=aeb"),
        "stability: control law 'aeb' has no linearisation",
    )


def test_bounds_and_tune_refuse_parts_sec4_does_not_describe():
    for cmd in (["bounds"], ["tune", "--max-slip", "0.1"]):
        assert_input_error(
            run_main(cmd[0], "scenarios/case2.toml", *cmd[1:], "--set", "controller.law=acc"),
            f"{cmd[0]}: controller.law = 'acc' is not allowed",
        )
    assert_input_error(
        run_main("bounds", "scenarios/case2.toml", "--set", "lead.behaviour=phases", "--set",
                "lead.phase_durations_s=[2]", "--set", "lead.phase_accels_mps2=[-4]"),
        "bounds: lead.behaviour = 'phases' is not allowed",
    )  # fmt: skip


def test_stability_uses_each_vehicles_lag():
    """Per-vehicle drive lags (the list rule) enter the held loop; a string length other
    than the scenario's is refused when its vehicles differ."""
    sets = ["platoon.initial_speeds_kph=[85,85,85]", "platoon.initial_gaps_m=[20,20]",
            "vehicle.powertrain_tau_s=[0.3,0.6,0.2]"]  # fmt: skip
    sc = _sc(*sets)
    veh = L.vehicle_lags(sc, 3)
    np.testing.assert_allclose(veh.tau_s, [0.3, 0.6, 0.2])
    slow = law_string_stability(sc, 3, 0.0, "held")["peak_gain_s2"]
    same = law_string_stability(_sc(*sets[:2]), 3, 0.0, "held")["peak_gain_s2"]
    assert slow[0] > same[0] * 1.05  # the slower follower 1 lets its error grow
    with pytest.raises(InputError, match="--vehicles = 5 is out of range for stability"):
        L.vehicle_lags(sc, 5)


def test_plugin_law_on_the_command_line(tmp_path):
    """--plugin: a law registered with linearization="numeric" gets `stability`; the same
    law without one is refused naming it and the analysis."""
    mod = tmp_path / "my_laws.py"
    mod.write_text(
        "from numba import njit\n"
        "from v2xsafety.control.laws import register_law\n"
        "from v2xsafety.control.laws.base import O_GAP, O_V\n"
        "@njit\n"
        "def gap_law(i, obs, W, theta_i, row):\n"
        "    e = obs[i, O_GAP] - 5.0 - obs[i, O_V]\n"
        "    return 0.3 * e + 0.9 * (obs[i - 1, O_V] - obs[i, O_V])\n"
        "register_law('gap_lin', gap_law, pack=lambda p, ctx: [0.0], linearization='numeric')\n"
        "register_law('gap_nolin', gap_law, pack=lambda p, ctx: [0.0])\n"
    )
    r = run_cli("--plugin", str(mod), "stability", "scenarios/case2.toml", "--vehicles", "4",
                "--set", "controller.law=gap_lin", "--json")  # fmt: skip
    assert r.returncode == 0, r.stderr
    d = json.loads(r.stdout)
    assert d["law"] == "gap_lin" and d["linearization"] == "numeric"
    assert d["base"]["string"]["string_stable"] is not None
    assert_input_error(
        run_cli("--plugin", str(mod), "stability", "scenarios/case2.toml", "--set",
                "controller.law=gap_nolin"),
        "stability: control law 'gap_nolin' has no linearisation",
    )  # fmt: skip


@pytest.mark.parametrize("law", ["acc", "cacc"])
def test_warned_acc_and_cacc_are_not_analysed(law):
    """A warned ACC/CACC (warning_response = gap or brake_only) is brake-only: theta = 1 is
    not analysed and the report says why, instead of repeating theta = 0 as the add-on;
    with warning_response = none theta = 1 is theta = 0."""
    warned = stability_report(_sc(f"controller.law={law}"), 4)
    assert warned["addon"] is None and warned["addon_note"].startswith("not analysed")
    assert "brake-only" in warned["addon_note"]
    # the kernel really differs while warned: its slope in the own speed is not the
    # closed form's (the longer time gap), so repeating theta = 0 would be wrong
    sc = _sc(f"controller.law={law}")
    W = adjacency(4, sc.controller.topology)
    lin = L.law_linearization(sc, 4, W, 1.0, 23.6)
    num = _numeric_jacobian(get_law(law), sc, 4, W, 1.0, lin.time_gap_s, 23.6)
    assert np.abs(num - lin.jacobian).max() > 1e-3
    ignored = stability_report(_sc(f"controller.law={law}", f"{law}.warning_response=none"), 4)
    assert ignored["addon"] == ignored["base"] and "ignores" in ignored["addon_note"]
    text = run_cli("stability", "scenarios/case2.toml", "--vehicles", "4", "--set",
                   f"controller.law={law}").stdout  # fmt: skip
    assert "theta = 1 (warned): not analysed" in text


def test_a_ratio_in_a_notch_is_named():
    """Review finding: with 20 vehicles and h = 0.5 s the largest |G_i/G_i-1| sits where
    |G_i-1| is a few per cent of its peak; the report gives that share and the text says
    it is a notch, so a reader does not take the ratio for the string's amplification."""
    r = stability_report(_sc("controller.time_headway_s=0.5"), 20)["base"]["string"]
    assert not r["string_stable"]
    assert 0.0 < r["max_ratio_denominator_rel"] < 0.05
    assert 2 <= r["max_ratio_follower"] <= 19
    five = stability_report(_sc(), 5)["base"]["string"]
    assert five["max_ratio_denominator_rel"] > 0.05  # the paper's string: no notch
    text = run_cli("stability", "scenarios/case2.toml", "--vehicles", "20", "--set",
                   "controller.time_headway_s=0.5").stdout  # fmt: skip
    assert "sits in a notch of |G_" in text
