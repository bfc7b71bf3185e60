"""The LTE queue driven through time by the SUMO load: an M(t)/M/1 queue, eq. (8.3).

With ``traffic.queue_dynamics = "quasi_static"`` a warning meets a queue that is
stationary at the arrival rate of its instant (eq. (8.2), docs/model.md section 8).  With
``"transient"`` the number of packets in the system follows the birth-death process of
the time-varying load itself: from an empty queue when the traffic simulation starts,
arrivals at rate lambda(t) (piecewise constant over the SUMO steps), service at rate mu.
Its law p(t) solves the Kolmogorov forward equations dp/dt = p Q(t), computed exactly
(to a truncation below 1e-30 per state) by uniformization,

    p(t + h) = sum_j Poisson(j; Lambda h) p P^j,   P = I + Q / Lambda,   Lambda = lambda + mu,

in sub-steps with Lambda h <= 50.  A warning arriving at a uniformly random instant t_b
is a Poisson-independent arrival and sees the law p(t_b); its number ahead N_b is drawn
from p(t_b) by inverting the survival function with the same uniform the stationary
model uses (so at a constant load both draw the same N), and its FIFO sojourn is the sum
of N_b + 1 Exp(mu) services (memoryless residual service).  Unlike the quasi-static
model this allows lambda(t) >= mu for a while: the queue then grows and the warning
waits the overload out, which is the case the paper makes for a dedicated 5G slice.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit, prange

from v2xsafety.errors import InputError

__all__ = ["TransientQueue", "evolve_law", "transient_queue"]

_SUB_RATE = 50.0  # largest Lambda h of one uniformization sub-step
_TRIM = 1e-30  # trailing probabilities below this are dropped (per state)
MAX_STATES = 2_000_000  # the queue may not outgrow this many packets (memory guard)
#: Largest fluid-limit backlog max_t sum (lambda - mu)^+ h [packets] a trace may build up
#: (checked before any work). 20,000 packets at mu = 100 /s are 200 s of queueing: a
#: warning behind them is minutes later than the brake lights, and the law would take
#: minutes to integrate.
MAX_BACKLOG = 20_000


@njit(cache=True)
def _split(x):
    """(sub-steps, Poisson terms per sub-step) for Lambda h = x: sub-steps of Lambda h <=
    50, each summed to its mean plus 10 standard deviations, plus 10."""
    n_sub = max(1, int(math.ceil(x / _SUB_RATE)))
    xs = x / n_sub
    return n_sub, int(math.ceil(xs + 10.0 * math.sqrt(xs) + 10.0))


@njit(cache=True)
def _evolve(p, hi, lam, mu, h, n_sub, n_terms, v, w_new, acc):
    """Advance the law p[0..hi] by time h at constant (lam, mu); returns the new hi.

    p, v, w_new, acc: work arrays of length >= hi + n_sub * (n_terms + 1) + 2.
    """
    big = lam + mu
    if big <= 0.0 or h <= 0.0:
        return hi
    hs = h / n_sub
    x = big * hs
    a = lam / big
    s = mu / big
    for _ in range(n_sub):
        top = hi
        for n in range(top + 1):
            v[n] = p[n]
        w = math.exp(-x)
        for n in range(top + 1):
            acc[n] = w * v[n]
        for j in range(1, n_terms + 1):
            # w_new = v P on 0..top+1 (birth a, death s, the rest stays)
            w_new[0] = v[0] * (1.0 - a) + (v[1] * s if top >= 1 else 0.0)
            for n in range(1, top + 2):
                left = v[n - 1] * a
                stay = v[n] * (1.0 - a - s) if n <= top else 0.0
                right = v[n + 1] * s if n + 1 <= top else 0.0
                w_new[n] = left + stay + right
            top += 1
            w *= x / j
            for n in range(top + 1):
                v[n] = w_new[n]
                if n < top:
                    acc[n] += w * v[n]
                else:
                    acc[n] = w * v[n]
        hi = top
        while hi > 0 and acc[hi] < _TRIM:
            hi -= 1
        for n in range(hi + 1):
            p[n] = acc[n]
        for n in range(hi + 1, top + 1):
            p[n] = 0.0
    return hi


@njit(cache=True)
def _survival_inverse(p, hi, u):
    """max{n : P(N >= n) >= u} (the inversion the stationary model uses)."""
    tail = 0.0
    for n in range(hi, -1, -1):
        tail += p[n]
        if tail >= u:
            return n
    return 0


@njit(cache=True, parallel=True)
def _sample_step(p, hi, lam, mu, h, fracs, us, cap, out):
    """N at instants k h + f h of one step (the law at the step's start given), each
    advanced on its own from the start, so that a run's N never depends on the batch."""
    for b in prange(fracs.shape[0]):
        q = np.zeros(cap)
        v = np.zeros(cap)
        w_new = np.zeros(cap)
        acc = np.zeros(cap)
        for n in range(hi + 1):
            q[n] = p[n]
        top = hi
        dt = fracs[b] * h
        if dt > 0.0:
            n_sub, n_terms = _split((lam + mu) * dt)
            top = _evolve(q, hi, lam, mu, dt, n_sub, n_terms, v, w_new, acc)
        out[b] = _survival_inverse(q, top, us[b])


class _Law:
    """Law of the number in system, with work arrays grown on demand."""

    def __init__(self) -> None:
        self.p = np.zeros(64)
        self.p[0] = 1.0  # the traffic simulation starts with an empty queue
        self.hi = 0
        self._work = [np.zeros(64) for _ in range(3)]

    def _room(self, need: int) -> None:
        if need > MAX_STATES:
            raise InputError(
                f"the LTE queue grows beyond {MAX_STATES} packets: lambda(t) stays above "
                "comm.service_rate_hz for too long (lower traffic.packet_rate_hz, "
                "flow_veh_per_h or duration_s, or raise comm.service_rate_hz)"
            )
        if need > self.p.size:
            size = max(need, 2 * self.p.size)
            grown = np.zeros(size)
            grown[: self.p.size] = self.p
            self.p = grown
            self._work = [np.zeros(size) for _ in range(3)]

    def room_for(self, lam: float, mu: float, h: float) -> tuple[int, int, int]:
        """Grow the arrays for an advance by h; returns (length it needs, sub-steps,
        Poisson terms per sub-step)."""
        n_sub, n_terms = _split((lam + mu) * h)
        need = self.hi + n_sub * (n_terms + 1) + 2
        self._room(need)
        return need, n_sub, n_terms

    def advance(self, lam: float, mu: float, h: float) -> None:
        """Advance the law by h at constant (lam, mu), in place."""
        _, n_sub, n_terms = self.room_for(lam, mu, h)
        v, w_new, acc = self._work
        self.hi = _evolve(self.p, self.hi, lam, mu, h, n_sub, n_terms, v, w_new, acc)


def evolve_law(p0: np.ndarray, lam: float, mu: float, h: float) -> np.ndarray:
    """Law of the M/M/1 number in system after time h from the law p0 (eq. 8.3).

    Parameters
    ----------
    p0 : ndarray
        Initial law over 0, 1, 2, ... packets (sums to 1).
    lam, mu : float
        Arrival and service rates [1/s] (lam may exceed mu).
    h : float
        Elapsed time [s].

    Returns
    -------
    ndarray
        The law at time h, trimmed after its last state above 1e-30.
    """
    law = _Law()
    p0 = np.asarray(p0, dtype=float)
    law._room(p0.size + 1)
    law.p[:] = 0.0
    law.p[: p0.size] = p0
    law.hi = int(np.flatnonzero(p0)[-1]) if np.any(p0) else 0
    law.advance(float(lam), float(mu), float(h))
    return law.p[: law.hi + 1].copy()


@dataclass(frozen=True)
class TransientQueue:
    """The M(t)/M/1 queue along a load trace.

    Attributes
    ----------
    mean_in_system : ndarray, shape (K,)
        E[N(t_k)] at the start of every step k [packets].
    p_empty : ndarray, shape (K,)
        P(N(t_k) = 0).
    in_system : ndarray of int, shape (B,) or None
        The number in system each sampled instant met (when instants were given).
    """

    mean_in_system: np.ndarray
    p_empty: np.ndarray
    in_system: np.ndarray | None


def transient_queue(
    lam: np.ndarray,
    mu: float,
    step_s: float,
    *,
    at_steps: np.ndarray | None = None,
    at_fracs: np.ndarray | None = None,
    uniforms: np.ndarray | None = None,
) -> TransientQueue:
    """Run the law of eq. (8.3) through a piecewise-constant load; sample given instants.

    Parameters
    ----------
    lam : ndarray, shape (K,)
        Arrival rate of step k, held over [k h, (k + 1) h) [1/s].
    mu : float
        Service rate [1/s].
    step_s : float
        Step length h [s].
    at_steps, at_fracs : ndarray, shape (B,), optional
        Instants to sample: step index and fraction of the step in [0, 1).
    uniforms : ndarray, shape (B,), optional
        One uniform in (0, 1) per instant; N is drawn by survival inversion.

    Returns
    -------
    TransientQueue

    Raises
    ------
    InputError
        When the load's fluid backlog exceeds ``MAX_BACKLOG`` packets.
    """
    lam = np.asarray(lam, dtype=float)
    k_steps = lam.shape[0]
    _check_backlog(lam, mu, step_s)
    law = _Law()
    mean = np.empty(k_steps)
    p_empty = np.empty(k_steps)
    n_out = None
    order = np.empty(0, dtype=np.int64)
    if at_steps is not None:
        at_steps, at_fracs, uniforms = _instants(at_steps, at_fracs, uniforms, k_steps)
        n_out = np.zeros(at_steps.shape[0], dtype=np.int64)
        order = np.argsort(at_steps, kind="stable")
    pos = 0
    for k in range(k_steps):
        p = law.p[: law.hi + 1]
        mean[k] = float(np.dot(np.arange(law.hi + 1), p))
        p_empty[k] = float(p[0])
        if pos < order.size and at_steps[order[pos]] == k:
            end = pos
            while end < order.size and at_steps[order[end]] == k:
                end += 1
            sel = order[pos:end]
            cap = law.room_for(lam[k], mu, step_s)[0]  # an instant is at most a step in
            got = np.empty(sel.size, dtype=np.int64)
            _sample_step(
                law.p, law.hi, lam[k], mu, step_s, np.ascontiguousarray(at_fracs[sel]),
                np.ascontiguousarray(uniforms[sel]), cap, got,
            )  # fmt: skip
            n_out[sel] = got
            pos = end
        law.advance(lam[k], mu, step_s)
    return TransientQueue(mean_in_system=mean, p_empty=p_empty, in_system=n_out)


def _check_backlog(lam: np.ndarray, mu: float, step_s: float) -> None:
    """InputError when the load's fluid backlog exceeds :data:`MAX_BACKLOG` packets."""
    backlog, worst, k_worst = 0.0, 0.0, 0
    for k in range(lam.shape[0]):  # the fluid limit of the queue, an upper bound of E[N] - O(1)
        backlog = max(0.0, backlog + (lam[k] - mu) * step_s)
        if backlog > worst:
            worst, k_worst = backlog, k
    if worst > MAX_BACKLOG:
        raise InputError(
            f"the LTE queue would build a backlog of about {worst:.0f} packets (a warning "
            f"waiting about {worst / mu:.0f} s) by t = {(k_worst + 1) * step_s:g} s: allowed "
            f"at most {MAX_BACKLOG} (lower traffic.packet_rate_hz or flow_veh_per_h, or raise "
            "comm.service_rate_hz)"
        )


def _instants(at_steps, at_fracs, uniforms, k_steps: int):
    """The instants to sample as arrays (step, fraction, uniform), checked: one entry per
    instant each, every step in [0, k_steps)."""
    at_steps = np.asarray(at_steps, dtype=np.int64)
    at_fracs = np.asarray(at_fracs, dtype=float)
    uniforms = np.asarray(uniforms, dtype=float)
    if not (at_fracs.shape == uniforms.shape == at_steps.shape):
        raise InputError("at_steps, at_fracs and uniforms need one entry per instant each")
    if at_steps.size and not (0 <= at_steps.min() and at_steps.max() < k_steps):
        raise InputError(f"at_steps out of range: allowed [0, {k_steps})")
    return at_steps, at_fracs, uniforms
