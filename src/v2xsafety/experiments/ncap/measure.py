"""Per-run measures of one simulated phase: impact, speed reduction, event times and TTCs.

The AEB law's events (the FCW and the first braking request) are its published events
(:data:`v2xsafety.control.laws.aeb.EVENTS`), recorded by the engine for every run
(``PlatoonResult.events``), never read from its memory layout.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from v2xsafety.constants import KPH
from v2xsafety.experiments.engine import TRACE_CHANNELS
from v2xsafety.experiments.ncap.catalogue import TestCell
from v2xsafety.experiments.ncap.cell import half_length
from v2xsafety.experiments.ncap.criterion import ttc_at

__all__ = ["phase_measures"]

_V, _THETA = TRACE_CHANNELS.index("speed_mps"), TRACE_CHANNELS.index("theta")


def _event_times(res) -> np.ndarray:
    """``(t_fcw, t_brake)`` [s] of the AEB vehicle (vehicle 1) of each run (NaN: none):
    the law's published events, recorded by the engine (``PlatoonResult.events``)."""
    return np.column_stack([res.events["fcw"][:, 1], res.events["brake"][:, 1]])


def _at_impact(cell: TestCell, res, b: int, coll: bool, v_rel: float) -> tuple[float, float]:
    """Speed reduction [km/h] and the VUT's own impact speed [km/h] (0: none) of run ``b``.

    The reduction is the test speed minus the VUT's speed at the last trace sample before
    contact (without contact: its least speed).
    """
    v_vut = res.traces[b, 1, :, _V]
    if not coll:
        return cell.vut_speed_kph - np.nanmin(v_vut) / KPH, 0.0
    dt_tr = res.time_s[1] - res.time_s[0]
    tc = res.metrics["collision_time_s"][b, 1]
    j = max(min(int(math.ceil(tc / dt_tr - 1e-9)) - 1, v_vut.size - 1), 0)
    return cell.vut_speed_kph - v_vut[j] / KPH, v_rel + res.traces[b, 0, j, _V] / KPH


def _received(res, b: int) -> float:
    """When run ``b``'s VUT received the warning [s] (NaN: never)."""
    th = np.nonzero(res.traces[b, 1, :, _THETA] >= 0.5)[0]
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
    times = _event_times(res)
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
