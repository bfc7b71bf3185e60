"""Per-run measures of one simulated phase: impact, speed reduction, event times and TTCs.

The AEB law's events (the FCW and the first braking request) are found by re-running the
law over the trace (:func:`_replay`), through its published events
(:data:`v2xsafety.control.laws.aeb.EVENTS`), never its memory layout.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numba import njit

from v2xsafety.constants import KPH
from v2xsafety.control.laws.aeb import EVENTS, LAW, aeb_law, event_times
from v2xsafety.control.laws.base import N_OBS, O_GAP, O_T, O_U, O_V
from v2xsafety.experiments.ncap.catalogue import TestCell
from v2xsafety.experiments.ncap.cell import half_length
from v2xsafety.experiments.ncap.criterion import ttc_at

__all__ = ["phase_measures"]


#: positions of the two events in the law's published :data:`EVENTS`, by name
_FCW, _BRAKE = LAW.event_index("fcw"), LAW.event_index("brake")


@njit(cache=True)
def _replay(trace, row, half, ts, out):
    """FCW and first braking time of the AEB vehicle (vehicle 1) of each traced run.

    Re-runs :func:`aeb_law` over the trace, sampled once per controller step: sample k is
    the state at the start of controller step k, the lead's request of step k - 1 (its
    brake lights) and theta of step k (sample k + 1); ``half`` [m] turns the traced CG
    distance into the gap.  ``out[b] = (t_fcw, t_brake)`` [s], NaN when none.
    """
    obs = np.zeros((2, N_OBS))
    W = np.zeros((2, 2))
    ev = np.empty(len(EVENTS))  # the law's published events, read by name below
    n_s = trace.shape[2]
    for b in range(trace.shape[0]):
        obs[:, :] = 0.0
        out[b, 0] = np.nan
        out[b, 1] = np.nan
        for k in range(n_s - 1):
            for i in range(2):
                obs[i, O_T] = k * ts
                obs[i, O_V] = trace[b, i, k, 1]
            u_lead = trace[b, 0, k, 3]
            obs[0, O_U] = 0.0 if np.isnan(u_lead) else u_lead
            obs[0, O_GAP] = np.inf
            obs[1, O_GAP] = trace[b, 0, k, 0] - trace[b, 1, k, 0]  # CG distance, fixed below
            obs[1, O_GAP] -= half
            theta = trace[b, 1, k + 1, 12]
            aeb_law(1, obs, W, theta, row)
            event_times(obs, 1, ev)
            if not np.isnan(ev[_FCW]) and np.isnan(out[b, 0]):
                out[b, 0] = ev[_FCW]
            if not np.isnan(ev[_BRAKE]) and np.isnan(out[b, 1]):
                out[b, 1] = ev[_BRAKE]
            if not np.isnan(out[b, 0]) and not np.isnan(out[b, 1]):
                break


def _event_times(sc, res, half: float) -> np.ndarray:
    """``(t_fcw, t_brake)`` [s] of each traced run (NaN: none)."""
    times = np.full((res.metrics["collision"].shape[0], 2), np.nan)
    _replay(res.traces, LAW.row(sc), half, sc.controller.sample_time_s, times)
    return times


def _at_impact(cell: TestCell, res, b: int, coll: bool, v_rel: float) -> tuple[float, float]:
    """Speed reduction [km/h] and the VUT's own impact speed [km/h] (0: none) of run ``b``.

    The reduction is the test speed minus the VUT's speed at the last trace sample before
    contact (without contact: its least speed).
    """
    v_vut = res.traces[b, 1, :, 1]
    if not coll:
        return cell.vut_speed_kph - np.nanmin(v_vut) / KPH, 0.0
    dt_tr = res.time_s[1] - res.time_s[0]
    tc = res.metrics["collision_time_s"][b, 1]
    j = max(min(int(math.ceil(tc / dt_tr - 1e-9)) - 1, v_vut.size - 1), 0)
    return cell.vut_speed_kph - v_vut[j] / KPH, v_rel + res.traces[b, 0, j, 1] / KPH


def _received(res, b: int) -> float:
    """When run ``b``'s VUT received the warning [s] (NaN: never)."""
    th = np.nonzero(res.traces[b, 1, :, 12] >= 0.5)[0]
    return res.time_s[th[0]] if th.size else np.nan


def phase_measures(cell: TestCell, sc, res, t_warn: float | None) -> dict[str, Any]:
    """Per-run measures of one simulated phase (``t_warn``: the warning's send time [s]).

    Returns arrays over the runs: ``coll``, ``v_rel`` (relative impact speed [km/h], 0
    when avoided), ``v_vut`` (the VUT's own), ``red`` (speed reduction), ``t_fcw``,
    ``t_brake``, ``ttc_f`` and ``ttc_b`` (true TTC at those times), ``recv`` (reception
    time); and ``ttc_w``, the true TTC at the send (NaN for CCRb, whose rule is the brake
    onset).
    """
    runs = res.metrics["collision"].shape[0]
    coll = res.metrics["collision"][:, 1] > 0.5
    v_rel = np.where(coll, res.metrics["impact_speed_mps"][:, 1], 0.0) / KPH
    half = half_length(sc)
    times = _event_times(sc, res, half)
    red, v_vut_imp = np.empty(runs), np.zeros(runs)
    ttc_f, ttc_b, recv = np.empty(runs), np.empty(runs), np.full(runs, np.nan)
    for b in range(runs):
        red[b], v_vut_imp[b] = _at_impact(cell, res, b, coll[b], v_rel[b])
        ttc_f[b] = ttc_at(res, b, times[b, 0], half)
        ttc_b[b] = ttc_at(res, b, times[b, 1], half)
        recv[b] = _received(res, b)
    # CCRb's rule is the brake onset: the constant-speed TTC there is no criterion (null)
    ttc_w = (ttc_at(res, 0, t_warn, half) if t_warn is not None and cell.test != "CCRb"
             else float("nan"))  # fmt: skip
    return {
        "coll": coll, "v_rel": v_rel, "v_vut": v_vut_imp, "red": red, "t_fcw": times[:, 0],
        "t_brake": times[:, 1], "ttc_f": ttc_f, "ttc_b": ttc_b, "recv": recv, "ttc_w": ttc_w,
    }  # fmt: skip
