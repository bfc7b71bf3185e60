"""The engine's steps on the lanes of one block: what the time loop of
:mod:`v2xsafety.experiments.engine.loop` calls, named by what each does.

Layout (docs/model.md, "The engine's block layout"): vehicle i's state is the lane
block ``st[i]`` (field c of lane j at ``st[i, c * BS + j]``) and every per-vehicle
quantity is an (N, BS) array, lanes innermost.

Two kinds of step:

* every ``dt``, on the whole block: :func:`count_contacts` and
  :func:`accumulate_metrics`, inlined into the loop (numba's IR inlining: no call, no
  reference counts) and written as selects over the lanes, so they vectorize;
* rarely, lane by lane: the impacts (:func:`contacts`, only when bumpers meet), the
  trace samples (:func:`trace_sample`), the end of a lane's scenario
  (:func:`retire_lanes`, once per controller step), the block's set-up and its final
  metrics: plain compiled functions, each compiled once, so the loop stays small (its
  compile time grows faster than its length).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from v2xsafety.control.laws.base import (
    O_A,
    O_GAP,
    O_LEN,
    O_MEM,
    O_P,
    O_T,
    O_U,
    O_V,
    O_VE,
    O_X,
)
from v2xsafety.control.spacing import spacing_errors
from v2xsafety.experiments.engine.layout import (
    _PENDING_OVERLAP_M,
    _STOP_SPEED,
    A_ABS,
    A_COLL,
    A_DECEL,
    A_MINGAP,
    A_SLIPF,
    A_SLIPR,
    A_TCOLL,
    A_TCROSS,
    A_VIMP,
    ACC_COLS,
    ACC_START,
    M_DELAY,
    M_DVIMP,
    M_FINGAP,
    M_MINGAP,
    M_NIMP,
    M_REQ,
    M_SDIST,
    M_STOPPED,
    M_TBRAKE,
    M_TSTOP,
    NACC,
    NCH,
    SLIP_MIN_SPEED,
)
from v2xsafety.rng import STREAM_NOISE, key
from v2xsafety.vehicle import kernels as vk
from v2xsafety.vehicle.contact import resolve_contacts_lane
from v2xsafety.vehicle.kernels import BS, init_lanes, lane_params

__all__ = ["limit_request"]

_ACC_COL = np.array(ACC_COLS, dtype=np.int64)
_ACC_START = np.array(ACC_START)
#: the state field of each trace channel, -1 for the channels that are not one
#: (requested_accel_mps2, theta, full_braking)
_TRACE_FIELD = np.array(
    [vk.S_X, vk.S_V, vk.S_A, -1, vk.S_KAPPA_F, vk.S_KAPPA_R, vk.S_OMEGA_F, vk.S_OMEGA_R,
     vk.S_TB_F, vk.S_TB_R, vk.S_ABS_F, vk.S_ABS_R, -1, -1, vk.S_FZ_F, vk.S_FZ_R, vk.S_PITCH],
    dtype=np.int64,
)  # fmt: skip


@njit(cache=True, inline="always")
def limit_request(u, brake_only, informed):
    """The limits on any law's requested acceleration [m/s^2], in one place.

    With ``brake_only`` (controller.brake_only_after_warning), once the vehicle is
    informed of the danger, at most 0.  At the bottom a request at or below
    ``FULL_BRAKE_MPS2`` means full braking, which the brakes, ABS and tyres limit
    physically.  The ceiling of ISO 15622 (controller.max_accel_mps2) is a limit on the
    acceleration the vehicle *achieves*, so the powertrain applies it
    (:mod:`v2xsafety.vehicle.kernels`, ``P_ACCEL_CAP``, eq. (1.8)): the law's request is
    kept as written (the paper's law asks +5.3 m/s^2 for about 0.1 s in Case 1, which the
    0.3 s powertrain lag turns into +0.8 m/s^2), and no law drives a vehicle faster than
    the ceiling however much it asks (+36 m/s^2 from a 40 m gap in Case 2).
    """
    if brake_only and informed and u > 0.0:
        u = 0.0
    return u


@njit(cache=True, inline="always")
def _write_trace(trace, b, s, st, j, n, u_ctrl, theta):
    """Trace sample ``s`` of run ``b`` from lane ``j`` of its block (every vehicle)."""
    for i in range(n):
        row = st[i]
        tr = trace[b, i, s]
        for c in range(NCH):
            f = _TRACE_FIELD[c]
            if f >= 0:
                tr[c] = row[f * BS + j]
        full = u_ctrl[i, j] <= vk.FULL_BRAKE_MPS2  # as the vehicle kernel reads a_req
        tr[3] = np.nan if full else u_ctrl[i, j]
        tr[12] = theta[i, j]
        tr[13] = 1.0 if full else 0.0


@njit(cache=True, inline="always")
def _observe(obs, st, j, n, lengths, d, h, p, v, u_prev, t):
    """Fill the observation rows of the scenario in lane ``j`` (columns O_* of
    control.laws.base); ``obs`` is that lane's own (N, N_OBS) array.

    The law's memory cells (``O_MEM`` on) are left as the law wrote them.
    """
    for i in range(n):
        obs[i, O_T] = t
        obs[i, O_X] = st[i, vk.S_X * BS + j]
        obs[i, O_V] = st[i, vk.S_V * BS + j]
        obs[i, O_A] = st[i, vk.S_A * BS + j]
        obs[i, O_U] = u_prev[i, j]
        obs[i, O_LEN] = lengths[i]
        if i == 0:
            obs[i, O_GAP] = np.inf
        else:
            gap_len = 0.5 * (lengths[i - 1] + lengths[i])
            obs[i, O_GAP] = st[i - 1, vk.S_X * BS + j] - st[i, vk.S_X * BS + j] - gap_len
        p[i] = obs[i, O_X]
        v[i] = obs[i, O_V]
    spacing_errors(p, v, d, h, p, v)  # in place: x -> p^i, v -> v^i (eq. (1))
    for i in range(n):
        obs[i, O_P] = p[i]
        obs[i, O_VE] = v[i]


# ----------------------------------------------------------------------------- set-up
@njit(cache=True)
def load_block(st, pl, krow, state, vp, vrow, b0, nl):
    """Fill the block from the batch: lanes ``0 .. nl - 1`` hold runs ``b0 ..``.

    ``st`` (N, NS * BS) takes each run's vehicle rows ``state[(b0 + j) * N + i]``; the
    padding lanes stand still and are never live.  ``pl`` (N, NPL * BS) and ``krow``
    (N, BS) are each vehicle's parameters (:func:`v2xsafety.vehicle.kernels.lane_params`).
    """
    n = st.shape[0]
    v_pad = np.zeros(BS)
    for i in range(n):
        for j in range(BS):
            krow[i, j] = vrow[i]
        lane_params(pl[i], vp, krow[i])
        init_lanes(st[i], v_pad, pl[i])  # padding lanes: standing still, never live
    for j in range(nl):
        r0 = (b0 + j) * n
        for i in range(n):
            for c in range(vk.NS):
                st[i, c * BS + j] = state[r0 + i, c]


@njit(cache=True)
def start_lanes(live, traced, t_lead0, keys, out, acc, b0, nl, n_trace, lead_start,
                danger_k, ts, seed, scen_ids):  # fmt: skip
    """Mark lanes ``0 .. nl - 1`` live (and traced when their run is among the first
    ``n_trace``), set each lane's lead clock origin [s], noise keys, the metrics that
    start at NaN or 0, and the accumulators ``acc`` (NACC, N, BS) at their start values;
    returns the number of traced lanes."""
    n = keys.shape[0]
    for q in range(NACC):
        for i in range(n):
            for j in range(BS):
                acc[q, i, j] = _ACC_START[q]
    n_traced = 0
    for j in range(nl):
        live[j] = True
        traced[j] = b0 + j < n_trace
        t_lead0[j] = 0.0 if lead_start else danger_k[b0 + j] * ts
        n_traced += 1 if traced[j] else 0
    for j in range(nl):
        b = b0 + j
        for i in range(n):
            keys[i, j] = key(seed, scen_ids[b], i, STREAM_NOISE)
            out[b, i, M_DELAY] = np.nan  # filled in by the Python shell
            out[b, i, M_REQ] = 0.0
            out[b, i, M_SDIST] = np.nan
            out[b, i, M_TSTOP] = np.nan
            out[b, i, M_TBRAKE] = np.nan
    return n_traced


# ----------------------------------------------------------------------------- every dt
@njit(cache=True, inline="always")
def count_contacts(st, live, n, gap_len):
    """The number of (vehicle, live lane) pairs whose bumpers meet (gap <= 0): a select
    reduction over the block, so that the rare lanes in contact are handled apart."""
    n_contact = 0
    for i in range(1, n):
        gl = gap_len[i]
        for j in range(BS):
            gap = st[i - 1, vk.S_X * BS + j] - st[i, vk.S_X * BS + j] - gl
            n_contact += live[j] & (gap <= 0.0)
    return n_contact


@njit(cache=True, inline="always")
def accumulate_metrics(st, live, n, gap_len, dt, tt, acc):
    """The per-step metrics of every live lane at time ``tt`` [s], one select loop over
    the lanes per accumulator: the largest slips (above ``SLIP_MIN_SPEED``) and
    deceleration, the time with an ABS active, the least bumper gap and the first time
    the position trajectories cross (a CG reaches its predecessor's)."""
    for i in range(n):
        for j in range(BS):
            kf = abs(st[i, vk.S_KAPPA_F * BS + j])
            upd = live[j] & (st[i, vk.S_V * BS + j] >= SLIP_MIN_SPEED)
            acc[A_SLIPF, i, j] = kf if upd & (kf > acc[A_SLIPF, i, j]) else acc[A_SLIPF, i, j]
        for j in range(BS):
            kr = abs(st[i, vk.S_KAPPA_R * BS + j])
            upd = live[j] & (st[i, vk.S_V * BS + j] >= SLIP_MIN_SPEED)
            acc[A_SLIPR, i, j] = kr if upd & (kr > acc[A_SLIPR, i, j]) else acc[A_SLIPR, i, j]
        for j in range(BS):
            dec = -st[i, vk.S_A * BS + j]
            acc[A_DECEL, i, j] = dec if live[j] & (dec > acc[A_DECEL, i, j]) else acc[A_DECEL, i, j]
        for j in range(BS):
            on = (st[i, vk.S_ABS_F * BS + j] != 0.0) | (st[i, vk.S_ABS_R * BS + j] != 0.0)
            acc[A_ABS, i, j] = acc[A_ABS, i, j] + dt if live[j] & on else acc[A_ABS, i, j]
    for i in range(1, n):
        gl = gap_len[i]
        for j in range(BS):
            gap = st[i - 1, vk.S_X * BS + j] - st[i, vk.S_X * BS + j] - gl
            low = live[j] & (gap < acc[A_MINGAP, i, j])
            acc[A_MINGAP, i, j] = gap if low else acc[A_MINGAP, i, j]
        for j in range(BS):
            gap = st[i - 1, vk.S_X * BS + j] - st[i, vk.S_X * BS + j] - gl
            cross = live[j] & (gap + gl <= 0.0) & np.isnan(acc[A_TCROSS, i, j])
            acc[A_TCROSS, i, j] = tt if cross else acc[A_TCROSS, i, j]


# ----------------------------------------------------------------------------- rarely
@njit(cache=True, inline="always")
def contacts(st, live, n, gap_len, mass, contact, e, count_speed, tt, acc, n_imp, dv_imp):
    """The live lanes whose bumpers meet, lane by lane (called only when some do): each
    vehicle's first contact at ``tt`` [s] (before the impact is resolved: its time and
    closing speed), then, with ``contact``, the impacts resolved in place (eq. (C.2),
    :func:`v2xsafety.vehicle.contact.resolve_contacts_lane`).  Inlined at numba's IR level
    into its C callback (:func:`.callback.contacts_cfunc`), its one caller."""
    for j in range(BS):
        if not live[j]:
            continue
        touching = False
        for i in range(1, n):
            gap = st[i - 1, vk.S_X * BS + j] - st[i, vk.S_X * BS + j] - gap_len[i]
            if gap < 0.0:
                touching = True
            if gap <= 0.0 and acc[A_COLL, i, j] == 0.0:
                acc[A_COLL, i, j] = 1.0
                acc[A_TCOLL, i, j] = tt
                acc[A_VIMP, i, j] = st[i, vk.S_V * BS + j] - st[i - 1, vk.S_V * BS + j]
        if contact and touching:
            resolve_contacts_lane(st, BS, j, n, gap_len, mass, e, count_speed, n_imp[j], dv_imp[j])


@njit(cache=True)
def trace_sample(trace, b0, s, st, nl, n, u_ctrl, theta, live, traced):
    """Trace sample ``s`` (if the trace holds it) of every live, traced lane."""
    if s < trace.shape[2]:
        for j in range(nl):
            if live[j] and traced[j]:
                _write_trace(trace, b0 + j, s, st, j, n, u_ctrl, theta)


@njit(cache=True)
def retire_lanes(st, live, held, traced, t_end, t_now, contact, gap_len, trace, b0, nl,
                 s_next, u_ctrl, theta):  # fmt: skip
    """End the scenarios in which nothing can move any more; returns the live lanes left.

    At the end ``t_now`` [s] of a controller step, a live lane whose every vehicle
    stands still holding its brakes, with no contact pending, stops being live: its
    state and metrics are frozen from here on (a pushed vehicle is not standing, so its
    lane runs on), and its trace is filled from sample ``s_next`` on with that state.
    """
    n = st.shape[0]
    n_live = 0
    for j in range(nl):
        if not live[j]:
            continue
        t_end[j] = t_now
        at_rest = True
        for i in range(n):
            at_rest = at_rest and held[i, j] and st[i, vk.S_V * BS + j] < _STOP_SPEED
            if contact and i > 0:
                gap = st[i - 1, vk.S_X * BS + j] - st[i, vk.S_X * BS + j] - gap_len[i]
                at_rest = at_rest and gap >= -_PENDING_OVERLAP_M
        if at_rest:
            live[j] = False
            if traced[j]:
                for s in range(s_next, trace.shape[2]):
                    _write_trace(trace, b0 + j, s, st, j, n, u_ctrl, theta)
        else:
            n_live += 1
    return n_live


@njit(cache=True)
def final_metrics(out, state, st, b0, nl, gap_len, held, standing, x_brake, t_end,
                  n_imp, dv_imp, acc, memory, obs):  # fmt: skip
    """Each run's final metrics from its lane's accumulators, its final state back into
    its rows of ``state`` and, when ``memory`` has rows (the law publishes events), its
    law memory at its end, ``obs[j, i, O_MEM:]``, into ``memory[b0 + j, i]`` (a lane's
    observation is left as it was when the lane stopped being live): the law's published
    events are read from it afterwards (``ControlLaw.event_times``).  One function for
    the block's end: each compiled function costs a fixed part of a cold start."""
    n = st.shape[0]
    for j in range(nl):
        b = b0 + j
        r0 = b * n
        for i in range(n):
            vx = st[i, vk.S_V * BS + j]
            for q in range(NACC):
                out[b, i, _ACC_COL[q]] = acc[q, i, j]
            out[b, i, M_STOPPED] = 1.0 if vx < _STOP_SPEED else 0.0
            if held[i, j] and not standing[i, j] and out[b, i, M_STOPPED] == 1.0:
                # came to rest again within the last step (the next would have seen it)
                out[b, i, M_SDIST] = st[i, vk.S_X * BS + j] - x_brake[i, j]
                out[b, i, M_TSTOP] = t_end[j]
            if out[b, i, M_STOPPED] == 0.0:  # moving at the end: no last standstill
                out[b, i, M_TSTOP] = np.nan
                out[b, i, M_SDIST] = np.nan
            out[b, i, M_NIMP] = n_imp[j, i]
            out[b, i, M_DVIMP] = dv_imp[j, i] if n_imp[j, i] > 0 else np.nan
            for c in range(vk.NS):
                state[r0 + i, c] = st[i, c * BS + j]
        for i in range(1, n):
            out[b, i, M_FINGAP] = st[i - 1, vk.S_X * BS + j] - st[i, vk.S_X * BS + j] - gap_len[i]
        out[b, 0, M_MINGAP] = np.nan
        out[b, 0, M_FINGAP] = np.nan
    if memory.shape[0] > 0:
        for j in range(nl):
            for i in range(obs.shape[1]):
                for c in range(memory.shape[2]):
                    memory[b0 + j, i, c] = obs[j, i, O_MEM + c]
