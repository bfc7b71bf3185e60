"""Contact between vehicles: a momentum-conserving impact with restitution ([contact]).

When vehicle i's front bumper reaches vehicle i-1's rear bumper (bumper gap
``g_i = x_{i-1} - x_i - (l_{i-1} + l_i)/2 <= 0``) while closing
(``u = v_i - v_{i-1} > 0``), the two bodies exchange the impulse of a one-dimensional
collision with coefficient of restitution ``e`` (Newton's law of restitution):

.. math::

    \\Delta v_{i-1} = +\\frac{(1 + e)\\, m_i}{m_{i-1} + m_i}\\, u,\\qquad
    \\Delta v_i = -\\frac{(1 + e)\\, m_{i-1}}{m_{i-1} + m_i}\\, u          \\quad (C.2)

so ``m_{i-1} \\Delta v_{i-1} + m_i \\Delta v_i = 0`` (momentum conserved) and the
separation speed after the impact is ``e u``.  The overlap left by the integration step
(at most ``u dt``) is removed by moving both bodies apart in inverse proportion to their
masses, which keeps their centre of mass where it was; so no two vehicles overlap after
any step by more than 1e-6 m (the sequential passes converge geometrically; tested on a
ten-vehicle pile-up).  Contacts along a string (pile-ups) are
resolved by sequential impulses, front to back, repeated until no pair is closing in
contact or overlapping (at most 8 N passes).  The wheels keep their angular speed through
the impact, so the tyres' slip jumps and the brakes and ABS carry on from there.  A bounce
backwards is not modelled (the longitudinal model does not reverse): when (C.2) would turn the
striking vehicle's speed negative (a predecessor more than 1/e times heavier and nearly
standing, e.g. a truck ahead of a car), the striking vehicle stops and that one impact
does not conserve momentum.

Default ``e = 0.1``: vehicle-to-vehicle bumper impacts show restitution falling with the
closing speed, from about 0.4-0.5 at a few km/h to about 0.1-0.2 above 15-20 km/h
(Antonetti, "Estimating the coefficient of restitution of vehicle-to-vehicle bumper
impacts", SAE 980552, 1998; Cipriani et al., SAE 2002-01-0538).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

from numba import njit

from v2xsafety.params import Params, param

__all__ = ["ContactParams", "resolve_contacts", "resolve_contacts_lane"]

S_X, S_V = 0, 1  # the state columns (position, speed) of v2xsafety.vehicle.kernels
_OVERLAP_TOL = 1e-12  # [m] overlap below this ends the passes (rounding of the corrections)


@dataclass(frozen=True)
class ContactParams(Params):
    """Impacts between vehicles, eq. (C.2)."""

    section: ClassVar[str] = "contact"

    enabled: bool = param(
        True, "", "vehicles collide (momentum, restitution) instead of passing through"
    )
    restitution: float = param(
        0.1,
        "",
        "coefficient of restitution e of a rear impact (Antonetti 1998: about 0.1 above 20 km/h)",
        ge=0.0,
        le=1.0,
    )
    count_speed_mps: float = param(
        0.1,
        "m/s",
        "an impact is counted when the closing speed exceeds this (smaller ones are resting "
        "contact, still resolved)",
        ge=0.0,
        le=10.0,
    )


@njit(cache=True, inline="always")
def _resolve(s, r0, cx, cv, n, gap_len, mass, e, count_speed, n_impacts, max_dv):
    """The passes of eq. (C.2) on vehicle i's position ``s[r0 + i, cx]`` and speed
    ``s[r0 + i, cv]`` (both layouts of the state: :func:`resolve_contacts`,
    :func:`resolve_contacts_lane`); returns the impulses applied."""
    applied = 0
    for _pass in range(8 * n):
        any_contact = False
        for i in range(1, n):
            a = r0 + i - 1
            b = r0 + i
            gap = s[a, cx] - s[b, cx] - gap_len[i]
            if gap >= 0.0:
                continue
            if gap < -_OVERLAP_TOL:
                any_contact = True  # separating one pair may push the next into contact
            m1 = mass[i - 1]
            m2 = mass[i]
            msum = m1 + m2
            # separate the bodies, the centre of mass fixed
            s[a, cx] -= gap * m2 / msum
            s[b, cx] += gap * m1 / msum
            u = s[b, cv] - s[a, cv]
            if u <= 0.0:
                continue  # touching but separating
            dv1 = (1.0 + e) * m2 / msum * u
            dv2 = (1.0 + e) * m1 / msum * u
            s[a, cv] += dv1
            v2 = s[b, cv] - dv2
            s[b, cv] = v2 if v2 > 0.0 else 0.0
            applied += 1
            any_contact = True
            if u > count_speed:
                n_impacts[i - 1] += 1.0
                n_impacts[i] += 1.0
            if dv1 > max_dv[i - 1]:
                max_dv[i - 1] = dv1
            if dv2 > max_dv[i]:
                max_dv[i] = dv2
        if not any_contact:
            break
    return applied


@njit(cache=True, inline="always")
def resolve_contacts(state, r0, n, gap_len, mass, e, count_speed, n_impacts, max_dv):
    """Resolve every contact of one string in place, eq. (C.2); returns the impulses applied.

    Parameters
    ----------
    state : 2-D float array
        Vehicle rows ``r0 .. r0 + n - 1`` (lead first), columns of the vehicle kernels.
    gap_len : 1-D float array (n,)
        Half the sum of the lengths of each vehicle and its predecessor [m].
    mass : 1-D float array (n,)
        Body masses [kg].
    e : float
        Coefficient of restitution.
    count_speed : float
        Closing speed above which an impact is counted [m/s].
    n_impacts, max_dv : 1-D float arrays (n,)
        Accumulate per vehicle the counted impacts and the largest |Delta v| [m/s].
    """
    return _resolve(state, r0, S_X, S_V, n, gap_len, mass, e, count_speed, n_impacts, max_dv)


@njit(cache=True, inline="always")
def resolve_contacts_lane(st, bs, j, n, gap_len, mass, e, count_speed, n_impacts, max_dv):
    """:func:`resolve_contacts` for the string in lane ``j`` of a block of the engine.

    Parameters
    ----------
    st : 2-D float array (n, NS * bs)
        One lane block per vehicle (lead first): field c of lane j at ``st[i, c * bs + j]``
        (:mod:`v2xsafety.experiments.engine`).
    bs : int
        Lanes per block.
    j : int
        The lane.
    gap_len, mass, e, count_speed, n_impacts, max_dv
        As for :func:`resolve_contacts` (``n_impacts``, ``max_dv``: that lane's own).
    """
    return _resolve(
        st, 0, S_X * bs + j, S_V * bs + j, n, gap_len, mass, e, count_speed, n_impacts, max_dv
    )
