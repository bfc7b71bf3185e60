"""Per-run arrival rate of the LTE queue from the traffic section (eq. (T.1))."""

from __future__ import annotations

import numpy as np

from v2xsafety.errors import InputError
from v2xsafety.rng import STREAM_TRAFFIC, uniforms

__all__ = ["arrival_rates", "trace_arrival_rates"]


def trace_arrival_rates(scenario) -> np.ndarray:
    """The steady part (after the warm-up) of the SUMO arrival rate lambda(t) [1/s].

    Parameters
    ----------
    scenario : Scenario
        Any scenario; its ``[traffic]`` section is simulated whatever ``source`` is.

    Returns
    -------
    ndarray, shape (K,)
        lambda at every SUMO step after ``traffic.warmup_s``; every value is checked
        against ``comm.service_rate_hz`` (rate stability).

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
    if not worst < comm.service_rate_hz:
        k = int(np.argmax(lam)) + load.warmup_steps
        raise InputError(
            f"traffic.background_rate_hz + packet_rate_hz * n(t) = {tp.background_rate_hz!r} + "
            f"{tp.packet_rate_hz!r} * {int(load.vehicles_in_range[k])} reaches lambda = "
            f"{worst:g} 1/s at t = {load.time_s[k]:g} s: allowed lambda < "
            f"comm.service_rate_hz = {comm.service_rate_hz!r} 1/s at every instant "
            "(rate stability)"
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
    u = uniforms(scenario.sim.seed, run_ids, 0, STREAM_TRAFFIC)
    idx = np.minimum((u * lam.size).astype(np.int64), lam.size - 1)
    return lam[idx]
