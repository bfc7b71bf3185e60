"""The braking model's step on a block of ``BS`` vehicles at once (structure of arrays).

Layout (docs/model.md, "The vehicle kernel in blocks"):

``st[NS * BS]``
    the states of ``BS`` lanes, field ``c`` (the ``S_*`` columns) of lane ``j`` at
    ``st[c * BS + j]``: the lane index innermost, at a distance fixed at compile time;
``pl[NPL * BS]``
    the scalar parameter columns (``P_*`` before the Magic Formula table, then the flags
    after it, ``L_*``) per lane, filled once per block by :func:`lane_params`; the table
    itself is read from ``vp[krow[j]]`` by a separate scalar gather loop.

:func:`step_block` performs, for every lane ``j`` with ``live[j]``, exactly the
floating-point operations of one row step of the same lane (:func:`.kernels.vehicle_step_row`,
the same arithmetic in the same order), so every lane is bit-identical to the row step
(tests/test_vehicle_block.py checks it against a frozen copy of the pre-block row kernel).
Branches of the row step are selects here (``x if c else y``, ``&``, ``|``), so that one
lane's branch does not serialise the block and LLVM vectorizes the lane loops; the
features with transcendental functions (the load dependence (1.6b), PAC2002 (1.6c), the
Magic Formula beyond the table) and the Bosch cycle (1.10b) run only when some lane of the
block uses them.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from v2xsafety.vehicle.layout import (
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
    MAX_SUBSTEPS,
    N_TAB,
    NPL,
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
    P_EXACT_P,
    P_FZ0_F,
    P_FZ_NOM,
    P_H_MAX,
    P_HOLD_LOW,
    P_INV_IY,
    P_INV_JF,
    P_INV_JR,
    P_INV_L,
    P_INV_M,
    P_INV_TAU_D,
    P_INV_TAU_P,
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
    P_PDX2,
    P_PITCH_ON,
    P_PKX2R,
    P_PKX3,
    P_POWER,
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
    TC_CUT,
    G,
)
from v2xsafety.vehicle.tyre import hermite, magic_formula, pac_mu

BS = 32  #: lanes per block (a compile-time constant: fixed distances between fields)

# fields of the work array ws[NW * BS] (field w of lane j at ws[w * BS + j])
W_NF = 0  #: internal steps of this dt, as a float (1.11b)
W_H = 1  #: internal step h = dt / n [s]
W_LD_F = 2  #: lambda_D of the front axle (1.6b)
W_LB_F = 3  #: lambda_B of the front axle
W_LD_R = 4
W_LB_R = 5
W_TREQ_F = 6  #: front brake torque request [N m] (1.8), (1.9b)
W_TREQ_R = 7
W_TD_CMD = 8  #: drive torque command [N m] (1.8)
W_T_EBD = 9  #: EBD cap of the rear torque [N m] (1.9b)
W_F_RES = 10  #: road load [N] (1.4)
W_DF_RES = 11  #: its slope in v [N s/m]
W_PH_F = 12  #: new ABS phase code, front (1.10), (1.10b)
W_PH_R = 13
W_TPH_F = 14  #: the torque law of the phase (ABS_OFF .. ABS_RELEASE), front
W_TPH_R = 15
W_REAPPLY = 16  #: ABS reapply rate of the lane's cycle [N m/s]
W_FREE = 17  #: (unused)
W_KP_F = 18  #: kappa* / lambda_B of the front axle, the guard's bound (1.11c)
W_KP_R = 19
W_RARE = 20  #: 1.0 where the step needs its rare branches (see :func:`_lanes_step`)
W_INV_H = 21  #: 1 / h [1/s]
W_LAG_P = 22  #: the brake lag's share of T_req - T_b applied per internal step (1.9), (1.11b)
W_LAG_D = 23  #: the powertrain lag's share of T_d,cmd - T_d per internal step (1.8), (1.11b)
W_G0 = 24  #: first gathered tyre field; per axle (front, then rear) the fields below
G_T = 0  #: position t in the table interval [-]
G_Y0 = 1  #: mu at the interval's left node
G_M0 = 2  #: its slope times the node spacing
G_Y1 = 3
G_M1 = 4
G_X = 5  #: the table argument (its sign gives mu's sign)
G_MU = 6  #: mu of the formula (1.6) / PAC2002 (1.6c) where the table is not used
G_DMU = 7
G_MODE = 8  #: 0 table, 1 formula (1.6) (times the load factors), 2 PAC2002 (1.6c)
G_J = 9  #: the table interval, as a float
NG = 10
NW = W_G0 + 2 * NG  #: fields of the work array

_jit = nb.njit(cache=True, fastmath=False, nogil=True, error_model="numpy")
# Helpers on scalars only are plain njit functions: LLVM inlines them into the lane loops
# and vectorizes.  Helpers that take arrays, and the step itself (two copies, see
# _lanes_step), are inlined at numba's IR level (a call with array arguments costs
# reference counts and stops the vectorizer); that inlining is most of the compile time.
_inline = nb.njit(cache=True, fastmath=False, nogil=True, error_model="numpy", inline="always")


# ----------------------------------------------------------------------------- set-up
@_jit
def param_column(c):
    """Column of a packed row (``vp``) that per-lane parameter column ``c`` is taken from:
    ``c`` before the table (``P_*``); for the ``L_*``, the flags after the table and the
    table's last node mu(1)."""
    if c < P_TAB:
        return c
    return P_TAB + 2 * N_TAB if c == L_MU1 else c - P_TAB + P_EXACT_P


@_jit
def lane_params(pl, vp, krow):
    """Fill the per-lane parameter block: ``pl[c * BS + j] = vp[krow[j], param_column(c)]``.

    Parameters
    ----------
    pl : ndarray, shape (NPL * BS,)
        Written.
    vp : ndarray, shape (m, NP)
        Packed parameter rows (:func:`v2xsafety.vehicle.pack_vehicle_params`).
    krow : ndarray of int64, shape (BS,)
        Parameter row of each lane.
    """
    for j in range(BS):
        k = krow[j]
        for c in range(NPL):
            pl[c * BS + j] = vp[k, param_column(c)]


