"""Per-run load of the LTE queue from the traffic section (eqs. (8.1)-(8.3))."""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from v2xsafety.errors import InputError
from v2xsafety.rng import STREAM_QUEUE, STREAM_TRAFFIC, uniforms

if TYPE_CHECKING:
    from v2xsafety.traffic.transient import TransientQueue

__all__ = [
    "QueueDraws",
    "arrival_rates",
    "queue_draws",
    "trace_arrival_rates",
]


def trace_arrival_rates(scenario) -> np.ndarray:
    """The steady part (after the warm-up) of the SUMO arrival rate lambda(t) [1/s].

    Parameters
    ----------
    scenario : Scenario
        Any scenario; its ``[traffic]`` section is simulated whatever ``source`` is.

    Returns
    -------
    ndarray, shape (K,)
        lambda at every SUMO step after ``traffic.warmup_s``; unless
        ``traffic.queue_dynamics`` is ``"transient"`` (which models overloads), every
        value must be below ``comm.service_rate_hz`` (rate stability).

    Raises
    ------
    InputError
        When lambda reaches mu anywhere, naming the traffic fields that set it.
    """
    from v2xsafety.traffic.sumo import cell_load

    tp, comm = scenario.traffic, scenario.comm
    load = cell_load(tp, scenario.sim.seed)
    lam = load.arrival_rate_hz[load.steady]
    if lam.size == 0:
        raise InputError("traffic.warmup_s leaves no traffic steps: lower it or raise duration_s")
    worst = float(lam.max())
    if tp.queue_dynamics != "transient" and not worst < comm.service_rate_hz:
        k = int(np.argmax(lam)) + load.warmup_steps
        raise InputError(
            f"traffic.background_rate_hz + packet_rate_hz * n(t) = {tp.background_rate_hz!r} + "
            f"{tp.packet_rate_hz!r} * {int(load.vehicles_in_range[k])} reaches lambda = "
            f"{worst:g} 1/s at t = {load.time_s[k]:g} s: allowed lambda < "
            f"comm.service_rate_hz = {comm.service_rate_hz!r} 1/s at every instant "
            "(rate stability; traffic.queue_dynamics = transient models overloads)"
        )
    return lam


def arrival_rates(scenario, run_ids: np.ndarray) -> np.ndarray:
    """Arrival rate lambda of regular traffic met by each run's warning [1/s].

    ``traffic.source = "constant"``: ``comm.arrival_rate_hz`` for every run.
    ``"sumo"``: run b meets the cell load of the SUMO step
    ``warmup + floor(U_b K)`` (K steps after the warm-up, U_b uniform from
    key(seed, run, 0, STREAM_TRAFFIC)), i.e. a danger at a uniformly random
    instant of the steady traffic. The queue is taken as stationary at that load
    (the load changes over seconds, the queue relaxes in about
    1 / (mu (1 - sqrt(rho))^2), below a second at rho <= 0.8), so the warning's
    sojourn is Exp(mu - lambda_b); every lambda of the trace must stay below mu.

    Parameters
    ----------
    scenario : Scenario
        The validated scenario (``traffic``, ``comm``, ``sim.seed``).
    run_ids : ndarray of int, shape (B,)
        Monte Carlo run indices; run b's rate depends only on (seed, b).

    Returns
    -------
    ndarray, shape (B,)
        lambda_b [1/s].
    """
    run_ids = np.asarray(run_ids, dtype=np.int64)
    if scenario.traffic.source == "constant":
        return np.full(run_ids.shape[0], scenario.comm.arrival_rate_hz)
    lam = trace_arrival_rates(scenario)
    idx, _ = _instants(scenario, run_ids, lam.size)
    return lam[idx]


def _instants(scenario, run_ids: np.ndarray, k_steady: int) -> tuple[np.ndarray, np.ndarray]:
    """Each run's instant U_b K of the K steady steps: (step after the warm-up, fraction of
    the step in [0, 1)), U_b from key(seed, b, 0, STREAM_TRAFFIC)."""
    pos = uniforms(scenario.sim.seed, run_ids, 0, STREAM_TRAFFIC) * k_steady
    idx = np.minimum(pos.astype(np.int64), k_steady - 1)
    return idx, np.clip(pos - idx, 0.0, 1.0 - 1e-12)


@dataclass(frozen=True)
class QueueDraws:
    """What each run's warning meets at the LTE queue.

    Attributes
    ----------
    arrival_rate_hz : ndarray, shape (B,)
        lambda of the run's instant [1/s].
    in_system : ndarray of int, shape (B,) or None
        Packets in the system the warning joins, from the transient law (eq. 8.3);
        None when the queue is taken as stationary at ``arrival_rate_hz`` (eq. 8.2).
    law : TransientQueue or None
        The transient law along the whole trace (mean in system per step), or None.
    """

    arrival_rate_hz: np.ndarray
    in_system: np.ndarray | None
    law: TransientQueue | None = None


def queue_draws(scenario, run_ids: np.ndarray) -> QueueDraws:
    """The load and, for ``traffic.queue_dynamics = "transient"``, the queue state each
    run's warning meets.

    The instant of run b is the same in both dynamics: ``t_b = warmup + U_b K h`` (U_b of
    STREAM_TRAFFIC), in step ``warmup + floor(U_b K)``. Transient: the M(t)/M/1 law is
    run from an empty queue at t = 0 through the whole trace (warm-up included,
    :mod:`v2xsafety.traffic.transient`), and N_b is drawn from the law at t_b with the
    uniform the stationary queue draws N with (counter 0 of key(seed, b, 0,
    STREAM_QUEUE)), so at a constant load both give the same N.

    Parameters
    ----------
    scenario : Scenario
        The validated scenario.
    run_ids : ndarray of int, shape (B,)
        Monte Carlo run indices.

    Returns
    -------
    QueueDraws
    """
    run_ids = np.asarray(run_ids, dtype=np.int64)
    tp = scenario.traffic
    if tp.source == "constant" or tp.queue_dynamics == "quasi_static":
        return QueueDraws(arrival_rates(scenario, run_ids), None)
    from v2xsafety.comm.queueing import SENDER
    from v2xsafety.traffic.sumo import cell_load
    from v2xsafety.traffic.transient import transient_queue

    load = cell_load(tp, scenario.sim.seed)
    lam_all = load.arrival_rate_hz
    k_steady = lam_all.size - load.warmup_steps
    if k_steady <= 0:
        raise InputError("traffic.warmup_s leaves no traffic steps: lower it or raise duration_s")
    idx, fracs = _instants(scenario, run_ids, k_steady)
    steps = load.warmup_steps + idx
    uq = uniforms(scenario.sim.seed, run_ids, SENDER, STREAM_QUEUE)
    tq = transient_queue(
        lam_all, scenario.comm.service_rate_hz, tp.step_s, at_steps=steps, at_fracs=fracs,
        uniforms=uq,
    )  # fmt: skip
    return QueueDraws(lam_all[steps], tq.in_system, tq)
