"""Validation of warning delivery (issue 4) against queueing theory and the paper's Sec. 3-4.

Statistical tests use independent samples only: one tagged warning per
scenario index, each keyed by (seed, scenario) and never two customers of the
same queue.  Seeds are fixed, so every run is deterministic; each test states
its significance level ALPHA (a correct model is rejected with probability
ALPHA per test) and each goodness-of-fit check is paired with a wrong
alternative that the same test must reject, to show that it can fail.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from scipy import stats

from v2xsafety.comm import (
    CommParams,
    WarningMessage,
    make_warning,
    mm1_sojourn_cdf,
    reception_step,
    reception_steps,
    sample_delivery,
    sample_first_delays,
    sample_mm1,
    sample_slotted,
    sample_warning_delays,
    slotted_constants,
    slotted_stationary_pmf,
)
from v2xsafety.errors import InputError
from v2xsafety.scenario import load_scenario

ALPHA = 1e-3  # significance level of each goodness-of-fit test
N = 20_000  # independent samples per fit
MU = 100.0  # service rate [1/s]
LOADS = (0.2, 0.5, 0.8, 0.95)


# ------------------------------------------------------------------ defaults = paper values
def test_defaults_are_the_papers_values():
    c = CommParams()
    assert c.mean_queue_delay_s == pytest.approx(0.05)  # Sec. 5: tau_q mean 0.05 s
    assert c.tau_ul_s + c.tau_dl_s == pytest.approx(0.015)  # Sec. 5: 15 ms
    assert (c.slice_latency_min_s, c.slice_latency_max_s) == (0.005, 0.015)  # Sec. 3.3
    assert c.reaction_time_s == 0.7 and c.reaction_time_model == "fixed"  # Sec. 3.1
    assert c.base_station_in_range and c.perfect_handover  # Sec. 3 assumptions
    assert load_scenario(None).comm == c


@pytest.mark.parametrize(
    "changes, field",
    [
        ({"arrival_rate_hz": 100.0}, "arrival_rate_hz"),
        ({"arrival_rate_hz": 150.0}, "arrival_rate_hz"),
        ({"slice_latency_min_s": 0.02}, "slice_latency_min_s"),
        ({"queue_model": "slotted", "slot_s": 0.02}, "slot_s"),
        ({"handover_miss_prob": 1.5}, "handover_miss_prob"),
    ],
)
def test_invalid_parameters_are_rejected_naming_the_field(changes, field):
    with pytest.raises(InputError, match=field):
        CommParams(**changes)


def test_unstable_queue_rejected_through_scenario_overrides():
    with pytest.raises(InputError, match=r"comm\.arrival_rate_hz .*rate stability"):
        load_scenario(None, ["comm.arrival_rate_hz=120"])


def test_scheme_case_insensitive():
    """The scenario asks the registry (the section itself imports none, issue 22)."""
    from v2xsafety.scenario import Scenario

    assert Scenario(comm=CommParams(scheme="sv2i")).comm.scheme == "SV2I"
    assert Scenario(comm=CommParams(scheme="v2I")).comm.scheme == "V2I"
    with pytest.raises(InputError, match=r"comm\.scheme = '5G' is not allowed: choose one of NC"):
        Scenario(comm=CommParams(scheme="5G"))
    with pytest.raises(InputError, match=r"comm\.scheme = '5G' is not allowed"):
        load_scenario(None, ["comm.scheme=5G"])
    with pytest.raises(InputError, match=r"comm\.scheme = '5G' is not allowed"):
        sample_delivery(CommParams(scheme="5G"), 0, np.arange(2), 1)  # a bare section too


# ------------------------------------------------------------------ (a) stationary M/M/1
@pytest.mark.parametrize("rho", LOADS)
def test_mm1_sojourn_is_exponential_mu_minus_lambda(rho):
    lam = rho * MU
    q = sample_mm1(lam, MU, seed=1, scenario_indices=np.arange(N))
    p = stats.kstest(q.sojourn_s, lambda t: mm1_sojourn_cdf(t, lam, MU)).pvalue
    assert p > ALPHA, f"KS p = {p:.3g} at rho = {rho}"
    # power: the same test rejects Exp(mu), the law without queueing
    assert stats.kstest(q.sojourn_s, "expon", args=(0, 1 / MU)).pvalue < 1e-9


@pytest.mark.parametrize("rho", LOADS)
def test_mm1_waiting_time_atom_and_tail(rho):
    lam = rho * MU
    q = sample_mm1(lam, MU, seed=2, scenario_indices=np.arange(N))
    zero = int(np.sum(q.wait_s == 0.0))
    assert np.array_equal(q.wait_s == 0.0, q.n_ahead == 0)
    assert stats.binomtest(zero, N, 1.0 - rho).pvalue > ALPHA  # P(W_q = 0) = 1 - rho
    # P(W_q > t | W_q > 0) = exp(-(mu - lambda) t)
    pos = q.wait_s[q.wait_s > 0]
    assert stats.kstest(pos, "expon", args=(0, 1 / (MU - lam))).pvalue > ALPHA
    # N ~ Geometric(1 - rho) on {0, 1, ...}: chi-square on {0..5, >5}
    _chi2_geometric(q.n_ahead, rho, start=0)


def test_mm1_no_background_traffic_is_one_service():
    q = sample_mm1(0.0, MU, seed=3, scenario_indices=np.arange(N))
    assert np.all(q.n_ahead == 0)
    assert stats.kstest(q.sojourn_s, "expon", args=(0, 1 / MU)).pvalue > ALPHA


def _chi2_geometric(x, ratio, start, bins=6):
    """Chi-square test of P(X = start + n) = (1 - ratio) ratio^n on start..start+bins-1, rest."""
    ks = np.arange(bins)
    probs = (1 - ratio) * ratio**ks
    probs = np.append(probs, ratio**bins)
    obs = np.array([np.sum(x == start + k) for k in ks] + [np.sum(x >= start + bins)])
    keep = probs * x.size >= 5
    obs_k, exp_k = obs[keep], probs[keep] * x.size
    exp_k *= obs_k.sum() / exp_k.sum()
    p = stats.chisquare(obs_k, exp_k).pvalue
    assert p > ALPHA, f"chi-square p = {p:.3g}"
    return p


# ------------------------------------------------------------------ (b) slotted eq. (queueing)
def _chi2_sojourn_slots(d, sigma):
    """Chi-square test of D ~ Geometric(sigma) on {1, 2, ...} over about 12 bins."""
    ratio = 1 - sigma
    top = max(6, int(np.log(0.01) / np.log(ratio)))  # about 99 % of the mass below
    edges = np.unique(np.linspace(1, top, 12).astype(int))
    probs = np.diff(np.append(1 - ratio ** (edges - 1), 1.0))  # P(edge_i <= D < edge_i+1)
    obs = np.array(
        [np.sum((d >= lo) & (d < hi)) for lo, hi in zip(edges[:-1], edges[1:], strict=True)]
    )
    obs = np.append(obs, np.sum(d >= edges[-1]))
    p = stats.chisquare(obs, probs * d.size).pvalue
    assert p > ALPHA, f"chi-square p = {p:.3g}"
    # power: the same test rejects a 10 % error in sigma
    wrong = 1 - (1 - 1.1 * sigma) ** (edges - 1)
    assert stats.chisquare(obs, np.diff(np.append(wrong, 1.0)) * d.size).pvalue < ALPHA
    return p


@pytest.mark.parametrize("rho", LOADS)
def test_slotted_matches_its_closed_form_stationary_start(rho):
    lam, slot = rho * MU, 1e-3
    a, s, eta, sigma = slotted_constants(lam, MU, slot)
    assert sigma == pytest.approx((s - a) / (1 - a))
    q = sample_slotted(lam, MU, slot, seed=4, scenario_indices=np.arange(N))
    d = np.rint(q.sojourn_s / slot).astype(np.int64)
    assert np.allclose(d * slot, q.sojourn_s) and d.min() >= 1
    _chi2_sojourn_slots(d, sigma)
    assert stats.binomtest(int(np.sum(q.n_ahead == 0)), N, 1 - eta).pvalue > ALPHA
    # power: the M/M/1 atom 1 - rho is rejected at high load (eta differs from rho)
    if rho == 0.8:
        assert stats.binomtest(int(np.sum(q.n_ahead == 0)), N, 1 - rho).pvalue < 1e-6


@pytest.mark.parametrize("rho, warmup, n", [(0.5, 3_000, 5_000), (0.8, 20_000, 3_000)])
def test_slotted_warmed_up_from_empty_reaches_the_closed_form(rho, warmup, n):
    """eq. (queueing) run from l_0 = 0: the derived stationary law is really reached.

    Relaxation time of M/M/1 is 1 / (sqrt(mu) - sqrt(lambda))^2: 0.12 s at rho = 0.5,
    0.9 s at rho = 0.8; the warm-ups are 25 and 22 relaxation times.
    """
    lam, slot = rho * MU, 1e-3
    _, _, eta, sigma = slotted_constants(lam, MU, slot)
    q = sample_slotted(lam, MU, slot, seed=5, scenario_indices=np.arange(n), warmup=warmup)
    _chi2_geometric(q.n_ahead, eta, start=0)
    _chi2_sojourn_slots(np.rint(q.sojourn_s / slot).astype(np.int64), sigma)


def test_slotted_stationary_pmf_is_invariant_under_eq_queueing():
    lam, slot = 70.0, 2e-3
    a, s, _, _ = slotted_constants(lam, MU, slot)
    ell = np.arange(400)
    pi = slotted_stationary_pmf(ell, lam, MU, slot)
    assert pi.sum() == pytest.approx(1.0, abs=1e-12)
    nxt = np.zeros_like(pi)  # one step of l' = a + max(l - d, 0)
    for lv, p in zip(ell, pi, strict=True):
        for dv, pd in ((0, 1 - s), (1, s)):
            for av, pa in ((0, 1 - a), (1, a)):
                j = av + max(lv - dv, 0)
                if j < nxt.size:
                    nxt[j] += p * pd * pa
    assert np.allclose(nxt, pi, atol=1e-12)


def test_slotted_converges_to_stationary_mm1_as_slot_shrinks():
    lam = 80.0
    ref = sample_mm1(lam, MU, seed=6, scenario_indices=np.arange(N)).sojourn_s
    ks = []
    for slot in (5e-3, 1e-3, 1e-4):
        q = sample_slotted(lam, MU, slot, seed=7, scenario_indices=np.arange(N))
        _, _, _, sigma = slotted_constants(lam, MU, slot)
        # closed-form mean of the slotted sojourn, slot / sigma = (1 - lambda slot) / (mu - lambda)
        se = q.sojourn_s.std() / math.sqrt(N)
        assert abs(q.sojourn_s.mean() - slot / sigma) < 4 * se
        ks.append(stats.ks_2samp(q.sojourn_s, ref))
    stat = [r.statistic for r in ks]
    assert stat[0] > stat[1] > stat[2]
    assert ks[0].pvalue < 1e-9  # coarse slot: clearly different
    assert ks[2].pvalue > ALPHA  # 0.1 ms slot: indistinguishable from (a) at N = 20000


# ------------------------------------------------------------------ schemes
def test_v2i_mean_grows_with_load():
    for model in ("stationary", "slotted"):
        means = []
        for rho in (0.1, 0.5, 0.8, 0.9, 0.95):
            c = CommParams(scheme="V2I", queue_model=model, arrival_rate_hz=rho * MU)
            means.append(sample_first_delays(c, 8, N).mean())
        assert np.all(np.diff(means) > 0), (model, means)


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    rho=st.floats(0.0, 0.999),
    mu=st.floats(1.0, 1e5),
    model=st.sampled_from(["stationary", "slotted"]),
)
def test_sv2i_within_bounds_and_independent_of_load(rho, mu, model):
    """Regular traffic on the other slice never changes the warning's delay (any load)."""
    base = CommParams(scheme="SV2I")
    c = CommParams(
        scheme="SV2I",
        arrival_rate_hz=rho * mu,
        service_rate_hz=mu,
        queue_model=model,
        slot_s=min(1e-3, 1 / mu),
    )
    d = sample_warning_delays(c, 9, np.arange(2000), 2)
    legs = c.tau_ul_s + c.tau_dl_s
    assert d.min() >= legs + 0.005 and d.max() <= legs + 0.015
    assert np.array_equal(d, sample_warning_delays(base, 9, np.arange(2000), 2))


