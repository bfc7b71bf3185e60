"""Sampling the warning delay of every follower (paper Sec. 3), the engine's entry point.

Vehicle 0 is the lead: it detects the danger at time 0 and brakes at once.
Followers are vehicles 1..n.  The scenario's delivery model (``comm.scheme``, one of
the registry :mod:`v2xsafety.comm.models`: NC, V2I, SV2I or a user's) draws *when*
each follower receives the infrastructure warning; :func:`sample_delivery` then applies,
once and for every model, the parts they share:

Penetration, loss and repetition (:mod:`v2xsafety.comm.loss`)
    With ``penetration < 1`` unequipped followers are never warned; with a
    ``loss_model`` each transmission attempt may be lost on the uplink or the follower's
    downlink, and the follower gets the first attempt through (DENM repetition every
    ``repetition_interval_s``), at the model's delay + j * interval, or never.
Assumptions of Sec. 3 as settings
    With ``base_station_in_range = false`` no follower is warned.  With
    ``perfect_handover = false`` each warned follower independently misses the
    broadcast with probability ``handover_miss_prob`` (no retransmission is modelled).
The drivers' reaction along the string (Sec. 3.1)
    Every follower also sees its predecessor's brake status over V2V, so it starts to
    act at ``t_m = min(warned_m, t_{m-1} + RT_m)`` (``t_0 = 0``), and at
    ``t_{m-1} + RT_m`` when unwarned, where t_{m-1} is the time its predecessor started
    braking (warned or not).  A warning that arrives after that (an overloaded LTE
    queue) only switches the add-on on at its reception.  NC is the model that never
    warns: ``t_m = t_{m-1} + RT_m`` (eq. (2.1) of docs/model.md).

Randomness: RT_m uses key(seed, run, m, STREAM_REACTION); the handover key(seed, run,
m, STREAM_HANDOVER); the models their own keys (V2I key(seed, run, 0, STREAM_QUEUE),
SV2I key(seed, run, 0, STREAM_SLICE), TRACE key(seed, run, 0, STREAM_TRACE)); penetration
key(seed, run, m, STREAM_PENETRATION); losses key(seed, run, v, STREAM_LOSS) (v = 0 the
uplink, v = m follower m's downlink).  Every value is a pure function of (seed, run
index, vehicle).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

from v2xsafety.comm.loss import apply_loss, apply_penetration
from v2xsafety.comm.models import DeliveryModel, delivery_model
from v2xsafety.comm.params import CommParams
from v2xsafety.comm.queueing import _scenarios, _seed
from v2xsafety.errors import InputError
from v2xsafety.rng import (
    STREAM_HANDOVER,
    STREAM_REACTION,
    key,
    normal,
    uniform,
)

__all__ = [
    "STREAM_HANDOVER",
    "WarningDelivery",
    "sample_delivery",
    "sample_warning_delays",
    "sample_first_delays",
    "first_delays",
]


_RT_FIXED, _RT_LOGNORMAL = 0, 1


_RT_MAX_DRAWS = 100_000  # the window holds >= 1 % (validated): P(no accept) < 1e-400


@njit(cache=True)
def _reaction_time(seed, scen, vehicle, model, rt, log_sigma, rt_lo, rt_hi):
    """RT of ``vehicle`` [s]: fixed, or lognormal with median rt and log-sd log_sigma,
    truncated to [rt_lo, rt_hi] by redrawing (counters 0, 1, ... of the vehicle's
    reaction stream, so a draw inside the window is the untruncated draw)."""
    if model == _RT_FIXED:
        return rt
    k = key(seed, scen, vehicle, STREAM_REACTION)
    t = rt
    for c in range(_RT_MAX_DRAWS):
        t = rt * np.exp(log_sigma * normal(k, c))
        if rt_lo <= t <= rt_hi:
            return t
    return min(max(t, rt_lo), rt_hi)


@njit(cache=True)
def _fallback(
    seed, scen, rt_model, rt, log_sigma, rt_lo, rt_hi, perfect_ho, p_miss, warned, start
):  # fmt: skip
    """The shared parts, in place: handover misses (``warned`` -> inf) and the start
    ``t_m = min(warned_m, t_{m-1} + RT_m)`` of every follower (``start``) [s]."""
    for i in range(scen.shape[0]):
        sc = scen[i]
        prev = 0.0
        for m in range(1, warned.shape[1] + 1):
            t_w = warned[i, m - 1]
            served = t_w < np.inf
            if served and not perfect_ho:
                served = uniform(key(seed, sc, m, STREAM_HANDOVER), 0) >= p_miss
            # its own reaction to the predecessor's brake status (V2V), warned or not
            t_nc = prev + _reaction_time(seed, sc, m, rt_model, rt, log_sigma, rt_lo, rt_hi)
            if served:
                prev = min(t_w, t_nc)  # a late warning: it has reacted already
            else:
                warned[i, m - 1] = np.inf
                prev = t_nc
            start[i, m - 1] = prev


@dataclass(frozen=True)
class WarningDelivery:
    """Per-follower timing of one batch of scenarios (rows) and followers (columns).

    Attributes
    ----------
    informed_s : numpy.ndarray, shape (n_scenarios, n_followers)
        Time from the lead's detection to the moment follower m starts to act [s]:
        the warning's reception, or the moment it reacts to its predecessor's brake
        status (``t_{m-1} + RT_m``) if that is earlier or no warning comes (NC, no base
        station, missed handover).
    warned_s : numpy.ndarray, shape (n_scenarios, n_followers)
        Reception time of the infrastructure warning [s]; ``inf`` when the
        follower does not receive it.  Only a received warning triggers the
        add-on (theta = 1), from its reception on.
    scheme : str
        The scheme that produced the batch.
    attempts : numpy.ndarray of int64, shape (n_scenarios, n_followers)
        Transmission attempts the received warning took, j + 1 for attempt j (1 = the
        first transmission, > 1 after DENM repetitions over a lossy channel); 0 when the
        follower never received it (NC, no base station, unequipped, every attempt lost,
        missed handover).
    model_s : numpy.ndarray of float64, shape (n_scenarios, n_followers)
        The delivery model's own reception times [s] (``inf`` = never), before
        penetration, loss, repetition and handover: what ``latency`` splits into its
        components.
    """

    informed_s: np.ndarray
    warned_s: np.ndarray
    scheme: str
    attempts: np.ndarray | None = None
    model_s: np.ndarray | None = None

    @property
    def warned(self) -> np.ndarray:
        """Boolean mask of the followers that received the warning."""
        return np.isfinite(self.warned_s)

    @property
    def warning_delay_s(self) -> np.ndarray:
        """The warning's reception where one is received (even after the follower reacted
        to the brake lights), else the follower's reaction [s]; the engine's metric."""
        return np.where(self.warned, self.warned_s, self.informed_s)


def sample_delivery(
    comm: CommParams,
    seed: int,
    scenario_indices,
    n_followers: int,
    arrival_rate_hz: np.ndarray | None = None,
    in_system: np.ndarray | None = None,
    model: DeliveryModel | None = None,
) -> WarningDelivery:
    """Sample the warning's delivery to every follower of every scenario.

    Parameters
    ----------
    comm : CommParams
        The validated ``[comm]`` section.
    seed : int
        Seed of every draw, in [0, 2^63).
    scenario_indices : array_like of int, shape (n_scenarios,)
        Monte Carlo scenario indices; row i depends only on (seed, index i),
        never on the batch size or on the order of the indices.
    n_followers : int
        Followers behind the lead (vehicles 1..n_followers), >= 1.
    arrival_rate_hz : ndarray, shape (n_scenarios,), optional
        Arrival rate lambda of regular traffic met by each scenario's warning [1/s]
        (e.g. from a SUMO cell load, :func:`v2xsafety.traffic.arrival_rates`);
        default ``comm.arrival_rate_hz`` for all. Each must lie in [0, mu).
    in_system : ndarray of int, shape (n_scenarios,), optional
        Packets in the system each scenario's warning joins (the transient queue,
        :func:`v2xsafety.traffic.coupling.queue_draws`); replaces the stationary draw of
        N (V2I with ``comm.queue_model = "stationary"`` only), and then
        ``arrival_rate_hz`` is not used.
    model : DeliveryModel, optional
        The delivery model to ask (registered or not); default the registry's
        ``comm.scheme``.  It is asked once, for every run and follower.

    Returns
    -------
    WarningDelivery
        ``informed_s`` and ``warned_s`` [s], shape (n_scenarios, n_followers).
    """
    if not isinstance(comm, CommParams):
        raise InputError("comm must be a CommParams section")
    if isinstance(n_followers, bool) or not isinstance(n_followers, int | np.integer):
        raise InputError(f"n_followers = {n_followers!r} has the wrong type: expected an integer")
    if n_followers < 1:
        raise InputError(f"n_followers = {n_followers!r} is out of range: allowed [1, inf)")
    sc = _scenarios(scenario_indices)
    s = _seed(seed)
    n, n_f = sc.shape[0], int(n_followers)
    lam, in_system = _checked_load(comm, n, arrival_rate_hz, in_system)
    if model is None:
        model = delivery_model(comm.scheme)
    elif not isinstance(model, DeliveryModel):
        raise InputError(
            f"delivery model {model!r} is not a DeliveryModel (v2xsafety.comm.models.base)"
        )
    if model.has_warning and comm.base_station_in_range:
        model_s = _model_warned(model, comm, s, sc, n_f, lam, in_system)
        warned = model_s
        if comm.penetration < 1.0 or comm.loss_model != "none" or not comm.perfect_handover:
            warned = model_s.copy()  # the shared parts write: never into the model's array
        apply_penetration(comm, s, sc, warned)
        attempts = apply_loss(comm, s, sc, warned)
    else:
        warned = np.full((n, n_f), np.inf)  # no warning: every follower falls back
        model_s = warned
        attempts = np.zeros((n, n_f), dtype=np.int64)
    start = np.empty((n, n_f))
    _fallback(
        s, sc, _RT_LOGNORMAL if comm.reaction_time_model == "lognormal" else _RT_FIXED,
        comm.reaction_time_s, comm.reaction_time_log_sigma, comm.reaction_time_min_s,
        comm.reaction_time_max_s, comm.perfect_handover, comm.handover_miss_prob, warned,
        start,
    )  # fmt: skip
    if not comm.perfect_handover:
        attempts[~np.isfinite(warned)] = 0  # missed in the handover: never received
    return WarningDelivery(start, warned, model.name, attempts, model_s)


def _checked_load(
    comm: CommParams, n: int, arrival_rate_hz, in_system
) -> tuple[np.ndarray, np.ndarray | None]:
    """The load each of ``n`` runs' warnings meets, checked: lambda per run [1/s] (the
    constant ``comm.arrival_rate_hz`` unless given, and not used with ``in_system``) and
    the packets in the system, or None."""
    if in_system is not None:
        in_system = np.ascontiguousarray(in_system, dtype=np.int64)
        if in_system.shape != (n,) or np.any(in_system < 0):
            raise InputError(
                f"in_system has shape {in_system.shape}: one count >= 0 per scenario, ({n},), "
                "needed"
            )
    if arrival_rate_hz is None or in_system is not None:
        return np.full(n, comm.arrival_rate_hz), in_system
    lam = np.ascontiguousarray(arrival_rate_hz, dtype=float)
    if lam.shape != (n,):
        raise InputError(
            f"arrival_rate_hz has shape {lam.shape}: one rate per scenario, ({n},), needed"
        )
    if not np.all((lam >= 0) & (lam < comm.service_rate_hz)):
        raise InputError(
            f"arrival_rate_hz = {lam.max()!r} is out of range: allowed "
            f"[0, comm.service_rate_hz = {comm.service_rate_hz!r}) 1/s (rate stability)"
        )
    return lam, None


def _model_warned(model, comm, seed, runs, n_f, lam, in_system) -> np.ndarray:
    """The model's ``warned_s``, checked: float64, shape (n, n_f), values >= 0 or inf."""
    out = model.draw_warned(comm, seed, runs, n_f, arrival_rate_hz=lam, in_system=in_system)
    # the shared parts overwrite entries: never write into the model's own array
    w = np.array(out, dtype=np.float64, order="C", copy=None)
    if w.shape != (runs.shape[0], n_f):
        raise InputError(
            f"delivery model {model.name!r} (comm.scheme) returned warned_s of shape "
            f"{w.shape}: ({runs.shape[0]}, {n_f}) expected (runs, followers)"
        )
    if not (w >= 0.0).all():
        raise InputError(
            f"delivery model {model.name!r} (comm.scheme) returned a warning time that is "
            "NaN or negative: allowed [0, inf] s (inf = never warned)"
        )
    return w


