"""V2I (paper Sec. 3.2): the warning over LTE, through the base station's FIFO queue.

``tau_ul + tau_q + tau_dl`` with tau_q the FIFO sojourn of
:mod:`v2xsafety.comm.queueing` (key(seed, run, SENDER, STREAM_QUEUE)): the stationary
M/M/1 sojourn, the time-slotted queue of eq. (queueing) (``comm.queue_model =
"slotted"``), or, given the packets ``in_system`` the warning joins (the transient
queue, docs/model.md (8.3)), the sum of ``in_system + 1`` Exp(mu) services on counters
1.. of the queue key.  The lead sends one unicast uplink, the warning passes the queue
once and the base station broadcasts it once: every follower receives it at the same
instant (tau_ul and tau_dl are constants, as in Sec. 4 of the paper).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from v2xsafety.comm.models.base import DelayComponent, DeliveryModel, radio_legs
from v2xsafety.comm.queueing import SENDER, _mm1_tagged, _slotted_tagged
from v2xsafety.errors import InputError
from v2xsafety.rng import STREAM_QUEUE, exponential, key

__all__ = ["V2I", "QueueDelivery"]

_Q_STATIONARY, _Q_SLOTTED = 0, 1


@njit(cache=True)
def _queue_delay(seed, run, legs, qmodel, lam, n_ahead, mu, slot, warmup):
    """Detection-to-reception delay through the LTE base station [s].

    n_ahead >= 0: the packets in the system the warning joins are given (the transient
    queue); its sojourn is then the sum of n_ahead + 1 Exp(mu) services on counters 1..
    of the queue key, as in the stationary draw.
    """
    k = key(seed, run, SENDER, STREAM_QUEUE)
    if n_ahead >= 0:
        tq = 0.0
        for j in range(n_ahead + 1):
            tq += exponential(k, j + 1, mu)
    elif qmodel == _Q_STATIONARY:
        _, _, tq = _mm1_tagged(k, lam, mu)
    else:
        _, _, d = _slotted_tagged(k, lam * slot, mu * slot, warmup)
        tq = d * slot
    return legs + tq


@njit(cache=True)
def _queue_warned(seed, runs, legs, qmodel, lam, n_ahead, mu, slot, warmup, out):
    for i in range(runs.shape[0]):
        t = _queue_delay(seed, runs[i], legs, qmodel, lam[i], n_ahead[i], mu, slot, warmup)
        for m in range(out.shape[1]):
            out[i, m] = t


class QueueDelivery(DeliveryModel):
    """LTE: constant radio legs plus the FIFO sojourn at the base station."""

    def draw_warned(self, comm, seed, runs, n_followers, *, arrival_rate_hz, in_system):
        """``tau_ul + tau_q + tau_dl`` [s] for every follower, shape (n_runs, n_followers)."""
        n = runs.shape[0]
        if in_system is None:
            n_ahead = np.full(n, -1, dtype=np.int64)
        else:
            if comm.queue_model != "stationary":
                raise InputError(
                    "in_system needs comm.queue_model = 'stationary' (the M/M/1 service law)"
                )
            n_ahead = np.ascontiguousarray(in_system, dtype=np.int64)
        out = np.empty((n, int(n_followers)))
        _queue_warned(
            seed, runs, comm.tau_ul_s + comm.tau_dl_s,
            _Q_SLOTTED if comm.queue_model == "slotted" else _Q_STATIONARY,
            np.ascontiguousarray(arrival_rate_hz, dtype=np.float64), n_ahead,
            comm.service_rate_hz, comm.slot_s, np.int64(comm.slot_warmup), out,
        )  # fmt: skip
        return out

    def components(self) -> tuple[DelayComponent, ...]:
        """tau_ul + tau_q + tau_dl: the constant legs add to the queue sojourn."""
        return radio_legs(
            "tau_q_s",
            "FIFO sojourn (wait + own service) at the LTE base station, comm.queue_model",
        )

    def expected_delay_s(self, comm, load=None) -> float:
        """``tau_ul + E[tau_q] + tau_dl`` [s], E[tau_q] = 1/(mu - lambda).

        With a traffic load (:class:`~v2xsafety.comm.models.base.CellLoad`, from
        ``traffic.source = "sumo"``), averaged over its steps: with ``mean_in_system``
        (``queue_dynamics = "transient"``) (E[N(t)] + 1)/mu of the M(t)/M/1 law over the
        steady steps (under an overload the follower then acts earlier, on the brake
        lights, which Sec. 4's single r does not model), else 1/(mu - lambda_k).
        """
        legs = comm.tau_ul_s + comm.tau_dl_s
        if load is not None and load.mean_in_system is not None:
            return legs + float(np.mean(load.mean_in_system + 1.0)) / comm.service_rate_hz
        if load is not None and load.arrival_rate_hz is not None:
            lam = load.arrival_rate_hz
            return legs + float(np.mean(1.0 / (comm.service_rate_hz - lam)))
        return legs + comm.mean_queue_delay_s


V2I = QueueDelivery(
    "V2I",
    colour="tab:orange",
    description="LTE: tau_ul + tau_q + tau_dl through the base station's M/M/1 FIFO queue",
    meets_traffic_load=True,
)
