"""Numba kernels of the longitudinal braking model (docs/model.md, section 1).

The public face of the vehicle kernels; the work is split by what it does:

* :mod:`.layout`: the columns ``S_*`` of a state, ``P_*`` of a parameter row, ``M_*`` of
  the batch metrics, the ABS phase codes and the numerical constants;
* :mod:`.tyre`: the tyre curves (1.5), (1.6)-(1.6c);
* :mod:`.block`: the step of a block of ``BS`` vehicles at once (structure of arrays,
  :func:`step_block`), the one implementation of the step;
* here: the row API on ``state[n_rows, NS]`` (one row per vehicle, a thin wrapper over
  one lane of a block) and the batch drivers :func:`brake_batch`,
  :func:`brake_batch_serial`, :func:`brake_trace` (blocks of ``BS`` stops).

``vp[n_rows, NP]`` holds one row of parameters per vehicle, built by
:func:`v2xsafety.vehicle.pack_vehicle_params`.  ``a_req <= FULL_BRAKE_MPS2`` (e.g.
``-numpy.inf``) means *full braking*: maximal brake torque on both axles (still modulated
by the ABS).
"""

from __future__ import annotations

import numba as nb
import numpy as np

from v2xsafety.vehicle.block import (  # noqa: F401  (re-exported)
    BS,
    NPL,
    NW,
    block_flags,
    init_lanes,
    lane_params,
    param_column,
    prepare_lanes,
    step_block,
    step_block_ws,
    step_lanes,
    step_prepared,
)
from v2xsafety.vehicle.layout import (  # noqa: F401  (re-exported)
    _JAC_EPS,
    _KAPPA_EPS,
    _OMEGA_EPS,
    _SCALE_MIN,
    ABS_APPLY,
    ABS_HOLD,
    ABS_HOLD_HIGH,
    ABS_HOLD_LOW,
    ABS_OFF,
    ABS_RELEASE,
    ABS_STEP,
    CAP_TOL,
    FULL_BRAKE_MPS2,
    L_EXACT_D,
    L_EXACT_P,
    L_MU1,
    LOCK_SLIP,
    M_ABS_S,
    M_AVG_DECEL,
    M_DIST,
    M_LOCK_S,
    M_MAX_DECEL,
    M_MFDD,
    M_SLIP_F,
    M_SLIP_R,
    M_STEPS,
    M_STOPPED,
    M_TIME,
    MAX_SUBSTEPS,
    N_TAB,
    NM,
    NP,
    NS,
    P_ABS_A_END,
    P_ABS_BOSCH,
    P_ABS_CUTOFF,
    P_ABS_ON,
    P_ABS_REL_RATE,
    P_ACCEL_CAP,
    P_AD_MH_L,
    P_AW_MINUS,
    P_AW_PLUS,
    P_AW_PLUS_HI,
    P_C_PITCH,
    P_DRAG,
    P_EBD_KEEP,
    P_EBD_ON,
    P_EPS_AD,
    P_EXACT_D,
    P_EXACT_P,
    P_FZ0_F,
    P_FZ_NOM,
    P_H,
    P_H_MAX,
    P_HOLD_LOW,
    P_INV_IY,
    P_INV_JF,
    P_INV_JR,
    P_INV_L,
    P_INV_M,
    P_INV_TAU_D,
    P_INV_TAU_P,
    P_JF,
    P_JR,
    P_K_PITCH,
    P_KAPPA_PEAK,
    P_LF,
    P_LOAD_DEP,
    P_MASS,
    P_MEFF,
    P_MF_B,
    P_MF_C,
    P_MF_D,
    P_MF_E,
    P_MH_L,
    P_MH_PITCH,
    P_PAC,
    P_PAC_FZ0,
    P_PCX,
    P_PDX1,
    P_PDX2,
    P_PEX1,
    P_PEX2,
    P_PEX3,
    P_PEX4,
    P_PHX1,
    P_PHX2,
    P_PITCH_ON,
    P_PKX1,
    P_PKX2,
    P_PKX2R,
    P_PKX3,
    P_POWER,
    P_PVX1,
    P_PVX2,
    P_RE,
    P_REAPPLY_RATE,
    P_ROLL,
    P_SHARE_F,
    P_SLIP_L1,
    P_SLIP_REAPPLY,
    P_SLIP_REL,
    P_STEP_ON,
    P_STEP_PERIOD,
    P_STEP_RATE,
    P_TAB,
    P_TAU_D,
    P_TAU_P,
    P_TB_MAX_F,
    P_TB_MAX_R,
    P_TB_RATE,
    P_TC_ON,
    P_TD_MAX,
    P_WHEEL_V_MAX,
    P_WHEELBASE,
    S_A,
    S_ABS_F,
    S_ABS_R,
    S_ABS_T_F,
    S_ABS_T_R,
    S_AW_F,
    S_AW_R,
    S_FX_F,
    S_FX_R,
    S_FZ_F,
    S_FZ_R,
    S_KAPPA_F,
    S_KAPPA_R,
    S_OMEGA_F,
    S_OMEGA_R,
    S_PITCH,
    S_PITCH_RATE,
    S_TB_F,
    S_TB_R,
    S_TD,
    S_V,
    S_X,
    STATE_NAMES,
    TC_CUT,
    V_MOVING,
    G,
)
from v2xsafety.vehicle.tyre import (  # noqa: F401  (re-exported)
    load_scales,
    magic_formula,
    mf_table,
    pac_mu,
    slip_ratio,
    tyre_mu,
)

