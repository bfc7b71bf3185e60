"""A stand-in for the vehicle kernel's block step (issue 20), private to the engine.

The block API the engine steps (:mod:`v2xsafety.experiments.engine`), with exactly the
signatures of the vehicle kernel's block step, implemented lane by lane on today's row
kernels (:func:`v2xsafety.vehicle.kernels.vehicle_step_row`,
:func:`~v2xsafety.vehicle.kernels.init_state_row`), so that an engine written against it
is bit-identical to the row engine:

``BS``
    lanes (scenarios) per block.
``NPL``
    scalar parameter columns per lane (``vk.P_TAB``: the tabulated Magic Formula is read
    from ``vp`` itself).
``st`` : float64[NS * BS]
    one vehicle in each of BS scenarios, field ``c`` (the ``vk.S_*`` columns) of lane
    ``j`` at ``st[c * BS + j]``.

The lane view of a block, ``st.reshape((NS, BS)).T``, is a (BS, NS) array whose row j is
lane j, so the row kernels run on it in place (the same arithmetic as on an AoS row).
"""

from __future__ import annotations

import numba as nb

from v2xsafety.vehicle import kernels as vk

__all__ = ["BS", "NPL", "lane_params", "init_lanes", "step_block"]

BS = 32  #: lanes per block
NPL = vk.P_TAB  #: scalar parameter columns per lane

_jit = nb.njit(cache=True, fastmath=False, nogil=True, error_model="numpy")


@_jit
def lane_params(pl, vp, krow):
    """Gather the scalar parameters of each lane: ``pl[c * BS + j] = vp[krow[j], c]``.

    Parameters
    ----------
    pl : float64[NPL * BS]
        Filled in place.
    vp : float64[U, NP]
        Packed vehicle parameter rows (:func:`v2xsafety.vehicle.pack_vehicle_params`).
    krow : int64[BS]
        The parameter row of each lane.
    """
    for c in range(NPL):
        for j in range(BS):
            pl[c * BS + j] = vp[krow[j], c]


@_jit
def init_lanes(st, v0, pl):
    """Every lane j rolling freely at ``v0[j]`` [m/s] at x = 0 (as ``vk.init_state_row``).

    Parameters
    ----------
    st : float64[NS * BS]
        The block, filled in place.
    v0 : float64[BS]
        Initial speeds [m/s].
    pl : float64[NPL * BS]
        The lanes' scalar parameters (:func:`lane_params`).
    """
    lanes = st.reshape((vk.NS, BS)).T
    par = pl.reshape((NPL, BS)).T
    for j in range(BS):
        vk.init_state_row(lanes, j, v0[j], par, j)


@_jit
def step_block(st, pl, vp, krow, a_req, dt, live):
    """Advance every live lane of one block by one step ``dt`` [s] in place.

    Parameters
    ----------
    st : float64[NS * BS]
        The block (module docstring).
    pl : float64[NPL * BS]
        The lanes' scalar parameters (:func:`lane_params`; the stand-in reads ``vp``).
    vp : float64[U, NP]
        Packed vehicle parameter rows.
    krow : int64[BS]
        The parameter row of each lane.
    a_req : float64[BS]
        Requested accelerations [m/s^2] (``<= vk.FULL_BRAKE_MPS2``: full braking).
    dt : float
        Time step [s].
    live : bool[BS]
        Lanes with ``live[j]`` False are left bit for bit untouched.
    """
    _step_lanes(st.reshape((vk.NS, BS)).T, vp, krow, a_req, dt, live)


@_jit
def _step_lanes(lanes, vp, krow, a_req, dt, live):
    """:func:`step_block` on the lane view (an argument, so numba's reference-count
    pruning leaves the inlined row step free of reference counting)."""
    for j in range(BS):
        if live[j]:
            vk.vehicle_step_row(lanes, j, a_req[j], vp, krow[j], dt)
