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
    _copy_with,
    block_flags,
    init_lanes,
    lane_params,
    needs_full_step,
    param_column,
    prepare_lanes,
    step_block,
    step_block_ws,
    step_lanes,
    step_prepared,
    step_prepared_lite,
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
    One lane of a block step (:func:`step_lanes` on lane 0): the row is copied into lane
    0 of a block, stepped, and copied back (a block's buffers per call: meant for tests
    and single vehicles; batches step blocks).  It calls the very compiled step the engine,
    the brake drivers and the tests' ``step_block`` call (the same argument types, one
    compilation).  When ``dt`` exceeds
    the internal step ``h_max = vp[k, P_H_MAX]`` the step is made of
    ``n = ceil(dt / h_max)`` equal internal steps (1.11b).
    """
    st = np.empty(NS * BS)
    pl = np.empty(NPL * BS)
    krow = np.empty(BS, np.int64)
    ab = np.empty(BS)
    live = np.zeros(BS, np.bool_)
    for c in range(NS):
        st[c * BS] = state[i, c]
    for c in range(NPL):
        pl[c * BS] = vp[k, param_column(c)]
    krow[0] = k
    ab[0] = a_req
    live[0] = True
    nl = np.int64(1)  # lane 0 alone (a run-time int64: the type every caller passes)
    any_ld, any_bosch, any_exact = block_flags(pl, live, nl)
    step_lanes(st, pl, vp, krow, ab, dt, live, np.empty(NW * BS), nl, any_ld, any_bosch, any_exact)
    for c in range(NS):
        state[i, c] = st[c * BS]


@_jit
def vehicle_step(state, i, a_req, vp, dt):
    """:func:`vehicle_step_row` with the parameters in row ``i`` of ``vp`` (one row per vehicle)."""
    vehicle_step_row(state, i, a_req, vp, i, dt)


# ------------------------------------------------------------------- the batch drivers
# One straight-line stop per lane of a block.  The block step is called on the block's
# lanes holding a stop, their number a run-time int64, as the engine, step_block and the
# row API pass theirs: one compilation of the block step serves them all (a literal lane
# count, such as the global BS, would be a type of its own: a second specialisation).


@_jit
def _load_stops(vp, stride, i0, nl, v0, a_req, st, pl, krow, ab, v0b):
    """Lanes ``0 .. nl - 1`` take stops ``i0 ..`` (parameter row ``i * stride``), the
    padding lanes copies of the last; parameters, requests and initial states filled."""
    for j in range(BS):
        jj = i0 + (j if j < nl else nl - 1)
        krow[j] = jj * stride
        ab[j] = a_req[jj]
        v0b[j] = v0[jj]
    lane_params(pl, vp, krow)
    init_lanes(st, v0b, pl)


# the float accumulators of a block of stops, rows of fm[_NFM, BS]
_F_V0 = 0  #: initial speed [m/s]
_F_VB = 1  #: MFDD window: 0.8 v0 and 0.1 v0 [m/s]
_F_VE = 2
_F_XB = 3  #: the window's ends [m] (-1 until reached)
_F_XE = 4
_F_DEC = 5  #: largest deceleration [m/s^2]
_F_SLF = 6  #: largest |slip| front, rear (while moving)
_F_SLR = 7
_F_XO = 8  #: the last step's position [m] and speed [m/s]
_F_VO = 9
_NFM = 10
# the counters, rows of im[_NIM, BS]
_I_STEPS = 0
_I_ABS = 1  #: steps with an ABS active
_I_LOCK = 2  #: steps with a locked wheel (while moving)
_NIM = 3


@_jit
def _start_stops(st, nl, max_steps, fm, im, live, stopped):
    """The accumulators at the start of the stops; returns the number of live lanes."""
    nlive = 0
    for j in range(BS):
        for r in range(_NIM):
            im[r, j] = 0
        for r in range(_NFM):
            fm[r, j] = 0.0
        fm[_F_XB, j] = -1.0
        fm[_F_XE, j] = -1.0
    for j in range(nl):
        v_s = st[S_V * BS + j]
        fm[_F_V0, j] = v_s
        fm[_F_VB, j] = 0.8 * v_s
        fm[_F_VE, j] = 0.1 * v_s
        fm[_F_XO, j] = st[S_X * BS + j]
        fm[_F_VO, j] = v_s
        stopped[j] = v_s <= 0.0
        live[j] = (not stopped[j]) and max_steps > 0
        nlive += live[j]
    return nlive


@nb.njit(cache=True, fastmath=False, nogil=True, error_model="numpy", inline="always")
def _stop_step(st, nl, max_steps, fm, im, live, stopped):
    """The per-step bookkeeping of the stops after a block step (one select loop over the
    lanes): counters, extremes, the MFDD window's ends (interpolated at the step that
    crosses 0.8 v0 and 0.1 v0), a lane's stop; returns the number of live lanes left."""
    nlive = 0
    for j in range(nl):
        lv = live[j]
        im[_I_STEPS, j] += 1 if lv else 0
        v = st[S_V * BS + j]
        x = st[S_X * BS + j]
        xo = fm[_F_XO, j]
        vo = fm[_F_VO, j]
        vb = fm[_F_VB, j]
        ve = fm[_F_VE, j]
        hit_b = lv & (v <= vb) & (fm[_F_XB, j] < 0.0)
        hit_e = lv & (v <= ve) & (fm[_F_XE, j] < 0.0)
        fm[_F_XB, j] = xo + (x - xo) * (vo - vb) / (vo - v) if hit_b else fm[_F_XB, j]
        fm[_F_XE, j] = xo + (x - xo) * (vo - ve) / (vo - v) if hit_e else fm[_F_XE, j]
        fm[_F_XO, j] = x  # this step's state is the next step's start
        fm[_F_VO, j] = v
        dec = -st[S_A * BS + j]
        fm[_F_DEC, j] = dec if (lv & (dec > fm[_F_DEC, j])) else fm[_F_DEC, j]
        on = (st[S_ABS_F * BS + j] != ABS_OFF) | (st[S_ABS_R * BS + j] != ABS_OFF)
        im[_I_ABS, j] += 1 if (lv & on) else 0
        mov = lv & (v > V_MOVING)
        sf = abs(st[S_KAPPA_F * BS + j])
        sr = abs(st[S_KAPPA_R * BS + j])
        fm[_F_SLF, j] = sf if (mov & (sf > fm[_F_SLF, j])) else fm[_F_SLF, j]
        fm[_F_SLR, j] = sr if (mov & (sr > fm[_F_SLR, j])) else fm[_F_SLR, j]
        im[_I_LOCK, j] += 1 if (mov & ((sf >= LOCK_SLIP) | (sr >= LOCK_SLIP))) else 0
        stop_now = lv & (not (v > V_MOVING)) & (v <= 0.0)
        stopped[j] = stopped[j] | stop_now
        live[j] = lv & (not stop_now) & (im[_I_STEPS, j] < max_steps)
        nlive += live[j]
    return nlive