@_jit
def init_lanes(st, v0, pl):
    """Every lane ``j`` rolling freely at ``v0[j]`` [m/s] at x = 0, brakes released.

    Exactly :func:`.kernels.init_state_row` per lane (static loads, slip zero, ABS off,
    the body level).
    """
    for c in range(NS):
        for j in range(BS):
            st[c * BS + j] = 0.0
    for j in range(BS):
        v = v0[j]
        if v < 0.0:
            v = 0.0
        r_e = pl[P_RE * BS + j]
        st[S_V * BS + j] = v
        st[S_OMEGA_F * BS + j] = v / r_e
        st[S_OMEGA_R * BS + j] = v / r_e
        m = pl[P_MASS * BS + j]
        lw = pl[P_WHEELBASE * BS + j]
        lf = pl[P_LF * BS + j]
        st[S_FZ_F * BS + j] = m * G * (lw - lf) / lw
        st[S_FZ_R * BS + j] = m * G * lf / lw


@_jit
def block_flags(pl, live, nl):
    """(any live lane with a load-dependent tyre (1.6b), any with the Bosch cycle (1.10b),
    any with an exactly updated lag (1.11b)).

    The features with transcendental functions or long phase machines run only when some
    lane of the block needs them; decided once per block (the flags do not change within
    a run).
    """
    ld = False
    bo = False
    ex = False
    for j in range(nl):
        if live[j]:
            ld |= pl[P_LOAD_DEP * BS + j] >= 0.5
            bo |= pl[P_ABS_BOSCH * BS + j] >= 0.5
            ex |= (pl[L_EXACT_P * BS + j] >= 0.5) | (pl[L_EXACT_D * BS + j] >= 0.5)
    return ld, bo, ex


# ------------------------------------------------------------------ the phase machines
@_jit
def abs_phase_sel(phase, slip, aw, t_req, t_now, active, s_rel, s_re, a_end):
    """Next phase of the slip cycle (1.10), as selects (``phase`` a float code).

    The same decisions as the branches of the row step: ``aw`` is the wheel's
    circumferential acceleration of the last step [m/s^2]; a wheel re-accelerating faster
    than ``a_end`` ends a release (hold) even above ``s_rel``.
    """
    res = phase
    res = ABS_OFF if ((phase == ABS_APPLY) & (t_now >= t_req)) else res
    res = ABS_APPLY if ((phase == ABS_HOLD) & (slip < s_re)) else res
    res = ABS_HOLD if phase == ABS_RELEASE else res
    rec = (aw > a_end) & ((phase == ABS_RELEASE) | (phase == ABS_HOLD))
    res = (ABS_HOLD if rec else ABS_RELEASE) if slip > s_rel else res
    off = (not active) | (t_req <= 0.0)
    return ABS_OFF if off else res


@_jit
def abs_cycle_sel(phase, slip, aw, t_ph, t_req, t_now, active, s_l1, a_m, a_p, a_hi, t_hold):
    """Next phase of the Bosch control cycle (1.10b), as selects (``phase`` a float code).

    ``slip`` is the braking slip, ``aw`` the wheel's circumferential acceleration of the
    last step [m/s^2], ``t_ph`` the time spent in ``phase`` [s]; thresholds -a = -``a_m``,
    +a = ``a_p``, +A = ``a_hi``, lambda_1 = ``s_l1``.
    """
    high = slip > s_l1
    below = aw < -a_m
    # phase 1 (ABS_OFF), build-up
    r_off = ABS_RELEASE if high else (ABS_HOLD if below else ABS_OFF)
    # phase 2 (ABS_HOLD): held on -a until lambda_1
    r_hold = ABS_RELEASE if high else (ABS_OFF if aw >= -a_m else ABS_HOLD)
    # phases 3 and 8 (ABS_RELEASE)
    r_rel = ABS_HOLD_LOW if ((aw >= -a_m) & (slip <= s_l1)) else ABS_RELEASE
    # phase 4 (ABS_HOLD_LOW)
    r_hl = ABS_HOLD_LOW
    r_hl = (ABS_RELEASE if high else ABS_STEP) if t_ph >= t_hold else r_hl
    r_hl = ABS_RELEASE if below else r_hl
    r_hl = ABS_HOLD_HIGH if aw > a_p else r_hl
    r_hl = ABS_APPLY if aw > a_hi else r_hl
    # phases 4 and 6 (ABS_HOLD_HIGH)
    r_hh = ABS_APPLY if aw > a_hi else (ABS_STEP if aw <= a_p else ABS_HOLD_HIGH)
    # phase 5 (ABS_APPLY)
    r_ap = ABS_OFF if t_now >= t_req else (ABS_HOLD_HIGH if aw <= a_hi else ABS_APPLY)
    # phase 7 (ABS_STEP)
    r_st = ABS_RELEASE if (below | high) else (ABS_OFF if t_now >= t_req else ABS_STEP)
    res = r_st
    res = r_ap if phase == ABS_APPLY else res
    res = r_hh if phase == ABS_HOLD_HIGH else res
    res = r_hl if phase == ABS_HOLD_LOW else res
    res = r_rel if phase == ABS_RELEASE else res
    res = r_hold if phase == ABS_HOLD else res
    res = r_off if phase == ABS_OFF else res
    off = (not active) | (t_req <= 0.0)
    return ABS_OFF if off else res


@_jit
def brake_torque_sel(phase, t_now, t_req, t_max, lag, rate, reapply, release, dt):
    """Brake torque after one step of the hydraulics (1.9) under the torque law ``phase``
    (ABS_OFF: the lag, ABS_APPLY, ABS_HOLD, ABS_RELEASE), as selects."""
    dtq = (t_req - t_now) * lag
    lim = rate * dt
    dtq = lim if dtq > lim else (-lim if dtq < -lim else dtq)
    t_off = t_now + dtq
    t_ap = t_now + reapply * dt
    t_ap = (t_req if t_req > t_now else t_now) if t_ap > t_req else t_ap
    t_ho = t_now if t_now < t_req else t_req
    t_re = t_now - release * dt
    t_new = t_re
    t_new = t_ho if phase == ABS_HOLD else t_new
    t_new = t_ap if phase == ABS_APPLY else t_new
    t_new = t_off if phase == ABS_OFF else t_new
    return 0.0 if t_new < 0.0 else (t_max if t_new > t_max else t_new)


