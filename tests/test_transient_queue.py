"""The LTE queue driven through time by the load: the M(t)/M/1 law of docs/model.md (8.3).

Theory used:

* Stationary M/M/1 (Kleinrock, *Queueing Systems* I, 1975, Sec. 3.2): P(N = n) =
  (1 - rho) rho^n; a tagged arrival's sojourn is Exp(mu - lambda).
* Overloaded M/M/1 from empty (lambda > mu): E[N(t)] = (lambda - mu) t + mu E[I], with I
  the total idle time; the walk returns to 0 from 1 with probability mu / lambda
  (gambler's ruin), so the visits to 0 are geometric with mean lambda / (lambda - mu),
  each Exp(lambda) long: E[I] = 1 / (lambda - mu), and E[N(t)] - (lambda - mu) t ->
  mu / (lambda - mu) exponentially fast.
* The law through a time-varying load against a direct event-by-event (Gillespie)
  simulation of the same birth-death process.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from numba import njit
from scipy import stats

from tests.helpers import assert_input_error, run_cli, run_main
from v2xsafety.comm import CommParams, sample_delivery
from v2xsafety.comm.queueing import SENDER
from v2xsafety.errors import InputError
from v2xsafety.rng import STREAM_QUEUE, uniforms
from v2xsafety.traffic.transient import evolve_law, transient_queue

ALPHA = 1e-3


def test_law_converges_to_the_stationary_geometric_law():
    p = evolve_law(np.array([1.0]), 80.0, 100.0, 60.0)  # 60 s >> relaxation time ~ 2 s
    n = np.arange(p.size)
    assert p.sum() == pytest.approx(1.0, abs=1e-12)
    np.testing.assert_allclose(p, 0.2 * 0.8**n, rtol=0, atol=1e-12)
    # and the stationary law is a fixed point
    q = evolve_law(0.2 * 0.8 ** np.arange(400), 80.0, 100.0, 5.0)
    np.testing.assert_allclose(q[:300], 0.2 * 0.8 ** np.arange(300), rtol=0, atol=1e-12)


@pytest.mark.parametrize(("lam", "mu"), [(120.0, 100.0), (300.0, 100.0)])
def test_overload_grows_at_the_drift_plus_the_idle_correction(lam, mu):
    t = 100.0
    p = evolve_law(np.array([1.0]), lam, mu, t)
    mean = float(np.dot(np.arange(p.size), p))
    assert p.sum() == pytest.approx(1.0, abs=1e-9)
    assert mean == pytest.approx((lam - mu) * t + mu / (lam - mu), rel=1e-9)
    # the spread of a reflected walk far from 0: Var N ~ (lambda + mu) t
    var = float(np.dot(np.arange(p.size) ** 2, p)) - mean**2
    assert var == pytest.approx((lam + mu) * t, rel=0.02)


@njit(cache=True)
def _gillespie(lam, mu, h, t_obs, n_rep, seed):
    """N(t_obs) of n_rep independent M(t)/M/1 paths from empty (lambda piecewise over h)."""
    np.random.seed(seed)  # noqa: NPY002 (numba's own generator)
    out = np.zeros(n_rep, dtype=np.int64)
    for r in range(n_rep):
        t, n = 0.0, 0
        while True:
            k = min(int(t / h), lam.size - 1)
            rate = lam[k] + (mu if n > 0 else 0.0)
            dt = np.random.exponential(1.0 / rate)  # noqa: NPY002
            t_next = min((k + 1) * h, t_obs)
            if t + dt >= t_next:  # no event before the rate changes (memoryless restart)
                t = t_next
                if t >= t_obs:
                    break
                continue
            t += dt
            n += 1 if np.random.random() < lam[k] / rate else -1  # noqa: NPY002
        out[r] = n
    return out


def test_law_through_a_varying_load_matches_direct_simulation():
    """A load that overloads the cell for 6 s and recovers; N at t = 27.4 s (in the
    recovery) from the law against 20,000 Gillespie paths: chi-square, pooled bins."""
    lam = np.array([60.0] * 20 + [130.0] * 6 + [40.0] * 10)
    mu, h, t_obs = 100.0, 1.0, 27.4
    law = transient_queue(lam, mu, h, at_steps=np.array([27]), at_fracs=np.array([0.4]),
                          uniforms=np.array([0.5]))  # fmt: skip
    assert law.in_system is not None
    # the exact law at t_obs, from the law at the start of step 27 (mean reported there)
    p27 = evolve_law(np.array([1.0]), 60.0, mu, 20.0)
    p27 = evolve_law(p27, 130.0, mu, 6.0)
    p27 = evolve_law(p27, 40.0, mu, 1.0)
    assert law.mean_in_system[27] == pytest.approx(np.dot(np.arange(p27.size), p27), rel=1e-9)
    p = evolve_law(p27, 40.0, mu, 0.4)
    sim = _gillespie(lam, mu, h, t_obs, 20_000, 7)
    edges = [0, 1, 2, 3, 4, 6, 8, 11, 15, 20, 30, 10**9]
    counts = np.histogram(sim, bins=edges)[0]
    cdf = np.concatenate([[0.0], np.cumsum(p)])
    probs = np.diff([cdf[min(e, p.size)] for e in edges])
    probs[-1] += 1.0 - probs.sum()
    expected = probs * sim.size
    assert expected.min() >= 5
    assert stats.chisquare(counts, expected).pvalue > ALPHA
    assert sim.mean() == pytest.approx(np.dot(np.arange(p.size), p), rel=0.03)


def test_constant_load_gives_the_stationary_draws():
    """At a constant load long after the start, inverting the transient law's survival
    function gives the stationary draw floor(log U / log rho) (the same uniform)."""
    u = uniforms(3, np.arange(5000), SENDER, STREAM_QUEUE)
    steps = np.full(5000, 250)
    fr = np.linspace(0.0, 0.99, 5000)
    got = transient_queue(np.full(300, 80.0), 100.0, 1.0, at_steps=steps, at_fracs=fr,
                          uniforms=u).in_system  # fmt: skip
    want = np.floor(np.log(u) / np.log(0.8)).astype(np.int64)
    assert np.mean(got == want) > 0.999
    assert np.max(np.abs(got - want)) <= 1


def test_given_queue_state_reproduces_the_stationary_delay():
    """sample_delivery with the stationary N handed in is bit-identical to its own draw;
    a longer queue means a later warning (N + 1 services)."""
    c = CommParams(scheme="V2I")
    idx = np.arange(3000)
    u = uniforms(11, idx, SENDER, STREAM_QUEUE)
    n = np.floor(np.log(u) / np.log(c.arrival_rate_hz / c.service_rate_hz)).astype(np.int64)
    own = sample_delivery(c, 11, idx, 2)
    given = sample_delivery(c, 11, idx, 2, in_system=n)
    np.testing.assert_array_equal(own.informed_s, given.informed_s)
    longer = sample_delivery(c, 11, idx, 2, in_system=n + 50)
    assert np.all(longer.warned_s > given.warned_s)
    # 50 extra Exp(mu) services: mean +0.5 s
    diff = (longer.warned_s - given.warned_s)[:, 0]
    assert diff.mean() == pytest.approx(50 / c.service_rate_hz, rel=0.02)
    with pytest.raises(InputError, match="in_system"):
        sample_delivery(c, 11, idx, 2, in_system=-n - 1)
    with pytest.raises(InputError, match="queue_model"):
        sample_delivery(c.replace(queue_model="slotted"), 11, idx, 2, in_system=n)


def test_a_warning_later_than_the_brake_lights():
    """A served follower acts at its own reaction to the brake status if the warning is
    later (docs/assumptions.md); the warning's time is kept for the add-on."""
    c = CommParams(scheme="V2I")
    idx = np.arange(200)
    late = sample_delivery(c, 1, idx, 2, in_system=np.full(200, 200))  # ~2 s in the queue
    assert np.all(late.warned_s > 1.0)
    np.testing.assert_allclose(late.informed_s[:, 0], c.reaction_time_s, rtol=0, atol=1e-12)
    np.testing.assert_allclose(late.informed_s[:, 1], 2 * c.reaction_time_s, rtol=0, atol=1e-12)


