"""Adaptive cruise control with a constant time gap (CTG), ``controller.law = "acc"``.

Rajamani's constant time-gap law (R. Rajamani, *Vehicle Dynamics and Control*, 2nd ed.,
Springer 2012, Sec. 6.7, eqs. for the "constant time gap spacing policy"): with the
spacing error of follower i

.. math::

    \\delta_i = \\varepsilon_i + h \\dot x_i,\\qquad
    \\varepsilon_i = x_i - x_{i-1} + L_{des}

(:math:`-\\varepsilon_i` the gap beyond the standstill distance), the desired acceleration
is

.. math::

    \\ddot x_{i,des} = -\\frac{1}{h} \\left(\\dot\\varepsilon_i + \\lambda \\delta_i\\right)
    = \\frac{1}{h}\\left[(v_{i-1} - v_i) + \\lambda (g_i - s_0 - h v_i)\\right]   \\quad (A.1)

with ``g_i`` the bumper-to-bumper gap, ``s_0`` the standstill gap, ``h`` the time gap and
``lambda`` the gain.  Its equilibrium: ``v_i = v_{i-1}`` and ``g_i = s_0 + h v_i``.  With an
ideal actuator the spacing errors propagate by
``delta_i / delta_{i-1} = (s + lambda) / (h s^2 + (1 + lambda h) s + lambda)``, string
stable for every h, lambda > 0 (Rajamani, Sec. 6.7).  ACC is sensor-based: it sees its
predecessor at every step (``acts_before_informed``).
Defaults: h = 1.5 s (ISO 15622 requires a selectable time gap of at least 0.8 s and at
least one setting in 1.5-2.2 s), s_0 = 2 m, lambda = 0.4 1/s.

The road-side warning (theta = 1 from its reception until standstill, eq. (3)), by
``warning_response`` (docs/assumptions.md, "Warning response of ACC and CACC"):

* ``"gap"`` (default): the ACC's spacing policy switches to its longer time gap
  ``h_w = h + warning_extra_time_gap_s`` (default 1.5 + 0.7 = 2.2 s, the longest setting
  ISO 15622 asks for) and the ACC to brake-only mode (no positive request); the law's gains
  stay those of h: ``u = [(v_{i-1} - v_i) + lambda (g_i - s_0 - h_w v_i)] / h``.  It then
  asks at once ``lambda (h_w - h) v / h`` more deceleration (4.7 m/s^2 at 25 m/s): the
  anticipatory braking a hazard warning (ETSI TR 102 638, "emergency electronic brake
  light" and "hazardous location" use cases; a DENM, ETSI EN 302 637-3) is meant to buy
  (dividing by h_w as well would slow the law's response to the predecessor, which made
  the first follower close in more than without the warning);
* ``"brake_only"``: only the brake-only mode (the request is capped at 0);
* ``"none"``: the warning changes nothing (the law of Rajamani as published).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import numpy as np
from numba import njit

from v2xsafety.control.laws.base import O_GAP, O_V, ControlLaw, SpacingPolicy
from v2xsafety.params import Params, param

__all__ = ["LAW", "AccParams", "acc_law", "pack", "spacing", "CODE", "RESPONSES"]

CODE = 1  #: index of the law in the package's cached dispatch
#: ``warning_response`` values, packed as 0, 1, 2 (each code includes the ones below it:
#: "gap" is the brake-only mode plus the longer time gap)
RESPONSES = ("none", "brake_only", "gap")


@dataclass(frozen=True)
class AccParams(Params):
    """Constant time-gap ACC (Rajamani 2012, Sec. 6.7), eq. (A.1)."""

    section: ClassVar[str] = "acc"

    time_gap_s: float = param(
        1.5, "s", "time gap h of the spacing policy s_0 + h v (ISO 15622: >= 0.8 s)", gt=0.0,
        le=5.0,
    )  # fmt: skip
    standstill_gap_m: float = param(
        2.0, "m", "bumper-to-bumper gap s_0 at standstill", ge=0.0, le=100.0
    )
    gain_per_s: float = param(
        0.4, "1/s", "gain lambda on the spacing error (Rajamani's CTG law)", gt=0.0, le=20.0
    )
    warning_response: str = param(
        "gap", "", "on a received road-side warning: gap (time gap + warning_extra_time_gap_s "
        "and brake-only), brake_only (no positive request) or none", choices=RESPONSES,
    )  # fmt: skip
    warning_extra_time_gap_s: float = param(
        0.7, "s", "time gap added while warned (warning_response = gap; 1.5 + 0.7 = 2.2 s, the "
        "longest ISO 15622 setting)", ge=0.0, le=5.0,
    )  # fmt: skip


@njit(cache=True, inline="always")
def acc_law(i, obs, W, theta_i, row):
    """Requested acceleration of eq. (A.1) [m/s^2].

    ``row`` = (code, h [s], s_0 [m], lambda [1/s], response code, extra time gap [s]).
    While warned (``theta_i`` = 1): response 2 uses ``h + row[5]`` as the spacing policy's
    time gap, responses 1 and 2 cap the request at 0 (module docstring).
    """
    h = row[1]
    warned = theta_i != 0.0
    h_gap = h + row[5] if warned and row[4] >= 2.0 else h
    dv = obs[i - 1, O_V] - obs[i, O_V]
    spacing_error = obs[i, O_GAP] - row[2] - h_gap * obs[i, O_V]
    u = (dv + row[3] * spacing_error) / h
    if warned and row[4] >= 1.0 and u > 0.0:
        u = 0.0
    return u


def pack(p: AccParams, ctx=None) -> np.ndarray:
    """The row (code, time_gap_s, standstill_gap_m, gain_per_s, response,
    warning_extra_time_gap_s) of ``[acc]`` (the engine context is not used)."""
    resp = float(RESPONSES.index(p.warning_response))
    return np.array(
        [CODE, p.time_gap_s, p.standstill_gap_m, p.gain_per_s, resp, p.warning_extra_time_gap_s],
        dtype=float,
    )


def spacing(p: AccParams) -> SpacingPolicy:
    """The spacing policy of eq. (A.1): ``s_0 + h v`` bumper to bumper."""
    return SpacingPolicy(p.standstill_gap_m, p.time_gap_s, "bumper")


def warning_response(p: AccParams) -> str | None:
    """What a received road-side warning does to the ACC (None: nothing)."""
    if p.warning_response == "none":
        return None
    if p.warning_response == "brake_only":
        return "brake-only mode while warned (acc.warning_response = 'brake_only')"
    return (
        f"brake-only mode and time gap {p.time_gap_s:g} -> "
        f"{p.time_gap_s + p.warning_extra_time_gap_s:g} s while warned "
        "(acc.warning_response = 'gap')"
    )


LAW = ControlLaw(
    name="acc",
    kernel=acc_law,
    pack=pack,
    params=AccParams,
    acts_before_informed=True,
    uses_trigger=True,
    description="constant time-gap ACC (Rajamani 2012, Sec. 6.7); parameters in [acc]",
    reference="R. Rajamani, Vehicle Dynamics and Control, 2nd ed., Springer 2012, Sec. 6.7",
    builtin_code=CODE,
    spacing=spacing,
    warning_response=warning_response,
)