@_jit
def rosenbrock(dt, v, wf, wr, r_e, inv_m, inv_jf, inv_jr, td, tb_f, tb_r, fx_f, fx_r,
               f_res, df_res, q_f, q_r):  # fmt: skip
    """The closed-form linearly implicit step (1.11) of (omega_f, omega_r, v).

    ``q_k = F_z,k max(d mu / d kappa, 0) / m_k^2`` carries the tyre-force Jacobian.
    Returns (dv, d omega_f, d omega_r).
    """
    f_wf = (td - tb_f - r_e * fx_f) * inv_jf
    f_wr = (-tb_r - r_e * fx_r) * inv_jr
    f_v = (fx_f + fx_r - f_res) * inv_m
    rwf = r_e * wf
    rwr = r_e * wr
    a_f = r_e * r_e * v * q_f * inv_jf
    b_f = r_e * rwf * q_f * inv_jf
    c_f = r_e * v * q_f * inv_m
    a_r = r_e * r_e * v * q_r * inv_jr
    b_r = r_e * rwr * q_r * inv_jr
    c_r = r_e * v * q_r * inv_m
    dd = (rwf * q_f + rwr * q_r + df_res) * inv_m
    p_f = 1.0 + dt * a_f
    p_r = 1.0 + dt * a_r
    inv_p = 1.0 / (p_f * p_r)
    ip_f = p_r * inv_p
    ip_r = p_f * inv_p
    dt2 = dt * dt
    num = dt * f_v + dt2 * (c_f * f_wf * ip_f + c_r * f_wr * ip_r)
    den = 1.0 + dt * dd - dt2 * (c_f * b_f * ip_f + c_r * b_r * ip_r)
    dv = num / den
    dwf = (dt * f_wf + dt * b_f * dv) * ip_f
    dwr = (dt * f_wr + dt * b_r * dv) * ip_r
    return dv, dwf, dwr


# ------------------------------------------------------------------------ lane loops
@_jit
def _lanes_substeps(pl, ws, dt, live, nl):
    """(1.11b) n = ceil(dt / h_max) internal steps of h = dt / n per lane; returns the
    largest n of the live lanes."""
    nmax = 0.0
    for j in range(nl):
        h_max = pl[P_H_MAX * BS + j]
        nf = np.ceil(dt / h_max)
        nf = MAX_SUBSTEPS if nf > MAX_SUBSTEPS else nf
        nf = nf if dt > h_max else 1.0
        ws[W_NF * BS + j] = nf
        h = dt / nf
        ws[W_H * BS + j] = h
        ws[W_INV_H * BS + j] = 1.0 / h
        ws[W_LAG_P * BS + j] = h * pl[P_INV_TAU_P * BS + j]
        ws[W_LAG_D * BS + j] = 0.0
        nmax = nf if (live[j] & (nf > nmax)) else nmax
    return nmax


@_jit
def _lanes_exact_lags(pl, ws, nl):
    """(1.11b) the lags updated exactly over an internal step: the shares 1 - exp(-h / tau)
    of the brake lag (1.9) and the powertrain lag (1.8), for the lanes whose flags
    ``L_EXACT_P``, ``L_EXACT_D`` are set (scalar ``expm1`` calls: run only for blocks with
    such lanes)."""
    for j in range(nl):
        h = ws[W_H * BS + j]
        ex_p = pl[L_EXACT_P * BS + j] >= 0.5
        ex_d = pl[L_EXACT_D * BS + j] >= 0.5
        lag_p = -math.expm1(-h * pl[P_INV_TAU_P * BS + j]) if ex_p else ws[W_LAG_P * BS + j]
        ws[W_LAG_P * BS + j] = lag_p
        ws[W_LAG_D * BS + j] = -math.expm1(-h * pl[P_INV_TAU_D * BS + j]) if ex_d else 0.0


@_jit
def _lanes_loads(st, pl, ws, live, sub, nl):
    """(1.3) quasi-static or (1.3b) pitch-mode axle loads; one semi-implicit Euler step of
    the pitch mode; load factors 1 (:func:`_lanes_load_scales` sets them when needed)."""
    for j in range(nl):
        act = live[j] & (sub < ws[W_NF * BS + j])
        h = ws[W_H * BS + j]
        mg = pl[P_MASS * BS + j] * G
        a_last = st[S_A * BS + j]
        th = st[S_PITCH * BS + j]
        om = st[S_PITCH_RATE * BS + j]
        k_p = pl[P_K_PITCH * BS + j]
        c_p = pl[P_C_PITCH * BS + j]
        inv_iy = pl[P_INV_IY * BS + j]
        fz0 = pl[P_FZ0_F * BS + j]
        pitch = pl[P_PITCH_ON * BS + j] > 0.5
        fz_p = fz0 - pl[P_AD_MH_L * BS + j] * a_last + (k_p * th + c_p * om) * pl[P_INV_L * BS + j]
        om_n = (om - h * inv_iy * (pl[P_MH_PITCH * BS + j] * a_last + k_p * th)) / (
            1.0 + h * inv_iy * c_p
        )
        fz_q = fz0 - pl[P_MH_L * BS + j] * a_last
        fz_f = fz_p if pitch else fz_q
        fz_f = 0.0 if fz_f < 0.0 else (mg if fz_f > mg else fz_f)
        fz_r = mg - fz_f
        ap = act & pitch
        st[S_PITCH * BS + j] = th + h * om_n if ap else th
        st[S_PITCH_RATE * BS + j] = om_n if ap else om
        st[S_FZ_F * BS + j] = fz_f if act else st[S_FZ_F * BS + j]
        st[S_FZ_R * BS + j] = fz_r if act else st[S_FZ_R * BS + j]
        ws[W_LD_F * BS + j] = 1.0
        ws[W_LB_F * BS + j] = 1.0
        ws[W_LD_R * BS + j] = 1.0
        ws[W_LB_R * BS + j] = 1.0
        ws[W_KP_F * BS + j] = pl[P_KAPPA_PEAK * BS + j]
        ws[W_KP_R * BS + j] = pl[P_KAPPA_PEAK * BS + j]


