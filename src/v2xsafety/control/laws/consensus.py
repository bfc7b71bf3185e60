"""The paper's law: second-order consensus with the event-triggered add-on, eqs. (1), (4).

.. math::

    u^i = -\\sum_{j \\in N_i} (\\bar c^p_{ij} + \\theta^i \\Delta c^p_i)(p^i - p^j)
          -\\sum_{j \\in N_i} (\\bar c^v_{ij} + \\theta^i \\Delta c^v_i)(v^i - v^j)
          - c_0^p p^i - c_0^v v^i                                   \\quad (1), (4)

with the errors p^i, v^i of the spacing policy (:mod:`v2xsafety.control.spacing`,
``obs[:, O_P]`` and ``obs[:, O_VE]``, of ``controller.standstill_spacing_m`` and
``controller.time_headway_s``).  Parameters: the law's own section ``[consensus]``
(:class:`~v2xsafety.control.params.ConsensusParams`), in SI after ``gain_unit``; the old
keys ``controller.cp`` ... are its deprecated aliases.

Reference: M. H. Mamduhi et al., "Event-triggered add-on safety for connected and
automated vehicles using road-side network infrastructure", eqs. (1) and (4).
The analysis of this law (closed loop (2), bounds of Sec. 4, string stability) lives in
:mod:`v2xsafety.control.consensus` and :mod:`v2xsafety.analysis`.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from v2xsafety.control.laws.base import O_P, O_VE, ControlLaw, SpacingPolicy
from v2xsafety.control.params import ConsensusParams, ControllerParams

__all__ = ["LAW", "ConsensusParams", "consensus_law", "pack", "spacing", "CODE", "ROW"]

CODE = 0  #: index of the law in the package's cached dispatch
#: the packed row: code, then the SI gains (c^p, c^v, c_0^p, c_0^v, Delta c^p, Delta c^v)
ROW = ("code", "cp", "cv", "cp0", "cv0", "delta_cp", "delta_cv")


@njit(cache=True, inline="always")
def consensus_law(i, obs, W, theta_i, row):
    """Requested acceleration u^i of eq. (4) [m/s^2] (eq. (1) when ``theta_i`` = 0).

    Parameters
    ----------
    i : int
        Follower index.
    obs : 2-D float array (N, N_OBS)
        Observations; reads the errors p^j [m] and v^j [m/s] of every vehicle.
    W : 2-D float array (N, N)
        Neighbour matrix (row i lists N_i).
    theta_i : float
        Trigger theta_k^i of eq. (3).
    row : 1-D float array
        ``ROW``: code, cp [1/s^2], cv [1/s], cp0 [1/s^2], cv0 [1/s], delta_cp, delta_cv.
    """
    kp = row[1] + theta_i * row[5]
    kv = row[2] + theta_i * row[6]
    u = -row[3] * obs[i, O_P] - row[4] * obs[i, O_VE]
    for j in range(W.shape[1]):
        w = W[i, j]
        if w != 0.0:
            u -= w * (kp * (obs[i, O_P] - obs[j, O_P]) + kv * (obs[i, O_VE] - obs[j, O_VE]))
    return u


def pack(c: ConsensusParams, ctx=None) -> np.ndarray:
    """The row ``ROW`` of the ``[consensus]`` gains, in SI (:meth:`~ConsensusParams.si_gains`)."""
    return np.array([CODE, *c.si_gains()], dtype=float)


def spacing(c: ConsensusParams, controller: ControllerParams) -> SpacingPolicy:
    """The spacing policy of eq. (1): ``d + h v`` centre of gravity to centre of gravity.

    The law regulates the engine's errors p^i, v^i, so its policy is the engine's:
    ``controller.standstill_spacing_m`` and ``controller.time_headway_s``.
    """
    return SpacingPolicy(controller.standstill_spacing_m, controller.time_headway_s, "cg")


def warning_response(c: ConsensusParams) -> str | None:
    """The paper's add-on (eq. (4)); None when both add-on gains are 0."""
    if c.delta_cp == 0.0 and c.delta_cv == 0.0:
        return None
    return (
        f"the event-triggered add-on of eq. (4): gains + Delta c^p = {c.delta_cp:g}, "
        f"Delta c^v = {c.delta_cv:g} ({c.gain_unit}) until standstill"
    )


LAW = ControlLaw(
    name="consensus",
    kernel=consensus_law,
    pack=pack,
    params=ConsensusParams,
    acts_before_informed=False,
    uses_trigger=True,
    description="the paper's second-order consensus law with the event-triggered add-on, "
    "eqs. (1)/(4); gains in [consensus]",
    reference="Mamduhi et al., eqs. (1), (4)",
    builtin_code=CODE,
    spacing=spacing,
    warning_response=warning_response,
)
