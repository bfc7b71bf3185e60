"""String stability of the consensus law (docs/model.md section 6): closed forms, the
classic constant-spacing result, and the frequency responses against a time-domain
simulation of the engine's own control law."""

from __future__ import annotations

import json

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.integrate import solve_ivp

from tests.helpers import run_cli, run_main
from v2xsafety.control.consensus import (
    Gains,
    StabilityWarning,
    adjacency,
    check_stability,
    closed_loop_matrices,
    consensus_input,
)
from v2xsafety.control.params import ConsensusParams
from v2xsafety.control.string_stability import (
    closed_loop_modes,
    predecessor_transfer,
    spacing_error_response,
    string_stability,
)
from v2xsafety.experiments import case_scenario, simulate_platoon

PAPER = Gains.from_params(ConsensusParams())  # the paper's gains, per g
W_GRID = np.logspace(-2, 2, 400)


@pytest.mark.parametrize("theta", [0.0, 1.0])
def test_predecessor_closed_form(theta):
    """(S.2): E_1 = A_0 / D(s) and E_i = H(s) E_{i-1} for the predecessor topology."""
    G = spacing_error_response(PAPER, adjacency(5, "predecessor"), W_GRID, theta)
    H = predecessor_transfer(PAPER, W_GRID, theta)
    s = 1j * W_GRID
    kp = PAPER.cp + theta * PAPER.delta_cp
    kv = PAPER.cv + theta * PAPER.delta_cv
    D = s * s + (kv + PAPER.cv0) * s + kp + PAPER.cp0
    np.testing.assert_allclose(G[:, 0], 1.0 / D, rtol=1e-10)
    for i in range(1, 4):
        np.testing.assert_allclose(G[:, i] / G[:, i - 1], H, rtol=1e-9)


def test_paper_gains_string_stable_only_with_leader_terms():
    """With the paper's absolute gains c_0 the predecessor string is string stable
    (sup |H| < 1); without them it is not (constant spacing, predecessor only:
    |H(jω)| > 1 for 0 < ω < sqrt(2 c^p), Seiler, Pant & Hedrick, IEEE TAC 49(10), 2004)."""
    for theta in (0.0, 1.0):
        ss = string_stability(PAPER, 5, "predecessor", theta)
        sup_h = np.abs(predecessor_transfer(PAPER, np.logspace(-3, 3, 200_001), theta)).max()
        assert ss.max_ratio == pytest.approx(sup_h, rel=1e-6)
        assert ss.string_stable and ss.max_ratio < 1.0
        assert np.all(np.diff(ss.peak_gain_s2) < 0)  # the peak error shrinks down the string
    bare = Gains(PAPER.cp, PAPER.cv, 0.0, 0.0, PAPER.delta_cp, PAPER.delta_cv)
    ss = string_stability(bare, 5, "predecessor", 0.0)
    assert not ss.string_stable and ss.max_ratio > 1.0
    w = np.array([0.5, 1.0, 1.3]) * np.sqrt(2 * bare.cp)
    H = np.abs(predecessor_transfer(bare, w))
    assert H[0] > 1.0 and H[1] == pytest.approx(1.0, abs=1e-12) and H[2] < 1.0


def test_leader_predecessor_moves_followers_as_one_body():
    """Leader-predecessor graph, constant spacing, errors referred to the lead: from
    follower 2 on, Xi_i = Xi_{i-1} exactly (substitute Xi_1 = -A_0/D into (S.1)), so their
    spacing errors vanish at every frequency and nothing is amplified."""
    G = np.abs(spacing_error_response(PAPER, adjacency(5, "leader_predecessor"), W_GRID, 1.0))
    assert np.all(G[:, 1:] < 1e-12 * G[:, 0].max())
    ss = string_stability(PAPER, 5, "leader_predecessor", 1.0)
    assert ss.string_stable and ss.max_ratio < 1e-12