@_jit
def _scales(fz, fz0, p_dx2, p_kx2r, p_kx3):
    """Load factors (lambda_D, lambda_B) of (1.6b) at load ``fz`` [N]."""
    dfz = (fz - fz0) / fz0
    lam_d = 1.0 + p_dx2 * dfz
    lam_d = _SCALE_MIN if lam_d < _SCALE_MIN else lam_d
    lam_b = (1.0 + p_kx2r * dfz) * math.exp(p_kx3 * dfz) / lam_d
    lam_b = _SCALE_MIN if lam_b < _SCALE_MIN else lam_b
    return lam_d, lam_b


@_jit
def _lanes_load_scales(st, pl, ws, nl):
    """(1.6b) load factors of the lanes with a load-dependent tyre (1, 1 elsewhere)."""
    for j in range(nl):
        dep = pl[P_LOAD_DEP * BS + j] >= 0.5
        fz0 = pl[P_FZ_NOM * BS + j]
        p_dx2 = pl[P_PDX2 * BS + j]
        p_kx2r = pl[P_PKX2R * BS + j]
        p_kx3 = pl[P_PKX3 * BS + j]
        ld_f, lb_f = _scales(st[S_FZ_F * BS + j], fz0, p_dx2, p_kx2r, p_kx3)
        ld_r, lb_r = _scales(st[S_FZ_R * BS + j], fz0, p_dx2, p_kx2r, p_kx3)
        ws[W_LD_F * BS + j] = ld_f if dep else 1.0
        ws[W_LB_F * BS + j] = lb_f if dep else 1.0
        ws[W_LD_R * BS + j] = ld_r if dep else 1.0
        ws[W_LB_R * BS + j] = lb_r if dep else 1.0
        kp = pl[P_KAPPA_PEAK * BS + j]
        ws[W_KP_F * BS + j] = kp / lb_f if dep else kp
        ws[W_KP_R * BS + j] = kp / lb_r if dep else kp


@_jit
def _lanes_control(st, pl, ws, a_req, nl):
    """(1.4) road load, (1.8) low-level controller, (1.9b) EBD; the slip cycle (1.10)."""
    for j in range(nl):
        mg = pl[P_MASS * BS + j] * G
        r_e = pl[P_RE * BS + j]
        v = st[S_V * BS + j]
        drag = pl[P_DRAG * BS + j]
        moving = v > 0.0
        f_res = drag * v * v + pl[P_ROLL * BS + j] * mg if moving else 0.0
        df_res = 2.0 * drag * v if moving else 0.0
        tmax_f = pl[P_TB_MAX_F * BS + j]
        tmax_r = pl[P_TB_MAX_R * BS + j]
        a = a_req[j]
        full = a <= FULL_BRAKE_MPS2
        f_need = pl[P_MEFF * BS + j] * a + f_res
        share = pl[P_SHARE_F * BS + j]
        bf = -f_need * share * r_e
        br = -f_need * (1.0 - share) * r_e
        bf = tmax_f if bf > tmax_f else bf
        br = tmax_r if br > tmax_r else br
        tdc = f_need * r_e
        td_max = pl[P_TD_MAX * BS + j]
        tdc = td_max if tdc > td_max else tdc
        brk = f_need < 0.0
        treq_f = tmax_f if full else (bf if brk else 0.0)
        treq_r = tmax_r if full else (br if brk else 0.0)
        td_cmd = 0.0 if (full | brk) else tdc
        # (1.9b) EBD: the rear request capped, the withheld torque to the front axle
        ebd = pl[P_EBD_ON * BS + j] > 0.5
        t_ebd = (
            pl[P_EBD_KEEP * BS + j]
            * r_e
            * pl[P_MF_D * BS + j]
            * ws[W_LD_R * BS + j]
            * st[S_FZ_R * BS + j]
        )
        t_ebd = t_ebd if ebd else 0.0
        cut = ebd & (treq_r > t_ebd)
        tf2 = treq_f + (treq_r - t_ebd)
        tf2 = tmax_f if tf2 > tmax_f else tf2
        treq_f = tf2 if (cut & (a > FULL_BRAKE_MPS2)) else treq_f
        treq_r = t_ebd if cut else treq_r
        ws[W_TREQ_F * BS + j] = treq_f
        ws[W_TREQ_R * BS + j] = treq_r
        ws[W_TD_CMD * BS + j] = td_cmd
        ws[W_T_EBD * BS + j] = t_ebd
        ws[W_F_RES * BS + j] = f_res
        ws[W_DF_RES * BS + j] = df_res
        # (1.10) the slip cycle (the Bosch lanes are overwritten by _lanes_bosch)
        active = (pl[P_ABS_ON * BS + j] > 0.5) & (v > pl[P_ABS_CUTOFF * BS + j])
        s_rel = pl[P_SLIP_REL * BS + j]
        s_re = pl[P_SLIP_REAPPLY * BS + j]
        a_end = pl[P_ABS_A_END * BS + j]
        ph_f = abs_phase_sel(st[S_ABS_F * BS + j], -st[S_KAPPA_F * BS + j] * ws[W_LB_F * BS + j],
                             st[S_AW_F * BS + j], treq_f, st[S_TB_F * BS + j], active, s_rel,
                             s_re, a_end)  # fmt: skip
        ph_r = abs_phase_sel(st[S_ABS_R * BS + j], -st[S_KAPPA_R * BS + j] * ws[W_LB_R * BS + j],
                             st[S_AW_R * BS + j], treq_r, st[S_TB_R * BS + j], active, s_rel,
                             s_re, a_end)  # fmt: skip
        ws[W_PH_F * BS + j] = ph_f
        ws[W_PH_R * BS + j] = ph_r
        ws[W_TPH_F * BS + j] = ph_f
        ws[W_TPH_R * BS + j] = ph_r
        ws[W_REAPPLY * BS + j] = pl[P_REAPPLY_RATE * BS + j]


