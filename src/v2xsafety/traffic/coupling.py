"""Per-run arrival rate of the LTE queue from the traffic section (eq. (T.1))."""

from __future__ import annotations

import numpy as np

from v2xsafety.errors import InputError
from v2xsafety.rng import STREAM_TRAFFIC, uniforms

__all__ = ["arrival_rates"]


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
    """
    run_ids = np.asarray(run_ids, dtype=np.int64)
    tp, comm = scenario.traffic, scenario.comm
    if tp.source == "constant":
        return np.full(run_ids.shape[0], comm.arrival_rate_hz)
    from v2xsafety.traffic.sumo import cell_load

    load = cell_load(tp, scenario.sim.seed)
    lam = load.arrival_rate_hz[load.steady]
    if lam.size == 0:
        raise InputError("traffic.warmup_s leaves no traffic steps: lower it or raise duration_s")
    worst = float(lam.max())
    if not worst < comm.service_rate_hz:
        k = int(np.argmax(lam)) + load.warmup_steps
        raise InputError(
            f"traffic.packet_rate_hz = {tp.packet_rate_hz!r} makes the SUMO cell load reach "
            f"lambda = {worst:g} 1/s ({int(load.vehicles_in_range[k])} vehicles in range at "
            f"t = {load.time_s[k]:g} s): allowed lambda < comm.service_rate_hz = "
            f"{comm.service_rate_hz!r} 1/s at every instant (rate stability)"
        )
    u = uniforms(scenario.sim.seed, run_ids, 0, STREAM_TRAFFIC)
    idx = np.minimum((u * lam.size).astype(np.int64), lam.size - 1)
    return lam[idx]