_jit = nb.njit(cache=True, fastmath=False, nogil=True, error_model="numpy")


@_jit
def init_state(state, i, v0, vp):
    """Row ``i`` rolling freely at speed ``v0`` [m/s] at x = 0, brakes released.

    Loads are static, slip zero, ABS off, the body level (theta = d theta / dt = 0: the
    steady state of the pitch mode (1.3b) at a = 0); the caller may then set
    ``state[i, S_X]``.
    """
    init_state_row(state, i, v0, vp, i)


@_jit
def init_state_row(state, i, v0, vp, k):
    """:func:`init_state` with the parameters in row ``k`` of ``vp``
    (the same arithmetic as :func:`init_lanes`)."""
    for c in range(NS):
        state[i, c] = 0.0
    if v0 < 0.0:
        v0 = 0.0
    r_e = vp[k, P_RE]
    state[i, S_V] = v0
    state[i, S_OMEGA_F] = v0 / r_e
    state[i, S_OMEGA_R] = v0 / r_e
    m = vp[k, P_MASS]
    lw = vp[k, P_WHEELBASE]
    lf = vp[k, P_LF]
    state[i, S_FZ_F] = m * G * (lw - lf) / lw
    state[i, S_FZ_R] = m * G * lf / lw


@_jit
def vehicle_step_row(state, i, a_req, vp, k, dt):
    """Advance vehicle row ``i`` by one step ``dt`` [s] in place.

    Parameters
    ----------
    state : ndarray, shape (n, NS)
        Vehicle states; row ``i`` is updated.
    i : int
        State row.
    a_req : float
        Requested longitudinal acceleration [m/s^2]: negative brakes, positive
        drives; ``a_req <= FULL_BRAKE_MPS2`` (e.g. ``-inf``) is full braking.
    vp : ndarray, shape (m, NP)
        Vehicle parameters (:func:`v2xsafety.vehicle.pack_vehicle_params`).
    k : int
        Parameter row of the vehicle (identical vehicles may share one row).
    dt : float
        Time step [s]; must not exceed ``P_TAU_P`` or ``P_TAU_D``.

    Notes
    -----
    One lane of a block step (:func:`step_block`): the row is copied into lane 0 of a
    block, stepped, and copied back (a block's buffers per call: meant for tests and
    single vehicles; batches step blocks).  When ``dt`` exceeds the internal step
    ``h_max = vp[k, P_H_MAX]`` the step is made of ``n = ceil(dt / h_max)`` equal
    internal steps (1.11b).
    """
    buf = np.empty((NS + NPL + NW + 1) * BS)
    st = buf[: NS * BS]
    pl = buf[NS * BS : (NS + NPL) * BS]
    ws = buf[(NS + NPL) * BS : (NS + NPL + NW) * BS]
    ab = buf[(NS + NPL + NW) * BS :]
    krow = np.empty(BS, np.int64)
    live = np.zeros(BS, np.bool_)
    for c in range(NS):
        st[c * BS] = state[i, c]
    for c in range(NPL):
        pl[c * BS] = vp[k, param_column(c)]
    krow[0] = k
    ab[0] = a_req
    live[0] = True
    any_ld, any_bosch, any_exact = block_flags(pl, live, 1)
    step_lanes(st, pl, vp, krow, ab, dt, live, ws, 1, any_ld, any_bosch, any_exact)
    for c in range(NS):
        state[i, c] = st[c * BS]


@_jit
def vehicle_step(state, i, a_req, vp, dt):
    """:func:`vehicle_step_row` with the parameters in row ``i`` of ``vp`` (one row per vehicle)."""
    vehicle_step_row(state, i, a_req, vp, i, dt)