@_inline
def _bosch_axle(st, pl, ws, j, act, s_ph, s_kap, s_aw, s_t, w_treq, s_tb, w_lb, w_ph, w_tph):
    """(1.10b) one axle of a Bosch lane: phase, torque law, phase clock."""
    h = ws[W_H * BS + j]
    v = st[S_V * BS + j]
    active = (pl[P_ABS_ON * BS + j] > 0.5) & (v > pl[P_ABS_CUTOFF * BS + j])
    old = st[s_ph * BS + j]
    t_old = st[s_t * BS + j]
    ph = abs_cycle_sel(old, -st[s_kap * BS + j] * ws[w_lb * BS + j], st[s_aw * BS + j], t_old,
                       ws[w_treq * BS + j], st[s_tb * BS + j], active, pl[P_SLIP_L1 * BS + j],
                       pl[P_AW_MINUS * BS + j], pl[P_AW_PLUS * BS + j],
                       pl[P_AW_PLUS_HI * BS + j], pl[P_HOLD_LOW * BS + j])  # fmt: skip
    t = t_old if ph == old else 0.0
    stp = ph == ABS_STEP
    tph = ph
    tph = (
        (ABS_APPLY if (stp & (t < pl[P_STEP_ON * BS + j])) else ABS_HOLD) if ph >= ABS_STEP else tph
    )
    t += h
    period = pl[P_STEP_PERIOD * BS + j]
    t = t - period if (stp & (t >= period)) else t
    bosch = not (pl[P_ABS_BOSCH * BS + j] < 0.5)
    ws[w_ph * BS + j] = ph if bosch else ws[w_ph * BS + j]
    ws[w_tph * BS + j] = tph if bosch else ws[w_tph * BS + j]
    st[s_t * BS + j] = t if (bosch & act) else t_old


@_jit
def _lanes_bosch(st, pl, ws, live, sub, nl):
    """(1.10b) the Bosch control cycle of the lanes that use it."""
    for j in range(nl):
        act = live[j] & (sub < ws[W_NF * BS + j])
        _bosch_axle(st, pl, ws, j, act, S_ABS_F, S_KAPPA_F, S_AW_F, S_ABS_T_F, W_TREQ_F, S_TB_F,
                    W_LB_F, W_PH_F, W_TPH_F)  # fmt: skip
        _bosch_axle(st, pl, ws, j, act, S_ABS_R, S_KAPPA_R, S_AW_R, S_ABS_T_R, W_TREQ_R, S_TB_R,
                    W_LB_R, W_PH_R, W_TPH_R)  # fmt: skip
        bosch = not (pl[P_ABS_BOSCH * BS + j] < 0.5)
        ws[W_REAPPLY * BS + j] = pl[P_STEP_RATE * BS + j] if bosch else ws[W_REAPPLY * BS + j]


@_inline
def _index_axle(st, pl, ws, j, s_kap, w_ld, w_lb, g0):
    """The table argument (1.6a) of one axle of lane ``j``, its interval and position, and
    which curve the axle uses; returns True where the table is not used."""
    kappa = st[s_kap * BS + j]
    lam_d = ws[w_ld * BS + j]
    lam_b = ws[w_lb * BS + j]
    one = (lam_d == 1.0) & (lam_b == 1.0)
    pac = pl[P_PAC * BS + j] > 0.5
    x = kappa if one else lam_b * kappa
    s = x if x >= 0.0 else -x
    u = s * N_TAB
    # int(u) below N_TAB, N_TAB - 1 above (and for nan: in bounds, never used)
    jj = np.int64(u if u < N_TAB - 1.0 else N_TAB - 1.0)
    ws[(g0 + G_T) * BS + j] = u - jj
    ws[(g0 + G_J) * BS + j] = jj
    ws[(g0 + G_X) * BS + j] = x
    inside = (-1.0 <= x) & (x <= 1.0)
    mode = 2.0 if pac else (0.0 if (one | inside) else 1.0)
    ws[(g0 + G_MODE) * BS + j] = mode
    return mode > 0.5


@_jit
def _lanes_index(st, pl, ws, nl):
    """Table arguments of every lane (vectorized); returns the number of axles that need
    the formula (1.6) or PAC2002 (1.6c) instead of the table."""
    n_special = 0
    for j in range(nl):
        f = _index_axle(st, pl, ws, j, S_KAPPA_F, W_LD_F, W_LB_F, W_G0)
        r = _index_axle(st, pl, ws, j, S_KAPPA_R, W_LD_R, W_LB_R, W_G0 + NG)
        n_special += (1 if f else 0) + (1 if r else 0)
    return n_special


@_jit
def _gather(ws, vp, krow, live, sub, nl):
    """The scalar loop of table look-ups (kept out of the vectorized lane loops: a gather
    in a loop that stores stops LLVM's vectorizer).

    Branch-free over all ``nl`` lanes: every lane's row ``krow[j]`` is a valid row (the
    block was filled from it, :func:`lane_params`) and :func:`_lanes_index` keeps every
    interval in the table, so the inactive lanes read in bounds (their fields are not
    used); unsigned indices spare numba's negative-index wrap-around."""
    hh = 1.0 / N_TAB
    tab = np.uint64(P_TAB)
    for j in range(nl):
        k = np.uint64(krow[j])
        for g0 in (W_G0, W_G0 + NG):
            base = tab + np.uint64(2) * np.uint64(ws[(g0 + G_J) * BS + j])
            ws[(g0 + G_Y0) * BS + j] = vp[k, base]
            ws[(g0 + G_M0) * BS + j] = vp[k, base + np.uint64(1)] * hh
            ws[(g0 + G_Y1) * BS + j] = vp[k, base + np.uint64(2)]
            ws[(g0 + G_M1) * BS + j] = vp[k, base + np.uint64(3)] * hh


@_jit
def _gather_special(st, ws, vp, krow, live, sub, nl):
    """The formula (1.6) beyond the table of a load-dependent tyre, and PAC2002 (1.6c)
    (scalar calls of atan, sin, cos, exp: only for the axles that need them)."""
    for j in range(nl):
        if not (live[j] and sub < ws[W_NF * BS + j]):
            continue
        k = krow[j]
        for g0, s_kap, s_fz in ((W_G0, S_KAPPA_F, S_FZ_F), (W_G0 + NG, S_KAPPA_R, S_FZ_R)):
            mode = ws[(g0 + G_MODE) * BS + j]
            if mode > 1.5:
                mu, dmu = pac_mu(vp, k, st[s_kap * BS + j], st[s_fz * BS + j])
            elif mode > 0.5:
                x = ws[(g0 + G_X) * BS + j]
                mu, dmu = magic_formula(x, vp[k, P_MF_B], vp[k, P_MF_C], vp[k, P_MF_D],
                                        vp[k, P_MF_E])  # fmt: skip
            else:
                continue
            ws[(g0 + G_MU) * BS + j] = mu
            ws[(g0 + G_DMU) * BS + j] = dmu


