"""Per-run load of the LTE queue from the traffic section (eqs. (8.1)-(8.3)).

Each function receives the sections it reads, ``[traffic]`` and ``[comm]`` (the service
rate mu, and the constant load without traffic), the seed and the run indices; the
caller (the scenario layer or above) unpacks the scenario.  The form before issue 22,
``f(scenario, run_ids)``, still works and warns (DeprecatedInterfaceWarning, shown by default).
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from v2xsafety.control.params import DeprecatedInterfaceWarning
from v2xsafety.errors import InputError
from v2xsafety.rng import STREAM_QUEUE, STREAM_TRAFFIC, uniforms

if TYPE_CHECKING:
    from v2xsafety.comm.params import CommParams
    from v2xsafety.traffic.params import TrafficParams
    from v2xsafety.traffic.transient import TransientQueue

__all__ = [
    "QueueDraws",
    "arrival_rates",
    "queue_draws",
    "trace_arrival_rates",
]


def _unpack(name: str, traffic: Any, comm: Any, seed: Any, run_ids: Any = None) -> tuple:
    """The new form's (traffic, comm, seed, run_ids); the old form ``(scenario[, run_ids])``
    (a Scenario first: its run indices came second) is unpacked here, with a
    DeprecationWarning."""
    if hasattr(traffic, "traffic") and hasattr(traffic, "comm"):
        warnings.warn(
            f"{name}(scenario, ...) is deprecated (issue 22): pass the sections, "
            f"{name}(scenario.traffic, scenario.comm, scenario.sim.seed"
            f"{'' if name == 'trace_arrival_rates' else ', run_ids'})",
            DeprecatedInterfaceWarning,
            stacklevel=3,
        )
        return traffic.traffic, traffic.comm, traffic.sim.seed, comm
    if comm is None or seed is None:
        raise TypeError(f"{name}() needs the [traffic] and [comm] sections and the seed")
    return traffic, comm, seed, run_ids


def trace_arrival_rates(
    traffic: TrafficParams, comm: CommParams | None = None, seed: int | None = None
) -> np.ndarray:
    """The steady part (after the warm-up) of the SUMO arrival rate lambda(t) [1/s].

    Parameters
    ----------
    traffic : TrafficParams
        The ``[traffic]`` section; it is simulated whatever ``source`` is.
    comm : CommParams
        The ``[comm]`` section (``service_rate_hz``, mu).
    seed : int
        ``sim.seed`` (the SUMO run's seed).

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
    tp, comm, seed, _ = _unpack("trace_arrival_rates", traffic, comm, seed)
    return _trace_rates(tp, comm, seed)


def _trace_rates(tp: TrafficParams, comm: CommParams, seed: int) -> np.ndarray:
    from v2xsafety.traffic.sumo import cell_load

    load = cell_load(tp, seed)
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


def arrival_rates(
    traffic: TrafficParams,
    comm: CommParams | None = None,
    seed: int | None = None,
    run_ids: np.ndarray | None = None,
) -> np.ndarray:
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
    traffic : TrafficParams
        The ``[traffic]`` section.
    comm : CommParams
        The ``[comm]`` section (``arrival_rate_hz``, ``service_rate_hz``).
    seed : int
        ``sim.seed``.
    run_ids : ndarray of int, shape (B,)
        Monte Carlo run indices; run b's rate depends only on (seed, b).

    Returns
    -------
    ndarray, shape (B,)
        lambda_b [1/s].
    """
    tp, comm, seed, run_ids = _unpack("arrival_rates", traffic, comm, seed, run_ids)
    return _rates(tp, comm, seed, np.asarray(run_ids, dtype=np.int64))


def _rates(tp: TrafficParams, comm: CommParams, seed: int, run_ids: np.ndarray) -> np.ndarray:
    if tp.source == "constant":
        return np.full(run_ids.shape[0], comm.arrival_rate_hz)
    lam = _trace_rates(tp, comm, seed)
    idx, _ = _instants(seed, run_ids, lam.size)
    return lam[idx]


def _instants(seed: int, run_ids: np.ndarray, k_steady: int) -> tuple[np.ndarray, np.ndarray]:
    """Each run's instant U_b K of the K steady steps: (step after the warm-up, fraction of
    the step in [0, 1)), U_b from key(seed, b, 0, STREAM_TRAFFIC)."""
    pos = uniforms(seed, run_ids, 0, STREAM_TRAFFIC) * k_steady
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


def queue_draws(
    traffic: TrafficParams,
    comm: CommParams | None = None,
    seed: int | None = None,
    run_ids: np.ndarray | None = None,
) -> QueueDraws:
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
    traffic : TrafficParams
        The ``[traffic]`` section.
    comm : CommParams
        The ``[comm]`` section (mu, and the constant load without traffic).
    seed : int
        ``sim.seed``.
    run_ids : ndarray of int, shape (B,)
        Monte Carlo run indices.

    Returns
    -------
    QueueDraws
    """
    tp, comm, seed, run_ids = _unpack("queue_draws", traffic, comm, seed, run_ids)
    run_ids = np.asarray(run_ids, dtype=np.int64)
    if tp.source == "constant" or tp.queue_dynamics == "quasi_static":
        return QueueDraws(_rates(tp, comm, seed, run_ids), None)
    from v2xsafety.comm.queueing import SENDER
    from v2xsafety.traffic.sumo import cell_load
    from v2xsafety.traffic.transient import transient_queue

    load = cell_load(tp, seed)
    lam_all = load.arrival_rate_hz
    k_steady = lam_all.size - load.warmup_steps
    if k_steady <= 0:
        raise InputError("traffic.warmup_s leaves no traffic steps: lower it or raise duration_s")
    idx, fracs = _instants(seed, run_ids, k_steady)
    steps = load.warmup_steps + idx
    uq = uniforms(seed, run_ids, SENDER, STREAM_QUEUE)
    tq = transient_queue(
        lam_all, comm.service_rate_hz, tp.step_s, at_steps=steps, at_fracs=fracs,
        uniforms=uq,
    )  # fmt: skip
    return QueueDraws(lam_all[steps], tq.in_system, tq)