def test_draws_do_not_depend_on_the_batch():
    lam = np.concatenate([np.full(50, 70.0), np.full(20, 115.0), np.full(30, 90.0)])
    rng = np.random.default_rng(0)
    steps = rng.integers(0, 100, 400)
    fr = rng.random(400)
    u = rng.random(400)
    full = transient_queue(lam, 100.0, 1.0, at_steps=steps, at_fracs=fr, uniforms=u).in_system
    part = transient_queue(
        lam, 100.0, 1.0, at_steps=steps[::7], at_fracs=fr[::7], uniforms=u[::7]
    ).in_system
    np.testing.assert_array_equal(full[::7], part)


# ------------------------------------------------------------------- with SUMO traffic
_OVERLOAD = [
    "traffic.source=sumo",
    "traffic.flow_veh_per_h=6000",
    "traffic.lanes=4",
    "traffic.packet_rate_hz=1.5",
    "traffic.duration_s=500",
    "traffic.warmup_s=150",
]


def test_overloaded_cell_quasi_static_refuses_transient_runs():
    pytest.importorskip("libsumo")
    from v2xsafety.experiments import case_scenario, simulate_platoon
    from v2xsafety.traffic.coupling import queue_draws

    sc = case_scenario("case2", [*_OVERLOAD, "comm.scheme=V2I"])
    with pytest.raises(InputError, match="queue_dynamics = transient"):
        queue_draws(sc.traffic, sc.comm, sc.sim.seed, np.arange(10))
    tr = case_scenario("case2", [*_OVERLOAD, "comm.scheme=V2I", "traffic.queue_dynamics=transient"])
    q = queue_draws(tr.traffic, tr.comm, tr.sim.seed, np.arange(400))
    assert q.in_system is not None and q.in_system.max() > 20  # the overload piles packets up
    assert np.any(q.arrival_rate_hz >= tr.comm.service_rate_hz)
    # reproducible per run
    later = queue_draws(tr.traffic, tr.comm, tr.sim.seed, np.arange(100, 150))
    np.testing.assert_array_equal(later.in_system, q.in_system[100:150])
    res = simulate_platoon(tr, n_runs=400, n_trace=0)
    table = res.follower_table()
    assert "queue_in_system" in table
    # no follower waits for the warning longer than for the brake lights; the metric
    # warning_delay_s keeps the warning's own (later) reception
    start = res.metrics["braking_start_s"][:, 1]
    assert np.all(start <= tr.comm.reaction_time_s + 1e-9)
    late = res.extras["in_system"] > 100
    assert late.any()
    assert np.all(res.metrics["warning_delay_s"][late, 1] > start[late])
    sets = [a for o in [*_OVERLOAD, "traffic.queue_dynamics=transient"] for a in ("--set", o)]
    cli = run_cli("latency", "--scheme", "V2I", "--samples", "2000", *sets, "--json")
    assert cli.returncode == 0, cli.stderr
    d = json.loads(cli.stdout)
    assert d["p99_s"] > 1.0  # the warning itself, not the brake-light reaction, is reported
    refused = run_main("latency", "--scheme", "V2I", "--samples", "20", *sets[:-2])
    assert_input_error(refused, "queue_dynamics = transient")


def test_runaway_overload_is_refused_before_any_work():
    with pytest.raises(InputError, match="backlog of about 30000 packets"):
        transient_queue(np.full(300, 200.0), 100.0, 1.0)


def test_transient_needs_the_stationary_service_law():
    from v2xsafety.experiments import case_scenario

    with pytest.raises(InputError, match="comm.queue_model = 'slotted' is not allowed"):
        case_scenario(
            "case2",
            ["traffic.source=sumo", "traffic.queue_dynamics=transient", "comm.queue_model=slotted"],
        )
    # without SUMO traffic the setting has no effect and is accepted
    case_scenario("case2", ["traffic.queue_dynamics=transient", "comm.queue_model=slotted"])


def test_traffic_cli_statistics_stay_finite_without_a_warning():
    pytest.importorskip("libsumo")
    p = run_cli("traffic", "scenarios/case2.toml", "--set", "comm.perfect_handover=false",
                "--samples", "5000", "--json")  # fmt: skip
    assert p.returncode == 0, p.stderr
    d = json.loads(p.stdout)["v2i_delay_s"]
    for k in ("traffic", "constant"):
        assert all(np.isfinite(v) for v in d[k].values()), d