@settings(max_examples=40, deadline=None)
@given(cp=st.floats(0.01, 20.0), cv=st.floats(0.01, 20.0))
def test_constant_spacing_without_leader_information_is_never_string_stable(cp, cv):
    """Any positive PD gains, predecessor only, no absolute terms: string unstable."""
    g = Gains(cp, cv, 0.0, 0.0, 0.0, 0.0)
    ss = string_stability(g, 3, "predecessor")
    assert ss.string_stable is False and ss.max_ratio > 1.0


def test_modes_are_the_follower_block_of_eq_2():
    """h = 0, predecessor: eq. (2) is block triangular (no edge to the lead), so the
    followers' modes are eigenvalues of eq. (2)'s Abar."""
    W = adjacency(4, "predecessor")
    Abar, _ = closed_loop_matrices(PAPER, W, theta=np.array([0.0, 1.0, 1.0, 1.0]))
    lam_all = np.linalg.eigvals(Abar)
    m = closed_loop_modes(PAPER, W, 1.0, sample_time_s=0.01)
    Kp = PAPER.cp0 * np.eye(3) + (PAPER.cp + PAPER.delta_cp) * (np.eye(3) - np.eye(3, k=-1))
    Kv = PAPER.cv0 * np.eye(3) + (PAPER.cv + PAPER.delta_cv) * (np.eye(3) - np.eye(3, k=-1))
    lam_f = np.linalg.eigvals(np.block([[np.zeros((3, 3)), np.eye(3)], [-Kp, -Kv]]))
    for lam in lam_f:  # triple (defective) roots: eigvals is accurate to ~eps^(1/3)
        assert np.min(np.abs(lam_all - lam)) < 1e-4
    assert m["max_real_eig_per_s"] == pytest.approx(lam_f.real.max(), rel=1e-4)
    # eq. (2)'s ZOH e^{Abar T_s}: spectral radius e^{T_s max Re(lambda)}
    assert m["zoh_spectral_radius"] == pytest.approx(
        np.exp(0.01 * m["max_real_eig_per_s"]), rel=1e-9
    )


def _hand_headway_loop(n: int, h: float) -> np.ndarray:
    """Followers' loop of five vehicles, predecessor graph, add-on on, by hand: with
    p^i = xi_i + h (w_1 + ... + w_i) and v^i = w_i, eq. (4) gives
    xi_i'' = -K (p^i - p^{i-1}) - c_0^p p^i - C (w_i - w_{i-1}) - c_0^v w_i."""
    kp, kv = PAPER.cp + PAPER.delta_cp, PAPER.cv + PAPER.delta_cv
    m = n - 1
    Kp = np.zeros((m, m))
    Kv = np.zeros((m, m))
    for i in range(m):
        Kp[i, i], Kv[i, i] = kp + PAPER.cp0, kv + PAPER.cv0
        if i > 0:
            Kp[i, i - 1], Kv[i, i - 1] = -kp, -kv
    T = np.array([[1.0 if j <= i else 0.0 for j in range(m)] for i in range(m)])
    return np.block([[np.zeros((m, m)), np.eye(m)], [-Kp, -(Kv + h * Kp @ T)]])


