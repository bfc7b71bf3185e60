"""Lateral grip left while braking: the combined-slip reduction of the lateral force.

The paper's case for the add-on is maneuverability: "larger longitudinal tire slips result
in considerable drop in lateral tire forces" (Sec. 1).  This module turns a longitudinal
slip into that drop with the Magic Formula's combined-slip weighting function (Pacejka,
*Tire and Vehicle Dynamics*, 3rd ed., 2012, Sec. 4.3.2; MF-Tyre 5.2 / PAC2002), eq. (1.13)
of docs/model.md::

    kappa_S = kappa + r_Hy1
    B = r_By1 cos(atan(r_By2 (alpha - r_By3))),  C = r_Cy1,  E = r_Ey1
    G(kappa, alpha) = cos(C atan(B kappa_S - E (B kappa_S - atan(B kappa_S)))) / G(0, alpha)

G multiplies the pure-slip lateral force F_y0(alpha): the fraction of the cornering force a
tyre braking at slip kappa can still produce at slip angle alpha.  The kappa-induced side
force S_Vy,kappa and camber are left out (straight-line braking).  The lateral reserve of an
axle over a stop is G at its peak braking slip: on the braking side G decreases
monotonically in |kappa| (tested), so that is the least reserve of the whole stop.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.optimize import brentq

from v2xsafety.errors import InputError
from v2xsafety.vehicle.params import TyreParams

__all__ = ["lateral_reduction", "lateral_reserve", "slip_for_reserve"]


def _shape(x: np.ndarray, b: float, c: float, e: float) -> np.ndarray:
    bx = b * x
    return np.cos(c * np.arctan(bx - e * (bx - np.arctan(bx))))


def lateral_reduction(
    kappa: np.ndarray | float, alpha_rad: float, tyre: TyreParams | None = None
) -> np.ndarray:
    """Combined-slip weighting G_y,kappa of the lateral force, eq. (1.13).

    Parameters
    ----------
    kappa : array_like
        Longitudinal slip ratio [-] (negative when braking), eq. (1.5).
    alpha_rad : float
        Slip angle [rad].
    tyre : TyreParams, optional
        Supplies r_By1 ... r_Hy1 (defaults: the PAC2002 example tyre).

    Returns
    -------
    ndarray
        G in [0, 1]: the fraction of the pure-slip lateral force left at ``kappa``
        (1 at kappa = 0).  Clipped at 0 where the weighting function, used far beyond
        its fitted range, would turn negative, and at 1.
    """
    t = tyre or TyreParams()
    k = np.asarray(kappa, dtype=float)
    b = t.r_by1 * math.cos(math.atan(t.r_by2 * (alpha_rad - t.r_by3)))
    g0 = float(_shape(np.asarray(t.r_hy1), b, t.r_cy1, t.r_ey1))
    g = _shape(k + t.r_hy1, b, t.r_cy1, t.r_ey1) / g0
    return np.clip(g, 0.0, 1.0)


def lateral_reserve(max_slip: np.ndarray | float, tyre: TyreParams | None = None) -> np.ndarray:
    """Least lateral reserve of an axle over a stop, from its peak braking slip.

    Parameters
    ----------
    max_slip : array_like
        Largest |slip| of the axle during the stop [-] (the ``max_slip_*`` metrics);
        NaN passes through.
    tyre : TyreParams, optional
        Combined-slip coefficients and the reference slip angle
        ``reserve_slip_angle_deg``.

    Returns
    -------
    ndarray
        G(-max_slip, alpha_ref), eq. (1.13), in [0, 1].
    """
    t = tyre or TyreParams()
    s = np.asarray(max_slip, dtype=float)
    return lateral_reduction(-np.abs(s), math.radians(t.reserve_slip_angle_deg), t)


def slip_for_reserve(reserve: float, tyre: TyreParams | None = None) -> float:
    """The braking slip |kappa| at which the lateral reserve falls to ``reserve``.

    The inverse of :func:`lateral_reserve` on the braking side, by Brent's method: a
    maneuverability requirement ("keep 80 % of the cornering force") as the slip limit
    kappa_bar_max of paper Sec. 4.

    Parameters
    ----------
    reserve : float
        Required lateral reserve, in (G(-1), 1) [-].
    tyre : TyreParams, optional
        Combined-slip coefficients and reference slip angle.

    Returns
    -------
    float
        |kappa| in (0, 1) [-].
    """
    t = tyre or TyreParams()
    lo = float(lateral_reserve(1.0, t))
    if not (lo < reserve < 1.0):
        raise InputError(
            f"lateral reserve = {reserve!r} is out of range: allowed ({lo:.3g}, 1) for this "
            f"tyre at {t.reserve_slip_angle_deg:g} deg"
        )
    return float(brentq(lambda s: float(lateral_reserve(s, t)) - reserve, 0.0, 1.0, xtol=1e-12))