@_jit
def _run_block(vp, stride, i0, v0, a_req, dt, max_steps, out, trace, every):
    """The straight-line stops ``i0 .. i0 + BS - 1`` (fewer at the batch's end) as one
    block: metrics into ``out[i]``, optional trace rows of the block's only stop.

    Parameter row ``i * stride`` per stop.  Each lane's accumulators follow exactly the
    arithmetic of a stop stepped alone; a lane stops being live when it stops or reaches
    ``max_steps`` (it is then left untouched).  Returns the trace rows written (``trace``
    may have 0 rows; it is recorded only for a block of one stop).
    """
    n = v0.shape[0]
    nl = n - i0 if n - i0 < BS else BS
    st = np.zeros(NS * BS)
    pl = np.zeros(NPL * BS)
    ws = np.zeros(NW * BS)
    krow = np.zeros(BS, np.int64)
    ab = np.zeros(BS)
    v0b = np.zeros(BS)
    for j in range(BS):
        jj = i0 + (j if j < nl else nl - 1)  # padding lanes: a copy of the last, never live
        krow[j] = jj * stride
        ab[j] = a_req[jj]
        v0b[j] = v0[jj]
    lane_params(pl, vp, krow)
    init_lanes(st, v0b, pl)
    live = np.zeros(BS, np.bool_)
    stopped = np.zeros(BS, np.bool_)
    steps = np.zeros(BS, np.int64)
    abs_steps = np.zeros(BS, np.int64)
    lock_steps = np.zeros(BS, np.int64)
    x_b = np.full(BS, -1.0)
    x_e = np.full(BS, -1.0)
    max_decel = np.zeros(BS)
    slip_f = np.zeros(BS)
    slip_r = np.zeros(BS)
    v_b = np.zeros(BS)
    v_e = np.zeros(BS)
    x_old = np.zeros(BS)
    v_old = np.zeros(BS)
    hits = np.zeros(BS, np.int64)
    nlive = 0
    for j in range(nl):
        v_s = st[S_V * BS + j]
        v0b[j] = v_s
        v_b[j] = 0.8 * v_s
        v_e[j] = 0.1 * v_s
        stopped[j] = v_s <= 0.0
        live[j] = (not stopped[j]) and max_steps > 0
        nlive += live[j]
    any_ld, any_bosch, any_exact = block_flags(pl, live, nl)
    n_tr = 0
    n_keep = trace.shape[0] if nl == 1 else 0
    if n_keep > 0:
        trace[0, 0] = 0.0
        for c in range(NS):
            trace[0, c + 1] = st[c * BS]
        n_tr = 1
    # the internal steps of dt, once per run (the lanes only leave ``live``)
    nmax = prepare_lanes(pl, ws, dt, live, nl, any_exact)
    for j in range(nl):
        x_old[j] = st[S_X * BS + j]
        v_old[j] = st[S_V * BS + j]
    x_cur = np.zeros(BS)
    v_cur = np.zeros(BS)
    while nlive > 0:
        step_prepared(st, pl, vp, krow, ab, live, ws, nl, nmax, any_ld, any_bosch)
        nlive = 0
        n_hits = 0
        for j in range(nl):
            lv = live[j]
            steps[j] += 1 if lv else 0
            v = st[S_V * BS + j]
            x = st[S_X * BS + j]
            x_cur[j] = x
            v_cur[j] = v
            hit_b = lv & (v <= v_b[j]) & (x_b[j] < 0.0)
            hit_e = lv & (v <= v_e[j]) & (x_e[j] < 0.0)
            hits[j] = (1 if hit_b else 0) + (2 if hit_e else 0)
            n_hits += 1 if (hit_b | hit_e) else 0
            dec = -st[S_A * BS + j]
            max_decel[j] = dec if (lv & (dec > max_decel[j])) else max_decel[j]
            on = (st[S_ABS_F * BS + j] != ABS_OFF) | (st[S_ABS_R * BS + j] != ABS_OFF)
            abs_steps[j] += 1 if (lv & on) else 0
            mov = lv & (v > V_MOVING)
            sf = abs(st[S_KAPPA_F * BS + j])
            sr = abs(st[S_KAPPA_R * BS + j])
            slip_f[j] = sf if (mov & (sf > slip_f[j])) else slip_f[j]
            slip_r[j] = sr if (mov & (sr > slip_r[j])) else slip_r[j]
            lock_steps[j] += 1 if (mov & ((sf >= LOCK_SLIP) | (sr >= LOCK_SLIP))) else 0
            stop_now = lv & (not (v > V_MOVING)) & (v <= 0.0)
            stopped[j] = stopped[j] | stop_now
            live[j] = lv & (not stop_now) & (steps[j] < max_steps)
            nlive += live[j]
        if n_hits > 0:  # the MFDD window's ends (once per stop: out of the vectorized loop)
            for j in range(nl):
                v = st[S_V * BS + j]
                x = st[S_X * BS + j]
                xo = x_old[j]
                vo = v_old[j]
                if hits[j] & 1:
                    x_b[j] = xo + (x - xo) * (vo - v_b[j]) / (vo - v)
                if hits[j] & 2:
                    x_e[j] = xo + (x - xo) * (vo - v_e[j]) / (vo - v)
        x_old, x_cur = x_cur, x_old  # this step's state is the next step's start
        v_old, v_cur = v_cur, v_old
        if n_tr < n_keep and (steps[0] % every == 0 or stopped[0]):
            trace[n_tr, 0] = steps[0] * dt
            for c in range(NS):
                trace[n_tr, c + 1] = st[c * BS]
            n_tr += 1
    for j in range(nl):
        i = i0 + j
        xs = st[S_X * BS + j]
        out[i, M_DIST] = xs
        out[i, M_TIME] = steps[j] * dt
        out[i, M_MAX_DECEL] = max_decel[j]
        vb = v_b[j]
        ve = v_e[j]
        if x_e[j] > x_b[j] >= 0.0:
            out[i, M_MFDD] = (vb * vb - ve * ve) / (2.0 * (x_e[j] - x_b[j]))
        else:
            out[i, M_MFDD] = np.nan
        if stopped[j] and xs > 0.0:
            out[i, M_AVG_DECEL] = v0b[j] * v0b[j] / (2.0 * xs)
        else:
            out[i, M_AVG_DECEL] = np.nan
        out[i, M_SLIP_F] = slip_f[j]
        out[i, M_SLIP_R] = slip_r[j]
        out[i, M_ABS_S] = abs_steps[j] * dt
        out[i, M_LOCK_S] = lock_steps[j] * dt
        out[i, M_STOPPED] = 1.0 if stopped[j] else 0.0
        out[i, M_STEPS] = steps[j]
    return n_tr


