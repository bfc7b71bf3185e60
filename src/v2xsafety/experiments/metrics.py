"""Safety metrics of a follower from traces: the same definitions the engine computes online.

:func:`follower_metrics` takes plain arrays, so traces from elsewhere (a CarSim
export, a test track logger) are measured exactly like simulated ones.  The
engine computes these metrics inside its kernel at every integration step; the
tests check both against each other and against hand-made traces.
"""

from __future__ import annotations

import math

import numpy as np

from v2xsafety.vehicle.combined_slip import lateral_reduction
from v2xsafety.vehicle.params import TyreParams

__all__ = ["follower_metrics"]


def follower_metrics(
    time_s: np.ndarray,
    pred_position_m: np.ndarray,
    pred_speed_mps: np.ndarray,
    position_m: np.ndarray,
    speed_mps: np.ndarray,
    accel_mps2: np.ndarray,
    *,
    length_m: float,
    requested_accel_mps2: np.ndarray | None = None,
    slip_front: np.ndarray | None = None,
    slip_rear: np.ndarray | None = None,
    abs_active: np.ndarray | None = None,
    braking_start_s: float = 0.0,
    stop_speed_mps: float = 1e-3,
    slip_min_speed_mps: float = 1.0,
    tyre: TyreParams | None = None,
) -> dict[str, float]:
    """Metrics of a follower behind its predecessor (docs/model.md, section 4).

    Parameters
    ----------
    time_s : ndarray, shape (S,)
        Sample times [s], increasing, uniformly spaced.
    pred_position_m, pred_speed_mps : ndarray, shape (S,)
        Predecessor's position [m] and speed [m/s].
    position_m, speed_mps, accel_mps2 : ndarray, shape (S,)
        Follower's position [m], speed [m/s] and measured acceleration [m/s^2].
    length_m : float
        Vehicle length [m]: the bumper-to-bumper gap is pred_position - position - length.
    requested_accel_mps2, slip_front, slip_rear : ndarray, optional
        Requested acceleration [m/s^2] (NaN where none) and slip ratios [-].
    abs_active : ndarray of bool, optional
        Whether ABS modulates on some axle at each sample.
    braking_start_s : float
        When the follower starts to act on the danger [s]; the stopping distance
        is measured from there to the first standstill.
    stop_speed_mps : float
        Speed below which the follower counts as standing still [m/s].
    slip_min_speed_mps : float
        Slip maxima count only at speeds at or above this [m/s]: near standstill the
        slip ratio is ill-defined and ABS lets the wheels lock below its cut-off.
    tyre : TyreParams, optional
        Combined-slip coefficients and reference slip angle of the lateral reserve
        (defaults: :class:`~v2xsafety.vehicle.params.TyreParams`).

    Returns
    -------
    dict
        ``collision`` (1.0 or 0.0), ``collision_time_s``, ``impact_speed_mps``,
        ``min_gap_m``, ``final_gap_m``, ``max_slip_front``, ``max_slip_rear``,
        ``max_decel_mps2``, ``max_requested_decel_mps2``, ``abs_active_s``,
        ``stopping_distance_m`` and ``crossing_time_s``, the first time the position
        trajectories cross (centre-to-centre distance <= 0; with no contact forces the
        bodies pass through each other, as in the paper's Fig. 5), NaN where undefined;
        with the slips, ``lateral_reserve_front`` and ``lateral_reserve_rear``: the least
        fraction of the pure-slip lateral force left over the samples counted for the slip
        maxima, eq. (1.13) at every sample.
    """
    t = np.asarray(time_s, dtype=float)
    dt = float(t[1] - t[0]) if t.size > 1 else 0.0
    gap = np.asarray(pred_position_m) - np.asarray(position_m) - length_m
    out = _gap_metrics(t, gap, length_m, speed_mps, pred_speed_mps)
    out["max_decel_mps2"] = float(max(0.0, np.max(-np.asarray(accel_mps2))))
    if requested_accel_mps2 is not None:
        req = -np.asarray(requested_accel_mps2, dtype=float)
        req = req[np.isfinite(req)]
        out["max_requested_decel_mps2"] = float(max(0.0, req.max())) if req.size else 0.0
    moving = np.asarray(speed_mps) >= slip_min_speed_mps
    out.update(_slip_metrics(moving, slip_front, slip_rear, tyre or TyreParams()))
    if abs_active is not None:
        out["abs_active_s"] = float(np.count_nonzero(abs_active) * dt)
    out["stopping_distance_m"] = _stopping_distance(
        t, position_m, speed_mps, braking_start_s, stop_speed_mps
    )
    return out


def _gap_metrics(t, gap, length_m: float, speed_mps, pred_speed_mps) -> dict[str, float]:
    """Collision (its time and relative speed), crossing, least and final gap [m]."""
    hit = np.flatnonzero(gap <= 0.0)
    cross = np.flatnonzero(gap + length_m <= 0.0)
    return {
        "collision": 1.0 if hit.size else 0.0,
        "collision_time_s": float(t[hit[0]]) if hit.size else np.nan,
        "impact_speed_mps": float(speed_mps[hit[0]] - pred_speed_mps[hit[0]])
        if hit.size
        else np.nan,
        "crossing_time_s": float(t[cross[0]]) if cross.size else np.nan,
        "min_gap_m": float(np.min(gap)),
        "final_gap_m": float(gap[-1]),
    }


def _slip_metrics(moving, slip_front, slip_rear, tyre: TyreParams) -> dict[str, float]:
    """Each given axle's largest |slip| over the samples counted (``moving``) and its least
    lateral reserve there, eq. (1.13)."""
    out: dict[str, float] = {}
    alpha = math.radians(tyre.reserve_slip_angle_deg)
    for axle, arr in (("front", slip_front), ("rear", slip_rear)):
        if arr is not None:
            a = np.asarray(arr, dtype=float)[moving]
            out[f"max_slip_{axle}"] = float(np.abs(a).max()) if a.size else 0.0
            # braking side: the reserve at -|kappa| (eq. 1.13 is for the braking tyre here)
            g = lateral_reduction(-np.abs(a), alpha, tyre)
            out[f"lateral_reserve_{axle}"] = float(g.min()) if a.size else 1.0
    return out


def _stopping_distance(t, position_m, speed_mps, braking_start_s: float,
                       stop_speed_mps: float) -> float:  # fmt: skip
    """From the position at ``braking_start_s`` to the first standstill after it [m]
    (NaN: no standstill)."""
    after = np.flatnonzero((t > braking_start_s) & (np.asarray(speed_mps) < stop_speed_mps))
    if after.size:
        k0 = int(np.searchsorted(t, braking_start_s))
        return float(position_m[after[0]] - position_m[k0])
    return np.nan