def test_check_stability_uses_the_time_headway():
    """Five vehicles at h = 0.5 s: check_stability's slowest mode is closed_loop_modes'
    (-0.489 1/s; the constant-spacing loop's -0.688 1/s was reported before), and both are
    the eigenvalues of the hand-built matrix; h = 0 is unchanged."""
    W = adjacency(5, "predecessor")
    res = check_stability(PAPER, W, 0.01, 1.0, exogenous_lead=True, time_headway_s=0.5)
    modes = closed_loop_modes(PAPER, W, 1.0, sample_time_s=0.01, time_headway_s=0.5)
    Abar = _hand_headway_loop(5, 0.5)
    lam = np.linalg.eigvals(Abar)  # 4-fold defective roots: accurate to ~eps^(1/4)
    # the same roots exactly: the 2x2 diagonal block s^2 + (K_v + h K_p) s + K_p of each follower
    kp = PAPER.cp + PAPER.delta_cp + PAPER.cp0
    kv = PAPER.cv + PAPER.delta_cv + PAPER.cv0 + 0.5 * kp
    slowest = (-kv + np.sqrt(kv * kv - 4.0 * kp)) / 2.0
    assert slowest == pytest.approx(-0.4887, abs=5e-4)
    assert lam.real.max() == pytest.approx(slowest, rel=1e-3)
    assert res["max_real_eig_per_s"] == pytest.approx(slowest, rel=1e-12)
    assert modes["max_real_eig_per_s"] == pytest.approx(slowest, rel=1e-12)
    assert res["sampled_spectral_radius"] == pytest.approx(
        modes["sampled_spectral_radius"], rel=1e-14
    )
    assert res["spectral_radius"] == pytest.approx(modes["zoh_spectral_radius"], rel=1e-14)
    assert res["spectral_radius"] == pytest.approx(np.exp(0.01 * slowest), rel=1e-9)
    # h = 0: the constant-spacing loop, as before the keyword existed
    res0 = check_stability(PAPER, W, 0.01, 1.0, exogenous_lead=True, time_headway_s=0.0)
    assert res0 == check_stability(PAPER, W, 0.01, 1.0, exogenous_lead=True)
    assert res0["max_real_eig_per_s"] == pytest.approx(-0.6877244279, rel=1e-9)
    assert res0["max_real_eig_per_s"] == closed_loop_modes(PAPER, W, 1.0)["max_real_eig_per_s"]


def _sampled_radius_closed_form(kp, kv, ts):
    """Double integrator with u = -kp p - kv v held over ts: eigenvalues of
    [[1 - ts^2 kp/2, ts - ts^2 kv/2], [-ts kp, 1 - ts kv]]."""
    M = np.array([[1 - ts * ts * kp / 2, ts - ts * ts * kv / 2], [-ts * kp, 1 - ts * kv]])
    return np.abs(np.linalg.eigvals(M)).max()


@pytest.mark.parametrize("ts", [0.01, 0.3, 0.7, 1.0])
def test_sampled_loop_radius_and_long_strings(ts):
    """The controller held over T_s (the engine): per-vehicle closed form, the same for
    any string length (predecessor graphs are block triangular: computed blockwise,
    exact for 200 vehicles where a general eigensolver is off by tens of percent)."""
    kp = PAPER.cp + PAPER.delta_cp + PAPER.cp0
    kv = PAPER.cv + PAPER.delta_cv + PAPER.cv0
    ref = _sampled_radius_closed_form(kp, kv, ts)
    for n in (2, 5, 200):
        m = closed_loop_modes(PAPER, adjacency(n, "predecessor"), 1.0, sample_time_s=ts)
        assert m["sampled_spectral_radius"] == pytest.approx(ref, rel=1e-9), n
        assert m["max_real_eig_per_s"] == pytest.approx(-0.6877244279, rel=1e-8), n
    res = check_stability(PAPER, adjacency(5, "predecessor"), ts, 1.0, warn=False,
                          exogenous_lead=True)  # fmt: skip
    assert res["sampled_spectral_radius"] == pytest.approx(ref, rel=1e-9)
    assert res["stable"] == (ref < 1.0)
    assert (ref < 1.0) == (ts < 0.523)  # this loop loses stability at T_s = 0.5228 s


def test_engine_refuses_or_warns_when_the_sampling_time_destabilises():
    """T_s = 1 s destabilises the held-input loop: refused by default, simulated with a
    StabilityWarning under controller.allow_unstable."""
    from v2xsafety.errors import InputError

    sc = case_scenario("case2", ["controller.sample_time_s=1.0"])
    with pytest.raises(InputError, match="unstable closed loop"):
        simulate_platoon(sc, scheme="SV2I", n_trace=0)
    sc = case_scenario("case2", ["controller.sample_time_s=1.0", "controller.allow_unstable=true"])
    with pytest.warns(StabilityWarning, match="sampled loop"):
        simulate_platoon(sc, scheme="SV2I", n_trace=0)