@_jit
def _tyre(x, t, y0, m0, y1, m1, mode, mu_s, dmu_s, lam_d, lam_b):
    """mu, d mu / d kappa of one axle from its gathered fields (:func:`_index_axle`,
    :func:`_gather`, :func:`_gather_special`): the table (1.6a) times the load factors
    (1.6b), the formula (1.6) beyond it (mode 1), or PAC2002 (1.6c) (mode 2)."""
    mu, dmu = hermite(x, t, y0, m0, y1, m1)
    mu = mu_s if mode > 0.5 else mu
    dmu = dmu_s if mode > 0.5 else dmu
    pac = mode > 1.5
    return (mu if pac else lam_d * mu), (dmu if pac else lam_d * lam_b * dmu)


@_inline
def _lanes_step(st, pl, ws, live, sub, nl, full):
    """(1.9) hydraulics, drive torque (1.8)-(1.8d), (1.12) hold, tyre forces (1.6) and the
    bounded linearly implicit step (1.11), (1.11a) with the guard (1.11c).

    Inlined twice with a constant ``full``.  ``full=False``, the common path: the branches
    that are rare in a stop (the power limit (1.8b), the second pass of (1.11a), the guard
    (1.11c), the slip at standstill (1.5)) are only detected, and LLVM drops their
    arithmetic (seven divisions and a second solve per lane); the lanes that need one are
    left unwritten and marked ``W_RARE``, and the number of them is returned.
    ``full=True`` then steps exactly those lanes with every branch.  Either way a lane
    gets the row step's arithmetic.
    """
    n_rare = 0
    for j in range(nl):
        act = live[j] & (sub < ws[W_NF * BS + j])
        act = (act & (ws[W_RARE * BS + j] > 0.5)) if full else act
        dt = ws[W_H * BS + j]
        r_e = pl[P_RE * BS + j]
        inv_m = pl[P_INV_M * BS + j]
        inv_jf = pl[P_INV_JF * BS + j]
        inv_jr = pl[P_INV_JR * BS + j]
        v = st[S_V * BS + j]
        wf = st[S_OMEGA_F * BS + j]
        wr = st[S_OMEGA_R * BS + j]
        x0 = st[S_X * BS + j]
        kf = st[S_KAPPA_F * BS + j]
        kr = st[S_KAPPA_R * BS + j]
        fz_f = st[S_FZ_F * BS + j]
        fz_r = st[S_FZ_R * BS + j]
        ld_f = ws[W_LD_F * BS + j]
        lb_f = ws[W_LB_F * BS + j]
        ld_r = ws[W_LD_R * BS + j]
        lb_r = ws[W_LB_R * BS + j]
        tb_f0 = st[S_TB_F * BS + j]
        tb_r0 = st[S_TB_R * BS + j]
        td0 = st[S_TD * BS + j]
        f_res = ws[W_F_RES * BS + j]
        df_res = ws[W_DF_RES * BS + j]
        treq_f = ws[W_TREQ_F * BS + j]
        treq_r = ws[W_TREQ_R * BS + j]
        t_ebd = ws[W_T_EBD * BS + j]
        # (1.9) hydraulics under the ABS's torque law (the lag's share per step: explicit
        # h / tau_p, or exactly 1 - exp(-h / tau_p) for a fast lag, (1.11b))
        lag = ws[W_LAG_P * BS + j]
        rate = pl[P_TB_RATE * BS + j]
        release = pl[P_ABS_REL_RATE * BS + j]
        reapply = ws[W_REAPPLY * BS + j]
        tb_f = brake_torque_sel(ws[W_TPH_F * BS + j], tb_f0, treq_f, pl[P_TB_MAX_F * BS + j], lag,
                                rate, reapply, release, dt)  # fmt: skip
        tb_r = brake_torque_sel(ws[W_TPH_R * BS + j], tb_r0, treq_r, pl[P_TB_MAX_R * BS + j], lag,
                                rate, reapply, release, dt)  # fmt: skip
        # (1.9b) a falling EBD cap is followed at the release rate
        lo = tb_r0 - release * dt
        capped = t_ebd if t_ebd > lo else lo
        tb_r = capped if ((pl[P_EBD_ON * BS + j] > 0.5) & (tb_r > t_ebd)) else tb_r
        # (1.8) drive torque through the powertrain lag, its ceilings (1.8b)-(1.8d)
        e_d = ws[W_TD_CMD * BS + j] - td0
        exact_d = pl[L_EXACT_D * BS + j] >= 0.5
        td = td0 + (e_d * ws[W_LAG_D * BS + j] if exact_d else e_d * dt * pl[P_INV_TAU_D * BS + j])
        td = 0.0 if td < 0.0 else td
        td_cap = (pl[P_MEFF * BS + j] * pl[P_ACCEL_CAP * BS + j] + f_res) * r_e
        td = td_cap if td > td_cap else td
        p_max = pl[P_POWER * BS + j]
        pw = (wf > _OMEGA_EPS) & (td * wf > p_max)
        td = (p_max / wf if full else td) if pw else td
        past = kf * lb_f > pl[P_KAPPA_PEAK * BS + j]
        td_tc = (
            TC_CUT * r_e * fz_f * pl[L_MU1 * BS + j] * ld_f
            if past
            else r_e * fz_f * pl[P_MF_D * BS + j] * ld_f
        )
        tc = (td > 0.0) & (pl[P_TC_ON * BS + j] > 0.5) & (td > td_tc)
        td = (td_tc if td_tc > 0.0 else 0.0) if tc else td
        td = 0.0 if ((td > 0.0) & (r_e * wf > pl[P_WHEEL_V_MAX * BS + j])) else td

        # (1.12) standstill hold
        hold = (v <= 0.0) & (tb_f + tb_r >= td) & ((tb_f + tb_r) > 0.0)

        # (1.5), (1.6a) tyre forces at the start of the step
        gf0 = W_G0 * BS + j  # the front axle's gathered fields, then the rear's
        gr0 = (W_G0 + NG) * BS + j
        mu_f, dmu_f = _tyre(ws[gf0 + G_X * BS], ws[gf0 + G_T * BS], ws[gf0 + G_Y0 * BS],
                            ws[gf0 + G_M0 * BS], ws[gf0 + G_Y1 * BS], ws[gf0 + G_M1 * BS],
                            ws[gf0 + G_MODE * BS], ws[gf0 + G_MU * BS], ws[gf0 + G_DMU * BS],
                            ld_f, lb_f)  # fmt: skip
        mu_r, dmu_r = _tyre(ws[gr0 + G_X * BS], ws[gr0 + G_T * BS], ws[gr0 + G_Y0 * BS],
                            ws[gr0 + G_M0 * BS], ws[gr0 + G_Y1 * BS], ws[gr0 + G_M1 * BS],
                            ws[gr0 + G_MODE * BS], ws[gr0 + G_MU * BS], ws[gr0 + G_DMU * BS],
                            ld_r, lb_r)  # fmt: skip
        fx_f = fz_f * mu_f
        fx_r = fz_r * mu_r
        # (1.11) Jacobian of the stiff tyre coupling
        g_f = fz_f * dmu_f if dmu_f > 0.0 else 0.0
        g_r = fz_r * dmu_r if dmu_r > 0.0 else 0.0
        rwf = r_e * wf
        rwr = r_e * wr
        mf = rwf if rwf > v else v
        mr = rwr if rwr > v else v
        mf = _JAC_EPS if mf < _JAC_EPS else mf
        mr = _JAC_EPS if mr < _JAC_EPS else mr
        mf2 = mf * mf
        mr2 = mr * mr
        inv_m2 = 1.0 / (mf2 * mr2)
        q_f = g_f * mr2 * inv_m2
        q_r = g_r * mf2 * inv_m2
        # (1.11a) the linearised force bounded by the road's peak: a second pass with the
        # saturated axle's force held at the bound
        d_peak = pl[P_MF_D * BS + j]
        cap_f = CAP_TOL * d_peak * ld_f * fz_f
        cap_r = CAP_TOL * d_peak * ld_r * fz_r
        dv, dwf, dwr = rosenbrock(dt, v, wf, wr, r_e, inv_m, inv_jf, inv_jr, td, tb_f, tb_r,
                                  fx_f, fx_r, f_res, df_res, q_f, q_r)  # fmt: skip
        lin_f = fx_f + q_f * r_e * (v * dwf - wf * dv)
        lin_r = fx_r + q_r * r_e * (v * dwr - wr * dv)
        sat_f = (lin_f > cap_f) | (lin_f < -cap_f)
        sat_r = (lin_r > cap_r) | (lin_r < -cap_r)
        fx_f = (cap_f if lin_f > 0.0 else -cap_f) if sat_f else fx_f
        q_f = 0.0 if sat_f else q_f
        fx_r = (cap_r if lin_r > 0.0 else -cap_r) if sat_r else fx_r
        q_r = 0.0 if sat_r else q_r
        dv2, dwf2, dwr2 = rosenbrock(dt, v, wf, wr, r_e, inv_m, inv_jf, inv_jr, td, tb_f, tb_r,
                                     fx_f, fx_r, f_res, df_res, q_f, q_r)  # fmt: skip
        sat = sat_f | sat_r
        dv = dv2 if (sat & full) else dv
        dwf = dwf2 if (sat & full) else dwf
        dwr = dwr2 if (sat & full) else dwr

        v_new = v + dv
        wf_new = wf + dwf
        wr_new = wr + dwr
        wf_new = 0.0 if wf_new < 0.0 else wf_new
        wr_new = 0.0 if wr_new < 0.0 else wr_new
        stop = v_new <= 0.0
        v_new = 0.0 if stop else v_new
        lock = stop & (tb_f + tb_r >= td)
        wf_new = 0.0 if lock else wf_new
        wr_new = 0.0 if lock else wr_new
        # (1.11c) a braked wheel cannot overtake the road by more than its peak slip
        mov = v_new > 0.0
        kp_f = ws[W_KP_F * BS + j]  # kappa* / lambda_B
        kp_r = ws[W_KP_R * BS + j]
        gf = mov & (td <= tb_f) & (rwf <= v) & (r_e * wf_new - v_new > kp_f * (r_e * wf_new))
        gr = mov & (rwr <= v) & (r_e * wr_new - v_new > kp_r * (r_e * wr_new))
        wf_new = (v_new / r_e if full else wf_new) if gf else wf_new
        wr_new = (v_new / r_e if full else wr_new) if gr else wr_new

        inv_dt = ws[W_INV_H * BS + j]
        x_new = x0 + 0.5 * dt * (v + v_new)
        a_new = (v_new - v) * inv_dt
        awf = r_e * (wf_new - wf) * inv_dt
        awr = r_e * (wr_new - wr) * inv_dt
        # (1.5) with one division for both axles
        rwf = r_e * wf_new
        rwr = r_e * wr_new
        mf = rwf if rwf > v_new else v_new
        mr = rwr if rwr > v_new else v_new
        both = (mf >= _KAPPA_EPS) & (mr >= _KAPPA_EPS)
        inv = 1.0 / (mf * mr)
        k_f1 = (rwf - v_new) * mr * inv
        k_r1 = (rwr - v_new) * mf * inv
        k_f2 = 0.0 if mf < _KAPPA_EPS else (rwf - v_new) / mf
        k_r2 = 0.0 if mr < _KAPPA_EPS else (rwr - v_new) / mr
        kf_new = k_f1 if both else (k_f2 if full else k_f1)
        kr_new = k_r1 if both else (k_r2 if full else k_r1)

        # the rare branches (a held lane needs none of them)
        rare = (not hold) & (pw | sat | gf | gr | (not both))
        ws[W_RARE * BS + j] = 1.0 if rare else 0.0
        n_rare += 1 if (act & rare) else 0
        act = act if full else (act & (not rare))
        run = act & (not hold)
        st[S_TB_F * BS + j] = tb_f if act else tb_f0
        st[S_TB_R * BS + j] = tb_r if act else tb_r0
        st[S_TD * BS + j] = td if act else td0
        st[S_ABS_F * BS + j] = ws[W_PH_F * BS + j] if act else st[S_ABS_F * BS + j]
        st[S_ABS_R * BS + j] = ws[W_PH_R * BS + j] if act else st[S_ABS_R * BS + j]
        st[S_X * BS + j] = x_new if run else x0
        st[S_V * BS + j] = v_new if run else (0.0 if act else v)
        st[S_A * BS + j] = a_new if run else (0.0 if act else st[S_A * BS + j])
        st[S_OMEGA_F * BS + j] = wf_new if run else (0.0 if act else wf)
        st[S_OMEGA_R * BS + j] = wr_new if run else (0.0 if act else wr)
        st[S_KAPPA_F * BS + j] = kf_new if run else (0.0 if act else kf)
        st[S_KAPPA_R * BS + j] = kr_new if run else (0.0 if act else kr)
        st[S_FX_F * BS + j] = fx_f if run else (0.0 if act else st[S_FX_F * BS + j])
        st[S_FX_R * BS + j] = fx_r if run else (0.0 if act else st[S_FX_R * BS + j])
        st[S_AW_F * BS + j] = awf if run else (0.0 if act else st[S_AW_F * BS + j])
        st[S_AW_R * BS + j] = awr if run else (0.0 if act else st[S_AW_R * BS + j])
    return n_rare


