"""Cooperative adaptive cruise control, ``controller.law = "cacc"``.

The law of J. Ploeg, B. Scheepers, E. van Nunen, N. van de Wouw and H. Nijmeijer,
"Design and experimental evaluation of cooperative adaptive cruise control", IEEE ITSC
2011, pp. 260-265: with the spacing error ``e_i = g_i - (r + h v_i)`` (``g_i`` the
bumper-to-bumper gap, ``r`` the standstill gap, ``h`` the time gap), the controller state
``u_i`` (the requested acceleration) obeys

.. math::

    \\dot u_i = -\\frac{1}{h} u_i + \\frac{1}{h}\\left(k_p e_i + k_d \\dot e_i\\right)
               + \\frac{1}{h} u_{i-1},
    \\qquad \\dot e_i = v_{i-1} - v_i - h a_i                             \\quad (C.1)

where ``u_{i-1}`` is the predecessor's requested acceleration received over V2V (the
feed-forward that makes CACC string stable at shorter time gaps than ACC).  The engine
samples it every ``T_s``: forward Euler on (C.1) from the previous request ``obs[i, O_U]``.
Equilibrium: ``e_i = 0``, ``v_i = v_{i-1}``, ``u_i = u_{i-1} = 0``.  Defaults are the
experiment's: h = 0.7 s, k_p = 0.2 1/s^2, k_d = 0.7 1/s (Ploeg et al. 2011, Sec. V).
Like ACC it runs at every step.

The V2V link that carries ``u_{i-1}`` (``v2v_link``):

* ``"ideal"`` (default): the predecessor's request of the previous controller step,
  never lost (one sample ``T_s`` old);
* ``"periodic"``: the predecessor broadcasts its request every ``v2v_period_s`` (a CAM or
  platooning beacon; ETSI EN 302 637-2 generates CAMs every 0.1-1 s), each message
  arrives ``v2v_delay_s`` later (at the first controller step at or after it) or is lost
  with probability ``v2v_loss_prob`` (independent draws, keyed by seed, run, vehicle and
  message: :mod:`v2xsafety.rng`); the receiver uses the last message it received (zero-order
  hold; 0 before the first).  Kept in the law's memory cells.

The road-side warning (theta = 1 from its reception until standstill), by
``warning_response`` (docs/assumptions.md, "Warning response of ACC and CACC"): ``"gap"``
(default) uses the time gap ``h_w = h + warning_extra_time_gap_s`` (0.7 + 0.8 = 1.5 s,
ACC's default) in the spacing error, ``e_i = g_i - (r + h_w v_i)``, keeps h in its rate
``de_i`` and in the filter of (C.1), and caps the request at 0 (brake-only mode);
``"brake_only"`` only caps it; ``"none"`` ignores the warning.  Measured on six vehicles at
80 km/h started at equilibrium (50 runs, V2I): h_w in the error only raises every
follower's least gap (2.0 m under NC to 2.9-6.7 m); h_w in the rate as well releases the
brakes while decelerating (``-h_w a_i`` > 0) and made the first follower collide in 36 % of
the runs; h_w in the filter slows its response to the predecessor.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import numpy as np
from numba import njit

from v2xsafety.context import EngineContext
from v2xsafety.control.laws.base import O_A, O_GAP, O_MEM, O_T, O_U, O_V, ControlLaw, SpacingPolicy
from v2xsafety.errors import InputError
from v2xsafety.params import Params, param
from v2xsafety.rng import key, uniform

__all__ = [
    "LAW", "CaccParams", "cacc_law", "v2v_received", "pack", "spacing", "CODE", "RESPONSES",
    "LINKS",
]  # fmt: skip

CODE = 2  #: index of the law in the package's cached dispatch
#: ``warning_response`` values, packed as 0, 1, 2 (as in :mod:`v2xsafety.control.laws.acc`)
RESPONSES = ("none", "brake_only", "gap")
LINKS = ("ideal", "periodic")  #: ``v2v_link`` values, packed as 0, 1
#: random stream of the V2V losses (v2xsafety.rng; 14 is not used by the package's streams)
STREAM_V2V = 14
#: packed row columns
R_H, R_R, R_KP, R_KD, R_TS, R_RESP, R_DH, R_LINK, R_PERIOD, R_DELAY, R_LOSS, R_SEED, R_RUN = (
    range(1, 14)
)
# memory cells of the V2V link, offsets from O_MEM
K_COUNT = 0  #: messages sent so far
K_PEND = 1  #: 1 while a message is in flight
K_DUE = 2  #: its arrival time [s]
K_PVAL = 3  #: its value [m/s^2]
K_HELD = 4  #: the last received value [m/s^2]
_EPS_T = 1e-9  #: [s] tolerance of the time comparisons (times are k T_s)


@dataclass(frozen=True)
class CaccParams(Params):
    """CACC of Ploeg et al. (2011), eq. (C.1)."""

    section: ClassVar[str] = "cacc"

    time_gap_s: float = param(
        0.7, "s", "time gap h of the spacing policy r + h v (Ploeg et al. 2011: 0.7 s)",
        gt=0.0, le=5.0,
    )  # fmt: skip
    standstill_gap_m: float = param(
        2.0, "m", "bumper-to-bumper gap r at standstill", ge=0.0, le=100.0
    )
    kp_per_s2: float = param(0.2, "1/s^2", "gain k_p on the spacing error", gt=0.0, le=100.0)
    kd_per_s: float = param(
        0.7, "1/s", "gain k_d on the spacing error's rate", ge=0.0, le=100.0
    )
    warning_response: str = param(
        "gap", "", "on a received road-side warning: gap (time gap + warning_extra_time_gap_s "
        "and brake-only), brake_only (no positive request) or none", choices=RESPONSES,
    )  # fmt: skip
    warning_extra_time_gap_s: float = param(
        0.8, "s", "time gap added while warned (warning_response = gap; 0.7 + 0.8 = 1.5 s)",
        ge=0.0, le=5.0,
    )  # fmt: skip
    v2v_link: str = param(
        "ideal", "", "delivery of the predecessor's request: ideal (one controller step old, "
        "never lost) or periodic (v2v_period_s, v2v_delay_s, v2v_loss_prob)", choices=LINKS,
    )  # fmt: skip
    v2v_period_s: float = param(
        0.1, "s", "periodic link: interval between messages (CAM: 0.1-1 s)", gt=0.0, le=10.0
    )
    v2v_delay_s: float = param(
        0.02, "s", "periodic link: delay of each message (at most v2v_period_s)", ge=0.0,
        le=10.0,
    )  # fmt: skip
    v2v_loss_prob: float = param(
        0.0, "", "periodic link: probability that a message is lost", ge=0.0, le=1.0
    )

    def _check(self) -> None:
        if self.v2v_delay_s > self.v2v_period_s:
            raise InputError(
                f"cacc.v2v_delay_s = {self.v2v_delay_s!r} is out of range: allowed [0, "
                f"cacc.v2v_period_s = {self.v2v_period_s!r}] s (one message in flight)"
            )


@njit(cache=True)
def v2v_received(i, obs, row):
    """The predecessor's request as follower ``i`` last received it over the periodic link.

    Called once per controller step; keeps the link's state in ``obs[i, O_MEM:]``.
    """
    m = O_MEM
    t = obs[i, O_T]
    if obs[i, m + K_PEND] != 0.0 and t >= obs[i, m + K_DUE] - _EPS_T:
        obs[i, m + K_HELD] = obs[i, m + K_PVAL]
        obs[i, m + K_PEND] = 0.0
    count = obs[i, m + K_COUNT]
    if t >= count * row[R_PERIOD] - _EPS_T:  # the predecessor sends message number `count`
        obs[i, m + K_COUNT] = count + 1.0
        lost = False
        if row[R_LOSS] > 0.0:
            k = key(np.uint64(row[R_SEED]), np.uint64(row[R_RUN]), np.uint64(i), STREAM_V2V)
            lost = uniform(k, np.uint64(count)) < row[R_LOSS]
        if not lost:
            if row[R_DELAY] <= _EPS_T:
                obs[i, m + K_HELD] = obs[i - 1, O_U]
            else:
                obs[i, m + K_PEND] = 1.0
                obs[i, m + K_DUE] = t + row[R_DELAY]
                obs[i, m + K_PVAL] = obs[i - 1, O_U]
    return obs[i, m + K_HELD]


@njit(cache=True, inline="always")
def cacc_law(i, obs, W, theta_i, row):
    """Requested acceleration after one sampled step of eq. (C.1) [m/s^2].

    ``row`` = (code, h [s], r [m], k_p [1/s^2], k_d [1/s], T_s [s], response code, extra
    time gap [s], link code, period [s], delay [s], loss [-], seed, run); columns ``R_*``.
    While warned with response 2 the spacing error uses ``h + row[R_DH]`` (module docstring).
    """
    warned = theta_i != 0.0
    h = row[R_H]
    h_gap = h + row[R_DH] if warned and row[R_RESP] >= 2.0 else h
    e = obs[i, O_GAP] - row[R_R] - h_gap * obs[i, O_V]
    de = obs[i - 1, O_V] - obs[i, O_V] - h * obs[i, O_A]
    u = obs[i, O_U]
    u_pred = obs[i - 1, O_U] if row[R_LINK] == 0.0 else v2v_received(i, obs, row)
    du = (-u + row[R_KP] * e + row[R_KD] * de + u_pred) / h
    u = u + row[R_TS] * du
    if warned and row[R_RESP] >= 1.0 and u > 0.0:
        u = 0.0
    return u


def pack(p: CaccParams, ctx: EngineContext) -> np.ndarray:
    """The row of ``[cacc]`` (columns ``R_*``; the run column is filled by the engine).

    From the engine context: the sample time T_s and the seed, which enters as
    ``sim.seed mod 2**53`` (exact in a float64).
    """
    ts = ctx.sample_time_s
    return np.array(
        [CODE, p.time_gap_s, p.standstill_gap_m, p.kp_per_s2, p.kd_per_s, ts,
         float(RESPONSES.index(p.warning_response)), p.warning_extra_time_gap_s,
         float(LINKS.index(p.v2v_link)), p.v2v_period_s, p.v2v_delay_s, p.v2v_loss_prob,
         float(ctx.seed % 2**53), 0.0],
        dtype=float,
    )  # fmt: skip


def spacing(p: CaccParams) -> SpacingPolicy:
    """The spacing policy of (C.1): ``r + h v`` bumper to bumper."""
    return SpacingPolicy(p.standstill_gap_m, p.time_gap_s, "bumper")


def warning_response(p: CaccParams) -> str | None:
    """What a received road-side warning does to the CACC (None: nothing)."""
    if p.warning_response == "none":
        return None
    if p.warning_response == "brake_only":
        return "brake-only mode while warned (cacc.warning_response = 'brake_only')"
    return (
        f"brake-only mode and time gap {p.time_gap_s:g} -> "
        f"{p.time_gap_s + p.warning_extra_time_gap_s:g} s while warned "
        "(cacc.warning_response = 'gap')"
    )


LAW = ControlLaw(
    name="cacc",
    kernel=cacc_law,
    pack=pack,
    params=CaccParams,
    acts_before_informed=True,
    uses_trigger=True,
    description="CACC with predecessor acceleration feed-forward over V2V (Ploeg et al. "
    "2011); parameters in [cacc]",
    reference="J. Ploeg et al., Design and experimental evaluation of cooperative adaptive "
    "cruise control, IEEE ITSC 2011",
    builtin_code=CODE,
    spacing=spacing,
    warning_response=warning_response,
    run_column=R_RUN,
)