@_jit
def _trace_row(trace, r, t, st):
    """Trace row ``r``: time ``t`` [s] and the state of lane 0."""
    trace[r, 0] = t
    for c in range(NS):
        trace[r, c + 1] = st[c * BS]


@_jit
def _stop_metrics(out, i0, nl, st, dt, fm, im, stopped):
    """The metrics ``M_*`` of stops ``i0 .. i0 + nl - 1`` into ``out`` from their lanes."""
    for j in range(nl):
        i = i0 + j
        xs = st[S_X * BS + j]
        steps = im[_I_STEPS, j]
        out[i, M_DIST] = xs
        out[i, M_TIME] = steps * dt
        out[i, M_MAX_DECEL] = fm[_F_DEC, j]
        vb = fm[_F_VB, j]
        ve = fm[_F_VE, j]
        x_b = fm[_F_XB, j]
        x_e = fm[_F_XE, j]
        if x_e > x_b >= 0.0:
            out[i, M_MFDD] = (vb * vb - ve * ve) / (2.0 * (x_e - x_b))
        else:
            out[i, M_MFDD] = np.nan
        if stopped[j] and xs > 0.0:
            out[i, M_AVG_DECEL] = fm[_F_V0, j] * fm[_F_V0, j] / (2.0 * xs)
        else:
            out[i, M_AVG_DECEL] = np.nan
        out[i, M_SLIP_F] = fm[_F_SLF, j]
        out[i, M_SLIP_R] = fm[_F_SLR, j]
        out[i, M_ABS_S] = im[_I_ABS, j] * dt
        out[i, M_LOCK_S] = im[_I_LOCK, j] * dt
        out[i, M_STOPPED] = 1.0 if stopped[j] else 0.0
        out[i, M_STEPS] = steps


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
    _load_stops(vp, stride, i0, nl, v0, a_req, st, pl, krow, ab, np.zeros(BS))
    live = np.zeros(BS, np.bool_)
    stopped = np.zeros(BS, np.bool_)
    fm = np.empty((_NFM, BS))
    im = np.empty((_NIM, BS), np.int64)
    nlive = _start_stops(st, nl, max_steps, fm, im, live, stopped)
    any_ld, any_bosch, any_exact = block_flags(pl, live, nl)
    n_tr = 0
    n_keep = trace.shape[0] if nl == 1 else 0
    if n_keep > 0:
        _trace_row(trace, 0, 0.0, st)
        n_tr = 1
    # the internal steps of dt, once per run (the lanes only leave ``live``)
    nmax = prepare_lanes(pl, ws, dt, live, nl, any_exact)
    while nlive > 0:
        step_prepared(st, pl, vp, krow, ab, live, ws, nl, nmax, any_ld, any_bosch)
        nlive = _stop_step(st, nl, max_steps, fm, im, live, stopped)
        steps = im[_I_STEPS, 0]
        if n_tr < n_keep and (steps % every == 0 or stopped[0]):
            _trace_row(trace, n_tr, steps * dt, st)
            n_tr += 1
    _stop_metrics(out, i0, nl, st, dt, fm, im, stopped)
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
        _run_block(vp, stride, b * BS, v0, a_req, dt, max_steps, out, no_trace, np.int64(1))


