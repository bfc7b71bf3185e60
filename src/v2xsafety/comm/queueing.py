"""The LTE base station's FIFO queue (paper Sec. 3.2): two samplers and their closed forms.

The warning is one *tagged* packet that arrives to a queue shared with regular
traffic and is served in FIFO order.  Its queueing delay tau_q is its sojourn
time: the wait behind the packets already there plus its own service.

(a) Stationary M/M/1 (``queue_model = "stationary"``).  Poisson regular traffic
    of rate lambda, exponential service of rate mu, rho = lambda / mu < 1.  By
    PASTA the warning sees the stationary number in system N, with
    P(N = n) = (1 - rho) rho^n; its sojourn is the sum of N + 1 independent
    Exp(mu) service times (memorylessness makes the residual service of the
    packet in service Exp(mu) too).  The closed form is tau_q ~ Exp(mu - lambda),
    P(W_q = 0) = 1 - rho and P(W_q > t) = rho exp(-(mu - lambda) t).

(b) Time-slotted queue, eq. (queueing) of the paper,
    ``l_{k+1} = a_k + max(l_k - d_k, 0)``, ``l_0 = 0``, with slot length Delta,
    a_k ~ Bernoulli(a), a = lambda Delta (at most one regular arrival per slot),
    and d_k ~ Bernoulli(s), s = mu Delta <= 1 (the slot can carry one packet).
    Convention (departures first, then arrivals): l_k is the queue length at the
    start of slot k; the packet at the head leaves at the end of slot k with
    probability s; the slot's arrivals join after that departure and cannot
    leave in the same slot.  The warning is generated at the start of slot k_0;
    it joins behind the ``max(l_{k_0} - d_{k_0}, 0)`` packets left after the
    departure of slot k_0, and ahead of the regular packet of slot k_0, if any.
    From slot k_0 + 1 on, the head of the queue leaves with probability s per
    slot; tau_q = D Delta with D the number of slots from k_0 (exclusive) to the
    warning's departure (inclusive), D >= 1.

    Closed form of this convention (derived in docs/model.md, eq. (2.6)-(2.8)):
    the stationary law of l_k is pi_0 = 1 - a/s, pi_l = (a/s) (1 - eta) eta^(l-1)
    for l >= 1, with eta = a(1 - s) / (s(1 - a)); the number ahead of the
    warning is Geometric: P(N = n) = (1 - eta) eta^n; and D ~ Geometric(sigma)
    on {1, 2, ...} with sigma = (s - a) / (1 - a).  As Delta -> 0, D Delta ->
    Exp(mu - lambda), the law of (a).

Each sample uses only the counter-based draws of key(seed, scenario, 0,
STREAM_QUEUE), so sample n depends only on (seed, scenario index n).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

from v2xsafety.errors import InputError
from v2xsafety.rng import STREAM_QUEUE, exponential, key, uniform

__all__ = [
    "QueueSample",
    "sample_mm1",
    "sample_slotted",
    "mm1_sojourn_cdf",
    "slotted_constants",
    "slotted_stationary_pmf",
]

SENDER = 0  # the lead vehicle sends the warning: the queue draws are keyed by it


# --------------------------------------------------------------------------- kernels
@njit(cache=True)
def _mm1_tagged(k, lam, mu):
    """(N, W_q, sojourn) of a warning arriving to a stationary M/M/1 queue.

    Draw counter 0 gives N by inversion, N = floor(log U / log rho) so that
    P(N >= n) = rho^n; counters 1..N+1 give the N + 1 Exp(mu) service times.
    """
    n = 0
    if lam > 0.0:
        u = uniform(k, 0)
        n = int(np.floor(np.log(u) / np.log(lam / mu)))
    wait = 0.0
    for j in range(n):
        wait += exponential(k, j + 1, mu)
    return n, wait, wait + exponential(k, n + 1, mu)


@njit(cache=True)
def _slotted_tagged(k, a, s, warmup):
    """(N, wait slots, sojourn slots D) of the warning in the slotted queue (see module doc)."""
    c = 0
    if warmup == 0:
        # l_{k0} from the stationary law: P(l = 0) = 1 - a/s, then 1 + Geometric(1 - eta).
        u = uniform(k, c)
        c += 1
        p0 = 1.0 - a / s
        ell = 0
        if u > p0:
            eta = a * (1.0 - s) / (s * (1.0 - a))
            v = (u - p0) / (1.0 - p0)
            ell = 1 if eta <= 0.0 else 1 + int(np.floor(np.log(v) / np.log(eta)))
    else:
        # eq. (queueing) from l_0 = 0: departure of slot j, then arrival of slot j.
        ell = 0
        for _ in range(warmup):
            d = 1 if uniform(k, c) < s else 0
            ar = 1 if uniform(k, c + 1) < a else 0
            c += 2
            ell = ar + max(ell - d, 0)
    # slot k0: the departure happens first, then the warning joins.
    d = 1 if uniform(k, c) < s else 0
    c += 1
    n = max(ell - d, 0)
    slots = 0
    wait = 0
    left = n + 1
    while left > 0:
        slots += 1
        if uniform(k, c) < s:
            left -= 1
            if left == 1:
                wait = slots
        c += 1
    return n, wait, slots


@njit(cache=True)
def _mm1_batch(seed, scen, lam, mu, n_out, w_out, t_out):
    for i in range(scen.shape[0]):
        k = key(seed, scen[i], SENDER, STREAM_QUEUE)
        n, w, t = _mm1_tagged(k, lam, mu)
        n_out[i] = n
        w_out[i] = w
        t_out[i] = t


@njit(cache=True)
def _slotted_batch(seed, scen, a, s, warmup, slot, n_out, w_out, t_out):
    for i in range(scen.shape[0]):
        k = key(seed, scen[i], SENDER, STREAM_QUEUE)
        n, w, t = _slotted_tagged(k, a, s, warmup)
        n_out[i] = n
        w_out[i] = w * slot
        t_out[i] = t * slot


# --------------------------------------------------------------------------- shells
@dataclass(frozen=True)
class QueueSample:
    """Independent draws of the warning's passage through the queue, one per scenario.

    Attributes
    ----------
    n_ahead : numpy.ndarray of int64
        Packets ahead of the warning when it joins (N).
    wait_s : numpy.ndarray of float64
        Waiting time W_q before its own service starts [s] (0 iff N = 0).
    sojourn_s : numpy.ndarray of float64
        Queueing delay tau_q = waiting plus own service [s].
    """

    n_ahead: np.ndarray
    wait_s: np.ndarray
    sojourn_s: np.ndarray


def _check_rates(lam: float, mu: float) -> None:
    if not (np.isfinite(mu) and mu > 0.0):
        raise InputError(f"service_rate_hz = {mu!r} is out of range: allowed (0, inf) 1/s")
    if not (np.isfinite(lam) and 0.0 <= lam < mu):
        raise InputError(
            f"arrival_rate_hz = {lam!r} makes the queue unstable: "
            f"allowed [0, service_rate_hz = {mu!r}) 1/s (rate stability)"
        )


def _scenarios(scenario_indices) -> np.ndarray:
    sc = np.asarray(scenario_indices)
    if sc.ndim != 1 or not (np.issubdtype(sc.dtype, np.integer) or sc.size == 0):
        raise InputError("scenario_indices must be a 1-D array of integers")
    if sc.size and sc.min() < 0:
        raise InputError("scenario_indices must be >= 0")
    return np.ascontiguousarray(sc, dtype=np.int64)


def _seed(seed: int) -> np.uint64:
    if (
        isinstance(seed, bool)
        or not isinstance(seed, int | np.integer)
        or not (0 <= int(seed) < 2**63)
    ):
        raise InputError(f"seed = {seed!r} is out of range: allowed an integer in [0, 2^63)")
    return np.uint64(int(seed))


def sample_mm1(
    arrival_rate_hz: float, service_rate_hz: float, seed: int, scenario_indices
) -> QueueSample:
    """Warning through a stationary M/M/1 FIFO queue, by the PASTA construction.

    Parameters
    ----------
    arrival_rate_hz : float
        Poisson rate lambda of regular traffic [1/s], 0 <= lambda < mu.
    service_rate_hz : float
        Exponential service rate mu [1/s].
    seed : int
        Seed of every draw, in [0, 2^63).
    scenario_indices : array_like of int
        One independent sample per index; sample i depends only on (seed, index i).

    Returns
    -------
    QueueSample
        N ~ Geometric(1 - rho), W_q and the sojourn tau_q ~ Exp(mu - lambda) [s].
    """
    _check_rates(float(arrival_rate_hz), float(service_rate_hz))
    sc = _scenarios(scenario_indices)
    n = np.empty(sc.shape[0], dtype=np.int64)
    w = np.empty(sc.shape[0])
    t = np.empty(sc.shape[0])
    _mm1_batch(_seed(seed), sc, float(arrival_rate_hz), float(service_rate_hz), n, w, t)
    return QueueSample(n, w, t)


def sample_slotted(
    arrival_rate_hz: float,
    service_rate_hz: float,
    slot_s: float,
    seed: int,
    scenario_indices,
    warmup: int = 0,
) -> QueueSample:
    """Warning through the time-slotted FIFO queue of eq. (queueing).

    Parameters
    ----------
    arrival_rate_hz, service_rate_hz : float
        lambda and mu [1/s]; per slot a = lambda slot_s, s = mu slot_s.
    slot_s : float
        Slot length Delta [s], with mu Delta <= 1.
    seed : int
        Seed of every draw.
    scenario_indices : array_like of int
        One independent sample per index.
    warmup : int, optional
        0 (default): the queue length at the warning's slot is drawn from the
        stationary law (exact).  n > 0: eq. (queueing) is run from l_0 = 0 for
        n slots before the warning arrives.

    Returns
    -------
    QueueSample
        N, W_q and tau_q = D slot_s [s]; whole multiples of ``slot_s``.
    """
    lam, mu, slot = float(arrival_rate_hz), float(service_rate_hz), float(slot_s)
    _check_rates(lam, mu)
    if not (np.isfinite(slot) and slot > 0.0 and mu * slot <= 1.0):
        raise InputError(
            f"slot_s = {slot_s!r} is out of range: allowed (0, 1/service_rate_hz = "
            f"{1.0 / mu!r}] s (at most one service per slot)"
        )
    if isinstance(warmup, bool) or not isinstance(warmup, int | np.integer) or warmup < 0:
        raise InputError(f"slot_warmup = {warmup!r} is out of range: allowed an integer >= 0")
    sc = _scenarios(scenario_indices)
    n = np.empty(sc.shape[0], dtype=np.int64)
    w = np.empty(sc.shape[0])
    t = np.empty(sc.shape[0])
    _slotted_batch(_seed(seed), sc, lam * slot, mu * slot, np.int64(warmup), slot, n, w, t)
    return QueueSample(n, w, t)


# --------------------------------------------------------------------------- closed forms
def mm1_sojourn_cdf(t, arrival_rate_hz: float, service_rate_hz: float):
    """CDF of the stationary M/M/1 sojourn time, 1 - exp(-(mu - lambda) t) (t in s)."""
    t = np.asarray(t, dtype=float)
    return np.where(t > 0, -np.expm1(-(service_rate_hz - arrival_rate_hz) * t), 0.0)


def slotted_constants(arrival_rate_hz: float, service_rate_hz: float, slot_s: float):
    """``(a, s, eta, sigma)`` of the slotted queue (dimensionless per-slot probabilities).

    a = lambda Delta, s = mu Delta, eta = a(1 - s) / (s(1 - a)) (ratio of the
    geometric law of the packets ahead), sigma = (s - a) / (1 - a) (the
    per-slot departure probability of the geometric sojourn D).
    """
    a = arrival_rate_hz * slot_s
    s = service_rate_hz * slot_s
    eta = a * (1.0 - s) / (s * (1.0 - a))
    sigma = (s - a) / (1.0 - a)
    return a, s, eta, sigma


def slotted_stationary_pmf(ell, arrival_rate_hz: float, service_rate_hz: float, slot_s: float):
    """Stationary P(l_k = ell) of eq. (queueing) under the convention above."""
    a, s, eta, _ = slotted_constants(arrival_rate_hz, service_rate_hz, slot_s)
    ell = np.asarray(ell)
    p0 = 1.0 - a / s
    return np.where(ell == 0, p0, (a / s) * (1.0 - eta) * eta ** np.maximum(ell - 1, 0))