def test_sv2i_slice_latency_is_uniform():
    d = sample_first_delays(CommParams(scheme="SV2I"), 10, N) - 0.015
    assert stats.kstest(d, "uniform", args=(0.005, 0.010)).pvalue > ALPHA


def test_v2i_is_legs_plus_queue_shared_by_followers():
    c = CommParams(scheme="V2I")
    d = sample_warning_delays(c, 11, np.arange(1000), 4)
    q = sample_mm1(c.arrival_rate_hz, c.service_rate_hz, 11, np.arange(1000))
    assert np.allclose(d[:, 0], 0.015 + q.sojourn_s, rtol=0, atol=1e-15)
    assert np.all(d == d[:, :1])  # one broadcast: every follower in range at the same time


def test_nc_fixed_reaction_adds_up_along_the_string():
    d = sample_warning_delays(CommParams(scheme="NC"), 12, np.arange(10), 5)
    assert np.allclose(d, 0.7 * np.arange(1, 6))


def test_nc_lognormal_reaction_times():
    c = CommParams(scheme="NC", reaction_time_model="lognormal")
    d = sample_warning_delays(c, 13, np.arange(N), 3)
    rt = np.diff(np.concatenate([np.zeros((N, 1)), d], axis=1), axis=1)
    for m in range(3):  # each follower's own RT ~ LogNormal(ln 0.7, 0.43)
        z = np.log(rt[:, m])
        assert stats.kstest(z, "norm", args=(math.log(0.7), 0.43)).pvalue > ALPHA
    # followers' RTs are independent (keyed by vehicle)
    assert abs(stats.pearsonr(rt[:, 0], rt[:, 1]).statistic) < 4 / math.sqrt(N)