def test_unstable_loop_has_no_string_stability_verdict():
    zero = Gains(0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    ss = string_stability(zero, 4)
    assert ss.string_stable is None and np.isnan(ss.max_ratio)


def test_frequency_response_matches_time_simulation_of_the_engine_law():
    """A lead accelerating sinusoidally, 4 vehicles, bidirectional graph, time headway
    0.4 s, add-on active: the steady-state amplitude of each follower's spacing error
    from an ODE simulation with the engine's consensus_input equals |G_i(jω)| (0.5 %)."""
    n, h, d, theta = 4, 0.4, 10.0, 1.0
    W = adjacency(n, "bidirectional")
    om, amp, v_star = 0.8, 1.0, 25.0
    g = PAPER

    def rhs(t, y):
        x, v = y[:n], y[n:]
        p = np.empty(n)
        hv = 0.0
        for i in range(n):
            if i > 0:
                hv += h * v[i]
            p[i] = x[i] - x[0] + i * d + hv
        ve = v - v[0]
        a = np.empty(n)
        a[0] = amp * np.sin(om * t)
        for i in range(1, n):
            a[i] = consensus_input(
                i, p, ve, W, theta, g.cp, g.cv, g.cp0, g.cv0, g.delta_cp, g.delta_cv
            )
        return np.concatenate([v, a])

    x0 = -np.arange(n) * (d + h * v_star)
    y0 = np.concatenate([x0, np.full(n, v_star)])
    period = 2 * np.pi / om
    t_eval = np.linspace(60.0, 60.0 + 3 * period, 3001)
    sol = solve_ivp(rhs, (0.0, t_eval[-1]), y0, t_eval=t_eval, rtol=1e-10, atol=1e-10)
    x, v = sol.y[:n], sol.y[n:]
    e = x[:-1] - x[1:] - d - h * v[1:]  # spacing error of followers 1..n-1
    measured = (e.max(axis=1) - e.min(axis=1)) / 2
    G = np.abs(spacing_error_response(g, W, np.array([om]), theta, h))[0]
    np.testing.assert_allclose(measured, amp * G, rtol=5e-3)


def test_stability_cli(tmp_path):
    r = run_cli("stability", "scenarios/case2.toml", "--json", "--figure", str(tmp_path))
    assert r.returncode == 0, r.stderr
    d = json.loads(r.stdout)
    assert d["vehicles"] == 5  # case2 has 2 vehicles: the default string is 5
    for key in ("base", "addon"):
        assert d[key]["max_real_eig_per_s"] < 0 and d[key]["sampled_spectral_radius"] < 1
        # the paper's model (continuous, ideal actuators) is string stable; the loop the
        # engine runs (held, with the 0.3 s drive lag) is not (docs/model.md section 7)
        assert d[key]["string_continuous"]["string_stable"] is True
        assert d[key]["string"]["string_stable"] is False and d[key]["string"]["loop"] == "held"
        assert d[key]["held_spectral_radius"] < 1
        assert len(d[key]["string"]["peak_gain_s2"]) == 4
    assert d["base"]["string_continuous"]["max_ratio"] == pytest.approx(0.8697, abs=1e-4)
    assert d["addon"]["string_continuous"]["max_ratio"] == pytest.approx(0.9108, abs=1e-4)
    for ext in ("png", "pdf", "csv"):
        assert (tmp_path / f"string_stability.{ext}").stat().st_size > 1000
    for ext in ("png", "pdf"):
        assert (tmp_path / f"string_stability_continuous.{ext}").stat().st_size > 1000
    bad = run_main("stability", "scenarios/case2.toml", "--vehicles", "1")
    assert bad.returncode == 2 and bad.stderr.startswith("error:") and "--vehicles" in bad.stderr
    txt = run_main("stability", "scenarios/platoon5.toml", "--set", "consensus.cp0=0",
               "--set", "consensus.cv0=0")  # fmt: skip
    assert txt.returncode == 0 and "STRING UNSTABLE" in txt.stdout
