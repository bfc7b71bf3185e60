"""The warning's way, top down: from the danger to each follower's reception step.

1. ``simulate_platoon`` resolves the delivery model once: a registered name or the part.
2. The cell load is data, chosen before the model is asked: a model that meets the load
   (V2I) under ``traffic.source = "sumo"`` gets each run's arrival rate (and, transient,
   the packets in the system) from ``traffic.coupling.queue_draws``, handed [traffic],
   [comm] and the seed; every other case the constant ``comm.arrival_rate_hz``, and
   ``traffic/`` is not entered at all.
3. ``comm.delivery.sample_delivery`` asks the model once for every run and follower
   (``draw_warned`` with that load), then applies penetration, loss, repetition,
   handover and the fallback along the string (the brake lights' reaction times).
4. :func:`event_steps` turns danger times and delays into controller steps (Sec. 4).
5. The engine (``run_kernel``) gets those steps as arrays; it never sees the model."""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from v2xsafety.comm.delivery import WarningDelivery, sample_delivery
from v2xsafety.comm.models import DeliveryModel, delivery_model
from v2xsafety.comm.timing import reception_steps
from v2xsafety.errors import InputError

if TYPE_CHECKING:
    from v2xsafety.scenario.schema import Scenario

__all__ = ["NEVER", "EventSteps", "resolve_model", "warning_delivery", "event_steps"]

NEVER = np.iinfo(np.int64).max // 4  # controller step of an event that never happens


def resolve_model(scheme: str | DeliveryModel) -> tuple[DeliveryModel, bool]:
    """The delivery model of ``scheme`` and whether the registry knows it by its name.

    ``scheme`` is a registered name (any letter case) or a :class:`DeliveryModel`
    instance; an instance need not be registered (a caller's private part).
    """
    if isinstance(scheme, DeliveryModel):
        try:
            return scheme, delivery_model(scheme.name) is scheme
        except InputError:
            return scheme, False
    if not isinstance(scheme, str):
        raise InputError(
            f"scheme = {scheme!r} is not allowed: a registered name or a DeliveryModel"
        )
    return delivery_model(scheme), True


def warning_delivery(
    scenario: Scenario, run_ids: np.ndarray, n_followers: int, model: DeliveryModel
) -> tuple[WarningDelivery, np.ndarray | None, np.ndarray | None]:
    """Each follower's warning under the scenario's cell load (steps 2-3 above).

    Returns
    -------
    delivery : WarningDelivery
    arrival_rate_hz : ndarray, shape (B,), or None
        The arrival rate each run's warning met [1/s]; None unless the model meets
        the load (``comm.arrival_rate_hz`` for every run without traffic).
    in_system : ndarray of int64, shape (B,), or None
        The packets in the system it joined (the transient queue), or None.
    """
    comm, seed = scenario.comm, scenario.sim.seed
    model = scenario.delivery_part(model)  # a model that owns a section gets the scenario's
    if not model.meets_traffic_load:
        return sample_delivery(comm, seed, run_ids, n_followers, model=model), None, None
    if scenario.traffic.source == "constant":  # traffic/ is not entered
        lam, n_q = np.full(np.shape(run_ids)[0], comm.arrival_rate_hz), None
    else:
        from v2xsafety.traffic.coupling import queue_draws

        q = queue_draws(scenario.traffic, comm, seed, run_ids)
        lam, n_q = q.arrival_rate_hz, q.in_system
    d = sample_delivery(
        comm, seed, run_ids, n_followers, arrival_rate_hz=lam, in_system=n_q, model=model
    )
    return d, lam, n_q


@dataclass(frozen=True)
class EventSteps:
    """The controller steps of one batch's events (:data:`NEVER` = never).

    Attributes
    ----------
    has_danger : ndarray of bool, shape (B,)
        Runs with a danger inside the horizon.
    danger : ndarray of int64, shape (B,)
        Step of the danger (the first step at or after it).
    timing : ndarray of int64, shape (B, N, 2)
        Per vehicle: the step it is informed (acts) and the step its add-on switches on
        (the warning's reception; never for the lead or an unwarned follower).
    """

    has_danger: np.ndarray
    danger: np.ndarray
    timing: np.ndarray


def event_steps(t_danger: np.ndarray, delivery: WarningDelivery, ts: float) -> EventSteps:
    """Integer controller steps (Sec. 4) of the danger and of each follower's warning.

    The danger acts at the first step at or after it, follower i at ``k_danger + r_i``
    with ``r_i = ceil(delay_i / T_s)``; the add-on switches on at the warning's own
    reception step (which may come after the follower has reacted to the brake lights,
    over an overloaded queue).
    """
    n_runs, n_f = delivery.informed_s.shape
    has_danger = np.isfinite(t_danger)
    k_danger = np.full(n_runs, NEVER, dtype=np.int64)
    k_danger[has_danger] = reception_steps(t_danger[has_danger], ts)
    inform_k = np.full((n_runs, n_f + 1), NEVER, dtype=np.int64)
    inform_k[has_danger, 0] = k_danger[has_danger]
    inform_k[has_danger, 1:] = k_danger[has_danger, None] + reception_steps(
        delivery.informed_s[has_danger], ts
    )
    addon_k = np.full((n_runs, n_f + 1), NEVER, dtype=np.int64)
    rows, cols = np.nonzero(has_danger[:, None] & delivery.warned)
    addon_k[rows, cols + 1] = k_danger[rows] + reception_steps(delivery.warned_s[rows, cols], ts)
    return EventSteps(has_danger, k_danger, np.stack([inform_k, addon_k], axis=-1))