def test_nc_truncated_lognormal_reaction_times():
    """RT truncated to [0.3, 2.5] s by redrawing: exactly a truncated lognormal, and a
    draw already inside the window is the untruncated draw."""
    c = CommParams(scheme="NC", reaction_time_model="lognormal")
    t = c.replace(reaction_time_min_s=0.3, reaction_time_max_s=2.5)
    free = sample_warning_delays(c, 14, np.arange(N), 1)[:, 0]
    cut = sample_warning_delays(t, 14, np.arange(N), 1)[:, 0]
    assert cut.min() >= 0.3 and cut.max() <= 2.5
    inside = (free >= 0.3) & (free <= 2.5)
    np.testing.assert_array_equal(cut[inside], free[inside])
    assert (~inside).sum() > 0  # the window does cut something at N draws
    lo, hi = (math.log(x / 0.7) / 0.43 for x in (0.3, 2.5))
    z = np.log(cut / 0.7) / 0.43
    assert stats.kstest(z, stats.truncnorm(lo, hi).cdf).pvalue > ALPHA
    assert stats.kstest(z, "norm").pvalue < ALPHA  # power: the untruncated law is rejected
    assert t.reaction_time_window_prob == pytest.approx(
        stats.norm.cdf(hi) - stats.norm.cdf(lo), rel=1e-12
    )