@_jit
def _lanes_step_common(st, pl, ws, live, sub, nl):
    """:func:`_lanes_step` on its common path (returns the number of lanes left to
    :func:`_lanes_step_rare`)."""
    return _lanes_step(st, pl, ws, live, sub, nl, False)


@_jit
def _lanes_step_rare(st, pl, ws, live, sub, nl):
    """:func:`_lanes_step` with every branch, for the lanes marked ``W_RARE``."""
    return _lanes_step(st, pl, ws, live, sub, nl, True)


# ----------------------------------------------------------------------------- the step
@_jit
def step_lanes(st, pl, vp, krow, a_req, dt, live, ws, nl, any_ld, any_bosch, any_exact):
    """:func:`step_block` on the first ``nl`` lanes, with a caller's work array
    ``ws[NW * BS]`` and the block's feature flags (:func:`block_flags`) given."""
    nmax = prepare_lanes(pl, ws, dt, live, nl, any_exact)
    step_prepared(st, pl, vp, krow, a_req, live, ws, nl, nmax, any_ld, any_bosch)


@_jit
def prepare_lanes(pl, ws, dt, live, nl, any_exact):
    """The internal steps of a step ``dt`` (1.11b) and the lags' shares per lane into
    ``ws``; returns the largest number of internal steps of the live lanes.

    The fields it writes stay valid for every later step of the same ``dt`` and rows, so
    a driver of a fixed ``dt`` calls it once per run (hoisted out of the time loop), then
    :func:`step_prepared` per step, with lanes only ever leaving ``live``."""
    nmax = _lanes_substeps(pl, ws, dt, live, nl)
    if any_exact:
        _lanes_exact_lags(pl, ws, nl)
    return nmax