def sample_warning_delays(
    comm: CommParams, seed: int, scenario_indices, n_followers: int
) -> np.ndarray:
    """Delay from the lead's detection until each follower is informed [s].

    Shorthand for ``sample_delivery(...).informed_s``; see :func:`sample_delivery`.

    Returns
    -------
    numpy.ndarray of float64, shape (len(scenario_indices), n_followers)
        NC: cumulative reaction times, follower m at RT_1 + ... + RT_m.
        V2I / SV2I: the shared broadcast delay for every served follower, or its
        predecessor's time plus its RT when that is earlier; an unserved follower
        falls back to its predecessor's time plus its RT.
    """
    return sample_delivery(comm, seed, scenario_indices, n_followers).informed_s


def first_delays(delivery: WarningDelivery) -> np.ndarray:
    """:attr:`WarningDelivery.warning_delay_s` of each scenario's first follower [s]."""
    return delivery.warning_delay_s[:, 0]


def sample_first_delays(comm: CommParams, seed: int, n_samples: int) -> np.ndarray:
    """``n_samples`` independent delays to the first follower (scenarios 0..n-1) [s]: the
    warning's reception under V2I/SV2I (when served), the reaction time otherwise."""
    return first_delays(sample_delivery(comm, seed, np.arange(int(n_samples)), 1))