@_jit
def brake_batch_serial(vp, v0, a_req, dt, max_steps, out):
    """:func:`brake_batch` on the calling thread (small batches: no pool wake-up)."""
    n = v0.shape[0]
    stride = 0 if vp.shape[0] == 1 else 1
    no_trace = np.zeros((0, NS + 1))
    for b in range((n + BS - 1) // BS):
        _run_block(vp, stride, b * BS, v0, a_req, dt, max_steps, out, no_trace, np.int64(1))


@_jit
def brake_trace(vp, v0, a_req, dt, max_steps, every, out, trace):
    """One stop of row 0 of ``vp``, recording every ``every``-th step into ``trace``.

    ``trace[:, 0]`` is time [s], ``trace[:, 1:]`` the state columns; ``out`` has
    shape (1, NM).  Returns the number of trace rows written (the first is
    t = 0, the last the stop).
    """
    v0a = np.full(1, v0)
    aa = np.full(1, a_req)
    # int64 stride and offset, as the batch drivers pass theirs (literal zeros would be
    # a second specialisation of _run_block, tests/test_compile_once.py)
    zero = np.int64(0)
    return _run_block(vp, zero, zero, v0a, aa, dt, max_steps, out, trace, np.int64(every))


# ------------------------------------------------ the drivers over the lite block step
# Copies of the drivers above whose block step is step_prepared_lite (block.py): without
# the load-dependent tyre, the Bosch cycle and PAC2002, which a batch of rows that use
# none of them never runs (needs_full_step(vp) False: the default vehicle); braking.py
# picks them per batch, so the brake command of such rows compiles none of those
# features.  The copies are functions of their own (their own cache entries), each with
# the same arithmetic as its original.
_run_block_lite = _jit(
    _copy_with(_run_block.py_func, "_run_block_lite", _run_block.__doc__,
               step_prepared=step_prepared_lite)
)  # fmt: skip
brake_batch_lite = nb.njit(cache=True, parallel=True, nogil=True, error_model="numpy")(
    _copy_with(brake_batch.py_func, "brake_batch_lite", brake_batch.__doc__,
               _run_block=_run_block_lite)
)  # fmt: skip
brake_batch_serial_lite = _jit(
    _copy_with(brake_batch_serial.py_func, "brake_batch_serial_lite",
               brake_batch_serial.__doc__, _run_block=_run_block_lite)
)  # fmt: skip
brake_trace_lite = _jit(
    _copy_with(brake_trace.py_func, "brake_trace_lite", brake_trace.__doc__,
               _run_block=_run_block_lite)
)  # fmt: skip
