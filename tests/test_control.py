"""Consensus controller (eqs. (1), (2), (4), (5)) against hand computations and scipy."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.signal
from hypothesis import given, settings
from hypothesis import strategies as st

from v2xsafety.control import (
    ConsensusParams,
    G,
    Gains,
    StabilityWarning,
    adjacency,
    check_stability,
    closed_loop_matrices,
    consensus_input,
    weighted_laplacian,
    zoh_discretize,
)

PAPER = Gains.from_params(ConsensusParams(gain_unit="si"))


def test_gain_units():
    g = Gains.from_params(ConsensusParams(gain_unit="g"))
    assert g.cp == pytest.approx(0.1 * G) and g.delta_cv == pytest.approx(0.11 * G)
    assert PAPER.cp == 0.1 and PAPER.cv0 == 0.05


def test_adjacency_topologies():
    np.testing.assert_array_equal(adjacency(3, "predecessor"), [[0, 0, 0], [1, 0, 0], [0, 1, 0]])
    np.testing.assert_array_equal(adjacency(3, "bidirectional"), [[0, 1, 0], [1, 0, 1], [0, 1, 0]])
    np.testing.assert_array_equal(
        adjacency(4, "leader_predecessor"),
        [[0, 0, 0, 0], [1, 0, 0, 0], [1, 1, 0, 0], [1, 0, 1, 0]],
    )


def test_laplacian_rows_sum_to_zero_and_match_eq1():
    W = adjacency(4, "bidirectional")
    L = weighted_laplacian(W, np.array([0.1, 0.2, 0.3, 0.4]))
    np.testing.assert_allclose(L.sum(axis=1), 0.0, atol=1e-15)
    x = np.array([1.0, -2.0, 0.5, 3.0])
    # hand: row 2 = 0.3*((x2-x1) + (x2-x3))
    assert (L @ x)[2] == pytest.approx(0.3 * ((0.5 + 2.0) + (0.5 - 3.0)))


def test_controller_hand_computed_two_vehicles():
    """u^1 for a follower behind the lead, eq. (4), computed by hand."""
    W = adjacency(2, "predecessor")
    p = np.array([0.0, 2.0])  # follower 2 m ahead of its slot
    v = np.array([0.0, 1.5])  # and 1.5 m/s too fast
    g = PAPER
    u0 = consensus_input(1, p, v, W, 0.0, g.cp, g.cv, g.cp0, g.cv0, g.delta_cp, g.delta_cv)
    assert u0 == pytest.approx(-(0.1 * 2.0) - 0.23 * 1.5 - 0.08 * 2.0 - 0.05 * 1.5)
    u1 = consensus_input(1, p, v, W, 1.0, g.cp, g.cv, g.cp0, g.cv0, g.delta_cp, g.delta_cv)
    assert u1 == pytest.approx(-(0.14 * 2.0) - 0.34 * 1.5 - 0.08 * 2.0 - 0.05 * 1.5)


@settings(max_examples=50, deadline=None)
@given(
    n=st.integers(2, 6),
    topo=st.sampled_from(["predecessor", "bidirectional", "leader_predecessor"]),
    seed=st.integers(0, 2**32 - 1),
)
def test_kernel_matches_stacked_form_eq5(n, topo, seed):
    """u = -[c0p I + Lp, c0v I + Lv] x (eq. (5)) equals the per-vehicle sum of eq. (4)."""
    rng = np.random.default_rng(seed)
    p, v = rng.normal(size=n), rng.normal(size=n)
    theta = rng.integers(0, 2, size=n).astype(float)
    W = adjacency(n, topo)
    g = PAPER
    Abar, _ = closed_loop_matrices(g, W, theta)
    u_stacked = Abar[n:, :] @ np.concatenate([p, v])
    u_kernel = [
        consensus_input(i, p, v, W, theta[i], g.cp, g.cv, g.cp0, g.cv0, g.delta_cp, g.delta_cv)
        for i in range(n)
    ]
    np.testing.assert_allclose(u_kernel, u_stacked, rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("ts", [0.001, 0.01, 0.1])
@pytest.mark.parametrize("topo", ["predecessor", "bidirectional"])
def test_zoh_matches_scipy(ts, topo):
    Abar, Bbar = closed_loop_matrices(PAPER, adjacency(3, topo), 1.0)
    A, B = zoh_discretize(Abar, Bbar, ts)
    n = Abar.shape[0]
    Ad, Bd, *_ = scipy.signal.cont2discrete((Abar, Bbar, np.eye(n), np.zeros_like(Bbar)), ts, "zoh")
    np.testing.assert_allclose(A, Ad, rtol=1e-10, atol=1e-13)
    np.testing.assert_allclose(B, Bd, rtol=1e-10, atol=1e-13)


def test_zoh_of_double_integrator_closed_form():
    """With zero gains each vehicle is a double integrator: A = [[1, T], [0, 1]], B = [T^2/2, T]."""
    zero = Gains(0, 0, 0, 0, 0, 0)
    A, B = zoh_discretize(*closed_loop_matrices(zero, adjacency(1, "predecessor")), 0.2)
    np.testing.assert_allclose(A, [[1, 0.2], [0, 1]], atol=1e-15)
    np.testing.assert_allclose(B, [[0.02], [0.2]], atol=1e-15)


def test_paper_gains_are_stable_and_negative_gains_warn():
    W = adjacency(5, "predecessor")
    for theta in (0.0, 1.0):
        res = check_stability(Gains.from_params(ConsensusParams()), W, 0.01, theta)
        assert res["stable"]
    bad = Gains(-0.5, 0.23, 0.08, 0.05, 0.0, 0.0)
    with pytest.warns(StabilityWarning, match="unstable closed loop"):
        res = check_stability(bad, W, 0.01)
    assert not res["stable"]


@pytest.mark.parametrize("topo", ["predecessor", "bidirectional", "leader_predecessor"])
def test_closed_loop_follower_block_is_the_exogenous_lead_loop(topo):
    """closed_loop: the followers' rows and columns of the whole network (the headway sum
    starts at vehicle 1, so the lead's speed is not in it) are the loop with the lead
    exogenous; h = 0 gives eq. (2)'s Abar and K = -Abar's lower rows (eq. (5))."""
    from v2xsafety.control.consensus import closed_loop, held_input_loop, sampled_loop_matrix

    n, h, ts = 4, 0.8, 0.05
    W = adjacency(n, topo)
    full = closed_loop(PAPER, W, 1.0, time_headway_s=h, sample_time_s=ts)
    fol = closed_loop(PAPER, W, 1.0, time_headway_s=h, exogenous_lead=True, sample_time_s=ts)
    keep = np.r_[1:n, n + 1 : 2 * n]
    np.testing.assert_allclose(full.Abar[np.ix_(keep, keep)], fol.Abar, rtol=1e-15, atol=0)
    np.testing.assert_allclose(full.S[np.ix_(keep, keep)], fol.S, rtol=1e-15, atol=1e-17)
    np.testing.assert_array_equal(fol.T, np.tril(np.ones((n - 1, n - 1))))
    np.testing.assert_array_equal(full.T[0], 0.0)
    np.testing.assert_array_equal(full.T[:, 0], 0.0)
    np.testing.assert_array_equal(fol.S, held_input_loop(fol.K, ts))
    np.testing.assert_array_equal(sampled_loop_matrix(PAPER, W, ts, 1.0, h), full.S)
    zero_h = closed_loop(PAPER, W, 1.0)
    np.testing.assert_array_equal(zero_h.Abar, closed_loop_matrices(PAPER, W, 1.0)[0])
    np.testing.assert_array_equal(zero_h.K, -zero_h.Abar[n:, :])


def test_spacing_errors_hand_computed_four_vehicles_with_headway():
    """Eq. (1) with d = 10 m, h = 0.5 s, four vehicles, by hand:
    p^i = x_i - x_0 + i d + h (v_1 + ... + v_i), v^i = v_i - v_0."""
    from v2xsafety.control.spacing import spacing_errors, spacing_errors_array

    x = np.array([100.0, 85.0, 62.0, 40.0])
    v = np.array([20.0, 22.0, 18.0, 21.0])
    d, h = 10.0, 0.5
    p_hand = [
        0.0,
        85.0 - 100.0 + 10.0 + 0.5 * 22.0,  # 6: 11 m desired behind the lead, 15 m actual
        62.0 - 100.0 + 20.0 + 0.5 * (22.0 + 18.0),  # 2
        40.0 - 100.0 + 30.0 + 0.5 * (22.0 + 18.0 + 21.0),  # 0.5
    ]
    v_hand = [0.0, 2.0, -2.0, 1.0]
    p_out, v_out = np.full(4, np.nan), np.full(4, np.nan)
    spacing_errors(x, v, d, h, p_out, v_out)
    np.testing.assert_array_equal(p_out, p_hand)
    np.testing.assert_array_equal(v_out, v_hand)
    # p^i - p^{i-1} = (d + h v_i) - (x_{i-1} - x_i): desired minus actual gap
    np.testing.assert_allclose(np.diff(p_out), d + h * v[1:] - (x[:-1] - x[1:]), rtol=1e-14)
    # the NumPy wrapper is the same computation, for one string or a stack of them
    p_np, v_np = spacing_errors_array(x, v, d, h)
    np.testing.assert_array_equal(p_np, p_out)
    np.testing.assert_array_equal(v_np, v_out)
    P, V = spacing_errors_array(np.stack([x, x + 1.0]), np.stack([v, v]), d, h)
    assert P.shape == (2, 4) and V.shape == (2, 4)
    np.testing.assert_array_equal(P[0], p_out)
    np.testing.assert_allclose(P[1], p_out, atol=1e-13)
    # h = 0: constant spacing
    p0, _ = spacing_errors_array(x, v, d)
    np.testing.assert_array_equal(p0, [0.0, -5.0, -18.0, -30.0])


def test_spacing_errors_array_bad_input_names_the_fields():
    from v2xsafety.control.spacing import spacing_errors_array
    from v2xsafety.errors import InputError

    with pytest.raises(InputError, match=r"controller\.time_headway_s"):
        spacing_errors_array([0.0, -10.0], [1.0, 1.0], 10.0, -0.1)
    with pytest.raises(InputError, match="same shape"):
        spacing_errors_array([0.0, -10.0], [1.0], 10.0)


def test_trigger_eq3_on_from_the_warning_until_standstill():
    """theta_k^i (eq. (3)): 0 before the reception step, 1 from it on while the vehicle
    moves (Sec. 2.2: "until the vehicle is at complete standstill"), 0 once it stands;
    a warning that never arrives (NC) never turns it on.  Same inside a kernel."""
    from numba import njit

    from v2xsafety.control.trigger import trigger

    k_warn = 7
    assert [trigger(k, k_warn, False) for k in (0, 6, 7, 8, 10_000)] == [0, 0, 1, 1, 1]
    assert trigger(8, k_warn, True) == 0.0 and trigger(6, k_warn, True) == 0.0
    never = np.iinfo(np.int64).max
    assert trigger(10**9, never, False) == 0.0
    assert isinstance(trigger(7, 7, False), float)

    @njit
    def theta_sequence(n_steps, k_warn, k_stop):
        out = np.empty(n_steps)
        for k in range(n_steps):
            out[k] = trigger(k, k_warn, k >= k_stop)
        return out

    np.testing.assert_array_equal(theta_sequence(8, 2, 5), [0, 0, 1, 1, 1, 0, 0, 0])