@_jit
def step_prepared(st, pl, vp, krow, a_req, live, ws, nl, nmax, any_ld, any_bosch):
    """:func:`step_lanes` after :func:`prepare_lanes` (``nmax`` its result): the lanes'
    internal steps, the finished lanes masked."""
    n = np.int64(nmax)
    for sub in range(n):
        fsub = float(sub)
        _lanes_loads(st, pl, ws, live, fsub, nl)
        if any_ld:
            _lanes_load_scales(st, pl, ws, nl)
        _lanes_control(st, pl, ws, a_req, nl)
        if any_bosch:
            _lanes_bosch(st, pl, ws, live, fsub, nl)
        if _lanes_index(st, pl, ws, nl) > 0:
            _gather_special(st, ws, vp, krow, live, fsub, nl)
        _gather(ws, vp, krow, live, fsub, nl)
        if _lanes_step_common(st, pl, ws, live, fsub, nl) > 0:
            _lanes_step_rare(st, pl, ws, live, fsub, nl)


@_jit
def step_block(st, pl, vp, krow, a_req, dt, live):
    """Advance every live lane of a block by one step ``dt`` [s] in place.

    Parameters
    ----------
    st : ndarray, shape (NS * BS,)
        States; field ``c`` (``S_*``) of lane ``j`` at ``st[c * BS + j]``.
    pl : ndarray, shape (NPL * BS,)
        Per-lane parameters (:func:`lane_params`).
    vp : ndarray, shape (m, NP)
        Packed parameter rows; the Magic Formula table of lane ``j`` is read from row
        ``krow[j]``.
    krow : ndarray of int64, shape (BS,)
        Parameter row per lane (the one ``pl`` was filled from).
    a_req : ndarray, shape (BS,)
        Requested accelerations [m/s^2]; ``<= FULL_BRAKE_MPS2`` is full braking.
    dt : float
        Time step [s].
    live : ndarray of bool, shape (BS,)
        Lanes to step; the others are left bit for bit untouched.

    Notes
    -----
    Each lane takes its own ``n = ceil(dt / h_max)`` internal steps of ``dt / n`` (1.11b);
    the block loops to its largest ``n`` with the finished lanes masked.  Every live lane
    is bit-identical to :func:`.kernels.vehicle_step_row` of the same state and row.
    """
    step_block_ws(st, pl, vp, krow, a_req, dt, live, np.empty(NW * BS))


@_jit
def step_block_ws(st, pl, vp, krow, a_req, dt, live, ws):
    """:func:`step_block` with the caller's work array ``ws``, shape (NW * BS,), any
    contents (one per block being stepped concurrently): no allocation per call.

    The same lanes, bit for bit, as :func:`step_block`, which is this with a fresh
    ``np.empty(NW * BS)``."""
    any_ld, any_bosch, any_exact = block_flags(pl, live, np.int64(BS))  # int64: as every caller
    step_lanes(st, pl, vp, krow, a_req, dt, live, ws, np.int64(BS), any_ld, any_bosch, any_exact)