@pytest.mark.parametrize(
    "over, word",
    [
        ({"reaction_time_min_s": 1.0, "reaction_time_max_s": 1.0}, "reaction_time_max_s"),
        ({"reaction_time_min_s": 3.0}, "at least 0.01"),
    ],
)
def test_reaction_time_window_errors(over, word):
    with pytest.raises(InputError, match=word):
        CommParams(scheme="NC", reaction_time_model="lognormal", **over)


def test_no_base_station_falls_back_to_nc():
    for scheme in ("V2I", "SV2I"):
        c = CommParams(scheme=scheme, base_station_in_range=False, reaction_time_model="lognormal")
        nc = c.replace(scheme="NC")
        out = sample_delivery(c, 14, np.arange(500), 3)
        assert np.array_equal(out.informed_s, sample_warning_delays(nc, 14, np.arange(500), 3))
        assert not out.warned.any()


def test_imperfect_handover():
    c = CommParams(scheme="V2I", perfect_handover=False, reaction_time_model="lognormal")
    idx = np.arange(N)
    perfect = sample_warning_delays(c.replace(perfect_handover=True), 15, idx, 3)
    assert np.array_equal(
        sample_warning_delays(c.replace(handover_miss_prob=0.0), 15, idx, 3), perfect
    )
    nc = sample_warning_delays(c.replace(scheme="NC"), 15, idx, 3)
    assert np.array_equal(sample_warning_delays(c.replace(handover_miss_prob=1.0), 15, idx, 3), nc)
    out = sample_delivery(c.replace(handover_miss_prob=0.3), 15, idx, 3)
    missed = ~out.warned
    for m in range(3):  # each follower misses independently with probability 0.3
        assert stats.binomtest(int(missed[:, m].sum()), N, 0.3).pvalue > ALPHA
    # a follower reacts to its predecessor after its own RT (the NC draws of the same
    # vehicle), or earlier when it gets the broadcast first
    prev = np.concatenate([np.zeros((N, 1)), out.informed_s[:, :-1]], axis=1)
    rt_own = np.diff(np.concatenate([np.zeros((N, 1)), nc], axis=1), axis=1)
    t_nc = prev + rt_own
    np.testing.assert_allclose(out.informed_s[missed], t_nc[missed], rtol=0, atol=1e-12)
    np.testing.assert_allclose(
        out.informed_s[~missed], np.minimum(out.warned_s, t_nc)[~missed], rtol=0, atol=1e-12
    )
    assert np.mean(out.informed_s[~missed] == out.warned_s[~missed]) > 0.999