@nb.njit(cache=True, parallel=True, nogil=True, error_model="numpy")
def brake_batch(vp, v0, a_req, dt, max_steps, out):
    """Independent straight-line stops, one per row, in parallel over blocks of ``BS``.

    Parameters
    ----------
    vp : ndarray, shape (n, NP) or (1, NP)
        Parameter rows, one per stop, or one row shared by all (identical vehicles:
        far less memory traffic).
    v0 : ndarray, shape (n,)
        Initial speeds [m/s].
    a_req : ndarray, shape (n,)
        Requested accelerations [m/s^2] (``-inf``: full braking).
    dt : float
        Time step [s].
    max_steps : int
        Step budget per row.
    out : ndarray, shape (n, NM)
        Metrics ``M_*`` per row (written).

    Notes
    -----
    Stops never interact (the lanes of a block are independent, no reductions across
    them) and each stop runs the same operations whichever block or thread takes it, so
    every stop's result is bit-identical whatever the batch size or thread count.
    """
    n = v0.shape[0]
    stride = 0 if vp.shape[0] == 1 else 1  # 0: one parameter row shared by all stops
    no_trace = np.zeros((0, NS + 1))
    n_blocks = (n + BS - 1) // BS
    for b_ in nb.prange(n_blocks):
        # an int64 index, as the serial callers pass: the parfor's own index type would make
        # numba compile _run_block a second time (bench_compile.py)
        b = np.int64(b_)
        _run_block(vp, stride, b * BS, v0, a_req, dt, max_steps, out, no_trace, 1)


@_jit
def brake_batch_serial(vp, v0, a_req, dt, max_steps, out):
    """:func:`brake_batch` on the calling thread (small batches: no pool wake-up)."""
    n = v0.shape[0]
    stride = 0 if vp.shape[0] == 1 else 1
    no_trace = np.zeros((0, NS + 1))
    for b in range((n + BS - 1) // BS):
        _run_block(vp, stride, b * BS, v0, a_req, dt, max_steps, out, no_trace, 1)


@_jit
def brake_trace(vp, v0, a_req, dt, max_steps, every, out, trace):
    """One stop of row 0 of ``vp``, recording every ``every``-th step into ``trace``.

    ``trace[:, 0]`` is time [s], ``trace[:, 1:]`` the state columns; ``out`` has
    shape (1, NM).  Returns the number of trace rows written (the first is
    t = 0, the last the stop).
    """
    v0a = np.full(1, v0)
    aa = np.full(1, a_req)
    return _run_block(vp, 0, 0, v0a, aa, dt, max_steps, out, trace, every)