# ------------------------------------------------------------------ reproducibility
@pytest.mark.parametrize("scheme", ["NC", "V2I", "SV2I"])
@pytest.mark.parametrize("model", ["stationary", "slotted"])
def test_draws_depend_only_on_seed_scenario_vehicle(scheme, model):
    c = CommParams(
        scheme=scheme, queue_model=model, reaction_time_model="lognormal", perfect_handover=False
    )
    idx = np.arange(3000)
    full = sample_warning_delays(c, 16, idx, 4)
    assert np.array_equal(full, sample_warning_delays(c, 16, idx, 4))
    perm = np.random.default_rng(0).permutation(idx)
    assert np.array_equal(sample_warning_delays(c, 16, perm, 4), full[perm])
    parts = [
        sample_warning_delays(c, 16, idx[a:b], 4) for a, b in ((0, 7), (7, 1000), (1000, 3000))
    ]
    assert np.array_equal(np.concatenate(parts), full)
    # more followers never change the first ones
    assert np.array_equal(sample_warning_delays(c, 16, idx, 2), full[:, :2])
    if scheme != "NC" or c.reaction_time_model == "lognormal":
        assert not np.array_equal(sample_warning_delays(c, 17, idx, 4), full)


def test_bad_api_input():
    c = CommParams()
    with pytest.raises(InputError, match="n_followers"):
        sample_warning_delays(c, 0, np.arange(3), 0)
    with pytest.raises(InputError, match="scenario_indices"):
        sample_warning_delays(c, 0, np.array([0.5]), 1)
    with pytest.raises(InputError, match="seed"):
        sample_warning_delays(c, -1, np.arange(3), 1)
    with pytest.raises(InputError, match="arrival_rate_hz"):
        sample_mm1(100.0, 100.0, 0, np.arange(3))
    with pytest.raises(InputError, match="slot_s"):
        sample_slotted(50.0, 100.0, 0.02, 0, np.arange(3))


# ------------------------------------------------------------------ r = ceil(delay / T_s)
@pytest.mark.parametrize(
    "delay, ts, r",
    [(0.7, 0.1, 7), (0.3, 0.1, 3), (0.015, 0.005, 3), (0.0, 0.01, 0), (0.0151, 0.005, 4),
     (0.7, 0.01, 70), (0.065, 0.01, 7), (1e-12, 0.01, 1)],
)  # fmt: skip
def test_reception_step_examples(delay, ts, r):
    assert reception_step(delay, ts) == r


@settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(k=st.integers(0, 10**6), ts=st.sampled_from([1e-3, 0.01, 0.02, 0.05, 0.1, 0.005, 3e-4]))
def test_reception_step_exact_multiples(k, ts):
    assert reception_step(k * ts, ts) == k
    assert reception_step(float(f"{k * ts:.12g}"), ts) == k  # the decimal spelling too
    if k > 0:
        assert reception_step((k - 0.5) * ts, ts) == k
        assert reception_step(k * ts * (1 + 1e-6), ts) == k + 1


@settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(delay=st.floats(0.0, 100.0), ts=st.floats(1e-4, 1.0))
def test_reception_step_brackets_the_delay(delay, ts):
    r = reception_step(delay, ts)
    assert (r - 1) * ts < delay * (1 + 1e-9) and delay <= r * ts * (1 + 1e-9)


def test_reception_steps_vectorised_and_validated():
    d = sample_first_delays(CommParams(scheme="V2I"), 0, 1000)
    r = reception_steps(d, 0.01)
    assert r.dtype == np.int64 and np.array_equal(r, [reception_step(x, 0.01) for x in d])
    with pytest.raises(InputError, match="delay_s"):
        reception_steps([-1.0], 0.01)
    with pytest.raises(InputError, match="sample_time_s"):
        reception_steps([1.0], 0.0)


# ------------------------------------------------------------------ the DENM-shaped record
def test_warning_record():
    w = make_warning(CommParams(), detection_time_s=2.5, event_position_m=100.0)
    assert (w.cause_code, w.sub_cause_code, w.station_type) == (99, 1, 5)
    assert w.station_id == 0 and w.reference_time_s == w.detection_time_s
    assert w.is_valid_at(2.5) and w.is_valid_at(602.5) and not w.is_valid_at(603.0)
    assert w.is_relevant_to(-400.0) and not w.is_relevant_to(-401.0)
    with pytest.raises(AttributeError):
        w.cause_code = 3  # frozen
    with pytest.raises(InputError, match="reference_time_s"):
        WarningMessage(0, 0, 1.0, 0.5, 0.0, 500.0, 600.0)
