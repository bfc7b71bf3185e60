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

This module holds the block's layout and its lane loops (loads and stores of the fields,
per lane); the physics of one lane is in scalar functions of :mod:`.lane` (ABS cycles,
controller, hydraulics, drive torque, the implicit step) and :mod:`.tyre` (the table
argument, the load factors, mu of an axle), which LLVM inlines into the loops.
"""

from __future__ import annotations

import math
import types

import numba as nb
import numpy as np

from v2xsafety.vehicle.lane import (  # noqa: F401  (re-exported)
    abs_cycle_sel,
    abs_phase_sel,
    advance,
    axle_loads,
    bosch_axle_sel,
    bounded_step,
    brake_torque_sel,
    cap,
    controller,
    drive_torque,
    hydraulics,
    jacobian,
    rosenbrock,
    slips,
)
from v2xsafety.vehicle.layout import (
    CAP_TOL,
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
from v2xsafety.vehicle.tyre import axle_mu, magic_formula, pac_mu, scales, table_arg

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
W_RATE_H = 17  #: the brake torque rate times h [N m] (1.9)
W_KP_F = 18  #: kappa* / lambda_B of the front axle, the guard's bound (1.11c)
W_KP_R = 19
W_RARE = 20  #: 1.0 where the step needs its rare branches (see :func:`_lanes_step`)
W_INV_H = 21  #: 1 / h [1/s]
W_LAG_P = 22  #: the brake lag's share of T_req - T_b applied per internal step (1.9), (1.11b)
W_LAG_D = 23  #: the powertrain lag's share of T_d,cmd - T_d per internal step (1.8), (1.11b)
# the lane's constant products (prepared once per run with the internal step, _lanes_substeps:
# each the very operation the step made, so the step's arithmetic is unchanged)
W_REL_H = 24  #: the ABS release rate times h [N m] (1.9)
W_REAP_H = 25  #: the slip cycle's reapply rate times h [N m] (1.10)
W_H2 = 26  #: h h [s^2] (1.11)
W_HALF_H = 27  #: 0.5 h [s]
W_H_IY = 28  #: h / I_y, h times 1 / I_y (1.3b)
W_PDEN = 29  #: 1 + (h / I_y) C, the pitch step's denominator (1.3b)
W_MG = 30  #: M g [N]
W_ROLL_MG = 31  #: f_r (M g) [N] (1.4)
W_TD_CAP0 = 32  #: M_eff a_cap [N] (1.8)
W_TC_RE = 33  #: TC_CUT R_e [m] (1.8c)
W_CAP_D = 34  #: CAP_TOL D [-] (1.11a)
W_EBD_K = 35  #: (keep R_e) D [m] (1.9b)
W_RE2 = 36  #: R_e R_e [m^2] (1.11)
W_SHARE_R = 37  #: 1 - the front share of the brake force [-] (1.8)
W_PITCHED = 38  #: at lane 0 only: 1.0 if some lane of the block has the pitch mode (1.3b)
W_G0 = 39  #: first gathered tyre field; per axle (front, then rear) the fields below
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
# The drivers step_lanes, prepare_lanes and step_prepared are inlined the same way into
# step_block_ws and the batch drivers: each call of a function with array arguments
# increments and decrements the arrays' reference counts (two atomic calls per array that
# numba's pruning leaves where the callee branches), about 10 % of a block step at three
# levels of calls.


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


# ------------------------------------------------------------------------ lane loops
@_jit
def _lanes_substeps(pl, ws, dt, live, nl, any_exact):
    """(1.11b) n = ceil(dt / h_max) internal steps of h = dt / n per lane; returns the
    largest n of the live lanes.

    Two loops: the fields (a vector loop), then the maximum over the live lanes (a
    float maximum is a reduction LLVM does not vectorize without fastmath, and in the
    first loop it would keep the divisions scalar).  With ``any_exact``, a third: the
    lags updated exactly over an internal step, the shares 1 - exp(-h / tau) of the brake
    lag (1.9) and the powertrain lag (1.8) for the lanes whose flags ``L_EXACT_P``,
    ``L_EXACT_D`` are set (scalar ``expm1`` calls; in this function rather than one of its
    own: a cold run compiles one function less)."""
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
        # the lane's constant products, and the fields the step reads that only the load
        # factors (1.6b) and the Bosch cycle (1.10b) overwrite (every step, every lane)
        ws[W_RATE_H * BS + j] = pl[P_TB_RATE * BS + j] * h
        ws[W_REL_H * BS + j] = pl[P_ABS_REL_RATE * BS + j] * h
        ws[W_REAP_H * BS + j] = pl[P_REAPPLY_RATE * BS + j] * h
        ws[W_H2 * BS + j] = h * h
        ws[W_HALF_H * BS + j] = 0.5 * h
        h_iy = h * pl[P_INV_IY * BS + j]
        ws[W_H_IY * BS + j] = h_iy
        ws[W_PDEN * BS + j] = 1.0 + h_iy * pl[P_C_PITCH * BS + j]
        mg = pl[P_MASS * BS + j] * G
        r_e = pl[P_RE * BS + j]
        d_peak = pl[P_MF_D * BS + j]
        ws[W_MG * BS + j] = mg
        ws[W_ROLL_MG * BS + j] = pl[P_ROLL * BS + j] * mg
        ws[W_TD_CAP0 * BS + j] = pl[P_MEFF * BS + j] * pl[P_ACCEL_CAP * BS + j]
        ws[W_TC_RE * BS + j] = TC_CUT * r_e
        ws[W_CAP_D * BS + j] = CAP_TOL * d_peak
        ws[W_EBD_K * BS + j] = pl[P_EBD_KEEP * BS + j] * r_e * d_peak
        ws[W_RE2 * BS + j] = r_e * r_e
        ws[W_SHARE_R * BS + j] = 1.0 - pl[P_SHARE_F * BS + j]
        ws[W_LD_F * BS + j] = 1.0
        ws[W_LB_F * BS + j] = 1.0
        ws[W_LD_R * BS + j] = 1.0
        ws[W_LB_R * BS + j] = 1.0
        ws[W_KP_F * BS + j] = pl[P_KAPPA_PEAK * BS + j]
        ws[W_KP_R * BS + j] = pl[P_KAPPA_PEAK * BS + j]
        ws[W_REAPPLY * BS + j] = pl[P_REAPPLY_RATE * BS + j]
        # no table interval yet: the first step gathers the nodes (_lanes_index)
        ws[(W_G0 + G_J) * BS + j] = -1.0
        ws[(W_G0 + NG + G_J) * BS + j] = -1.0
    nmax = 0.0
    pitched = 0.0
    for j in range(nl):
        nf = ws[W_NF * BS + j]
        nmax = nf if (live[j] & (nf > nmax)) else nmax
        pitched = 1.0 if pl[P_PITCH_ON * BS + j] > 0.5 else pitched
    ws[W_PITCHED * BS] = pitched
    if any_exact:
        for j in range(nl):
            h = ws[W_H * BS + j]
            ex_p = pl[L_EXACT_P * BS + j] >= 0.5
            ex_d = pl[L_EXACT_D * BS + j] >= 0.5
            lag_p = -math.expm1(-h * pl[P_INV_TAU_P * BS + j]) if ex_p else ws[W_LAG_P * BS + j]
            ws[W_LAG_P * BS + j] = lag_p
            ws[W_LAG_D * BS + j] = -math.expm1(-h * pl[P_INV_TAU_D * BS + j]) if ex_d else 0.0
    return nmax


def _lanes_loads(st, pl, ws, live, sub, nl):
    """(1.3) quasi-static or (1.3b) pitch-mode axle loads (:func:`.lane.axle_loads`); the
    load factors stay 1 from :func:`prepare_lanes` (:func:`_lanes_load_scales` sets them
    every step when needed).

    Compiled twice (:func:`_copy_with`): with ``_PITCH`` False, :func:`_lanes_loads_flat`,
    for a block without a lane in the pitch mode (``W_PITCHED``): the pitch mode's
    arithmetic (a division per lane), whose results such a block never keeps, is left
    out."""
    for j in range(nl):
        act = live[j] & (sub < ws[W_NF * BS + j])
        th = st[S_PITCH * BS + j]
        om = st[S_PITCH_RATE * BS + j]
        pitch = (pl[P_PITCH_ON * BS + j] > 0.5) if _PITCH else False
        fz_f, fz_r, th_n, om_n = axle_loads(
            st[S_A * BS + j], th, om, ws[W_H * BS + j], ws[W_MG * BS + j],
            pl[P_FZ0_F * BS + j], pl[P_AD_MH_L * BS + j], pl[P_MH_L * BS + j],
            pl[P_MH_PITCH * BS + j], pl[P_K_PITCH * BS + j], pl[P_C_PITCH * BS + j],
            ws[W_H_IY * BS + j], ws[W_PDEN * BS + j], pl[P_INV_L * BS + j], pitch)  # fmt: skip
        fz_f0 = st[S_FZ_F * BS + j]
        fz_r0 = st[S_FZ_R * BS + j]
        ap = act & pitch
        st[S_PITCH * BS + j] = th_n if ap else th
        st[S_PITCH_RATE * BS + j] = om_n if ap else om
        st[S_FZ_F * BS + j] = fz_f if act else fz_f0
        st[S_FZ_R * BS + j] = fz_r if act else fz_r0


@_jit
def _lanes_load_scales(st, pl, ws, nl):
    """(1.6b) load factors of the lanes with a load-dependent tyre (1, 1 elsewhere)."""
    for j in range(nl):
        dep = pl[P_LOAD_DEP * BS + j] >= 0.5
        fz0 = pl[P_FZ_NOM * BS + j]
        p_dx2 = pl[P_PDX2 * BS + j]
        p_kx2r = pl[P_PKX2R * BS + j]
        p_kx3 = pl[P_PKX3 * BS + j]
        ld_f, lb_f = scales(st[S_FZ_F * BS + j], fz0, p_dx2, p_kx2r, p_kx3)
        ld_r, lb_r = scales(st[S_FZ_R * BS + j], fz0, p_dx2, p_kx2r, p_kx3)
        ws[W_LD_F * BS + j] = ld_f if dep else 1.0
        ws[W_LB_F * BS + j] = lb_f if dep else 1.0
        ws[W_LD_R * BS + j] = ld_r if dep else 1.0
        ws[W_LB_R * BS + j] = lb_r if dep else 1.0
        kp = pl[P_KAPPA_PEAK * BS + j]
        ws[W_KP_F * BS + j] = kp / lb_f if dep else kp
        ws[W_KP_R * BS + j] = kp / lb_r if dep else kp


def _lanes_control(st, pl, ws, a_req, nl):
    """(1.4) road load, (1.8) low-level controller, (1.9b) EBD (:func:`.lane.controller`);
    the slip cycle (1.10) (:func:`.lane.abs_phase_sel`).

    Compiled twice (:func:`_copy_with`): with ``_UNIT`` True, :func:`_lanes_control_unit`,
    for blocks without load-dependent tyres, whose load factors are 1 (a constant: LLVM
    drops the products by them, which are exact)."""
    for j in range(nl):
        v = st[S_V * BS + j]
        ld_r = 1.0 if _UNIT else ws[W_LD_R * BS + j]
        lb_f = 1.0 if _UNIT else ws[W_LB_F * BS + j]
        lb_r = 1.0 if _UNIT else ws[W_LB_R * BS + j]
        treq_f, treq_r, td_cmd, t_ebd, f_res, df_res = controller(
            a_req[j], v, pl[P_RE * BS + j], pl[P_DRAG * BS + j], ws[W_ROLL_MG * BS + j],
            pl[P_MEFF * BS + j], pl[P_SHARE_F * BS + j], ws[W_SHARE_R * BS + j],
            pl[P_TB_MAX_F * BS + j], pl[P_TB_MAX_R * BS + j], pl[P_TD_MAX * BS + j],
            pl[P_EBD_ON * BS + j] > 0.5, ws[W_EBD_K * BS + j], ld_r,
            st[S_FZ_R * BS + j])  # fmt: skip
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
        ph_f = abs_phase_sel(st[S_ABS_F * BS + j], -st[S_KAPPA_F * BS + j] * lb_f,
                             st[S_AW_F * BS + j], treq_f, st[S_TB_F * BS + j], active, s_rel,
                             s_re, a_end)  # fmt: skip
        ph_r = abs_phase_sel(st[S_ABS_R * BS + j], -st[S_KAPPA_R * BS + j] * lb_r,
                             st[S_AW_R * BS + j], treq_r, st[S_TB_R * BS + j], active, s_rel,
                             s_re, a_end)  # fmt: skip
        ws[W_PH_F * BS + j] = ph_f
        ws[W_PH_R * BS + j] = ph_r
        ws[W_TPH_F * BS + j] = ph_f
        ws[W_TPH_R * BS + j] = ph_r


def _lanes_index(st, pl, ws, nl):
    """Table arguments (:func:`.tyre.table_arg`) of every lane (vectorized); returns the
    number of axles that need the formula (1.6) or PAC2002 (1.6c) instead of the table
    and the number of lanes whose table interval changed on either axle since the last
    step (-1 after :func:`prepare_lanes`): with none, :func:`_gather` would store the
    values its fields hold, and is skipped (compiled twice, as :func:`_lanes_control`: the
    copy :func:`_lanes_index_unit` of the lite step with the load factors 1 and no PAC2002
    lane, ``_UNIT``, ``_NOPAC``)."""
    n_special = 0
    n_new = 0
    for j in range(nl):
        pac = False if _NOPAC else pl[P_PAC * BS + j] > 0.5
        ld_f = 1.0 if _UNIT else ws[W_LD_F * BS + j]
        lb_f = 1.0 if _UNIT else ws[W_LB_F * BS + j]
        ld_r = 1.0 if _UNIT else ws[W_LD_R * BS + j]
        lb_r = 1.0 if _UNIT else ws[W_LB_R * BS + j]
        t, jf, x, mode_f = table_arg(st[S_KAPPA_F * BS + j], ld_f, lb_f, pac)
        new_f = jf != ws[(W_G0 + G_J) * BS + j]
        ws[(W_G0 + G_T) * BS + j] = t
        ws[(W_G0 + G_J) * BS + j] = jf
        ws[(W_G0 + G_X) * BS + j] = x
        ws[(W_G0 + G_MODE) * BS + j] = mode_f
        t, jf, x, mode_r = table_arg(st[S_KAPPA_R * BS + j], ld_r, lb_r, pac)
        new_r = jf != ws[(W_G0 + NG + G_J) * BS + j]
        ws[(W_G0 + NG + G_T) * BS + j] = t
        ws[(W_G0 + NG + G_J) * BS + j] = jf
        ws[(W_G0 + NG + G_X) * BS + j] = x
        ws[(W_G0 + NG + G_MODE) * BS + j] = mode_r
        n_special += (1 if mode_f > 0.5 else 0) + (1 if mode_r > 0.5 else 0)
        n_new += 1 if (new_f | new_r) else 0
    return n_special, n_new


@_jit
def _lanes_bosch(st, pl, ws, live, sub, nl):
    """(1.10b) the Bosch control cycle (:func:`.lane.bosch_axle_sel`) of the lanes that use
    it (every lane computes, the Bosch lanes' results are selected: a vector loop)."""
    for j in range(nl):
        act = live[j] & (sub < ws[W_NF * BS + j])
        bosch = not (pl[P_ABS_BOSCH * BS + j] < 0.5)
        h = ws[W_H * BS + j]
        v = st[S_V * BS + j]
        active = (pl[P_ABS_ON * BS + j] > 0.5) & (v > pl[P_ABS_CUTOFF * BS + j])
        s_l1 = pl[P_SLIP_L1 * BS + j]
        a_m = pl[P_AW_MINUS * BS + j]
        a_p = pl[P_AW_PLUS * BS + j]
        a_hi = pl[P_AW_PLUS_HI * BS + j]
        t_hold = pl[P_HOLD_LOW * BS + j]
        step_on = pl[P_STEP_ON * BS + j]
        period = pl[P_STEP_PERIOD * BS + j]
        # front axle
        tf0 = st[S_ABS_T_F * BS + j]
        ph_f, tph_f, t_f = bosch_axle_sel(
            st[S_ABS_F * BS + j], -st[S_KAPPA_F * BS + j] * ws[W_LB_F * BS + j],
            st[S_AW_F * BS + j], tf0, ws[W_TREQ_F * BS + j], st[S_TB_F * BS + j], active, s_l1,
            a_m, a_p, a_hi, t_hold, step_on, period, h)  # fmt: skip
        # rear axle
        tr0 = st[S_ABS_T_R * BS + j]
        ph_r, tph_r, t_r = bosch_axle_sel(
            st[S_ABS_R * BS + j], -st[S_KAPPA_R * BS + j] * ws[W_LB_R * BS + j],
            st[S_AW_R * BS + j], tr0, ws[W_TREQ_R * BS + j], st[S_TB_R * BS + j], active, s_l1,
            a_m, a_p, a_hi, t_hold, step_on, period, h)  # fmt: skip
        # the other lanes keep the slip cycle's phases (_lanes_control) and clocks
        ph_f0 = ws[W_PH_F * BS + j]
        tph_f0 = ws[W_TPH_F * BS + j]
        ph_r0 = ws[W_PH_R * BS + j]
        tph_r0 = ws[W_TPH_R * BS + j]
        ws[W_PH_F * BS + j] = ph_f if bosch else ph_f0
        ws[W_TPH_F * BS + j] = tph_f if bosch else tph_f0
        ws[W_PH_R * BS + j] = ph_r if bosch else ph_r0
        ws[W_TPH_R * BS + j] = tph_r if bosch else tph_r0
        st[S_ABS_T_F * BS + j] = t_f if (bosch & act) else tf0
        st[S_ABS_T_R * BS + j] = t_r if (bosch & act) else tr0
        reapply0 = ws[W_REAPPLY * BS + j]
        step_rate = pl[P_STEP_RATE * BS + j]
        ws[W_REAPPLY * BS + j] = step_rate if bosch else reapply0


@_jit
def _gather(ws, vp, krow, live, sub, nl):
    """The scalar loop of table look-ups (kept out of the vectorized lane loops: a gather
    in a loop that stores stops LLVM's vectorizer).

    Branch-free over all ``nl`` lanes: every lane's row ``krow[j]`` is a valid row (the
    block was filled from it, :func:`lane_params`) and :func:`.tyre.table_arg` keeps every
    interval in the table, so the inactive lanes read in bounds (their fields are not
    used); unsigned indices spare numba's negative-index wrap-around.

    Called only when some lane's interval changed (:func:`_lanes_index`): the fields it
    stores are a function of the rows, the table and the intervals alone, and the rows
    and the table change only through :func:`prepare_lanes`, which resets the intervals.
    Its 8 scalar stores per lane (about one a cycle) were a fifth of a lite block step in
    Case 2 (perf); the interval (1/N_TAB in slip) of some lane of a block changes in
    1-12 % of its steps there under consensus, 21-42 % under aeb (a block's lanes move
    nearly together)."""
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


def _lanes_step(st, pl, ws, live, sub, nl):
    """(1.9) hydraulics, drive torque (1.8)-(1.8d), (1.12) hold, tyre forces (1.6) and the
    bounded linearly implicit step (1.11), (1.11a) with the guard (1.11c), per lane the
    pieces of :mod:`.lane`.

    Compiled twice, with a constant ``_FULL`` (:func:`_copy_with`).  ``_FULL=False``,
    :func:`_lanes_step_common`, the common path: the branches
    that are rare in a stop (the power limit (1.8b), the second pass of (1.11a), the guard
    (1.11c), the slip at standstill (1.5)) are only detected, and LLVM drops their
    arithmetic (seven divisions and a second solve per lane); the lanes that need one are
    left unwritten and marked ``W_RARE``, and the number of them is returned.
    ``_FULL=True``, :func:`_lanes_step_rare`, then steps exactly those lanes with every
    branch.  Either way a lane gets the row step's arithmetic.
    """
    full = bool(_FULL)  # a run-time bool to the helpers: each compiles once (LLVM folds it)
    # _UNIT and _NOPAC are used as the constants themselves: numba prunes the dead loads
    # before LLVM sees them (the lite callback's cold compile about 0.15 CPU-s less)
    n_rare = 0
    for j in range(nl):
        act = live[j] & (sub < ws[W_NF * BS + j])
        act = (act & (ws[W_RARE * BS + j] > 0.5)) if full else act
        dt = ws[W_H * BS + j]
        r_e = pl[P_RE * BS + j]
        v = st[S_V * BS + j]
        wf = st[S_OMEGA_F * BS + j]
        wr = st[S_OMEGA_R * BS + j]
        fz_f = st[S_FZ_F * BS + j]
        fz_r = st[S_FZ_R * BS + j]
        ld_f = 1.0 if _UNIT else ws[W_LD_F * BS + j]
        ld_r = 1.0 if _UNIT else ws[W_LD_R * BS + j]
        lb_f = 1.0 if _UNIT else ws[W_LB_F * BS + j]
        lb_r = 1.0 if _UNIT else ws[W_LB_R * BS + j]
        kp = pl[P_KAPPA_PEAK * BS + j]
        kp_f = kp if _UNIT else ws[W_KP_F * BS + j]
        kp_r = kp if _UNIT else ws[W_KP_R * BS + j]
        # the reapply rate times h: the slip cycle's (prepared), or a Bosch lane's pulses
        reap_dt = ws[W_REAP_H * BS + j] if _UNIT else ws[W_REAPPLY * BS + j] * dt
        tb_f0 = st[S_TB_F * BS + j]
        tb_r0 = st[S_TB_R * BS + j]
        td0 = st[S_TD * BS + j]
        f_res = ws[W_F_RES * BS + j]
        d_peak = pl[P_MF_D * BS + j]
        tb_f, tb_r = hydraulics(
            ws[W_TPH_F * BS + j], ws[W_TPH_R * BS + j], tb_f0, tb_r0, ws[W_TREQ_F * BS + j],
            ws[W_TREQ_R * BS + j], pl[P_TB_MAX_F * BS + j], pl[P_TB_MAX_R * BS + j],
            ws[W_LAG_P * BS + j], ws[W_RATE_H * BS + j], reap_dt, ws[W_REL_H * BS + j],
            pl[P_EBD_ON * BS + j] > 0.5, ws[W_T_EBD * BS + j])  # fmt: skip
        past = st[S_KAPPA_F * BS + j] * lb_f > kp
        td, pw = drive_torque(
            ws[W_TD_CMD * BS + j], td0, ws[W_LAG_D * BS + j], pl[L_EXACT_D * BS + j] >= 0.5, dt,
            pl[P_INV_TAU_D * BS + j], ws[W_TD_CAP0 * BS + j], f_res, r_e,
            pl[P_POWER * BS + j], wf, past, fz_f, pl[L_MU1 * BS + j], d_peak, ld_f,
            pl[P_TC_ON * BS + j] > 0.5, ws[W_TC_RE * BS + j], pl[P_WHEEL_V_MAX * BS + j],
            full)  # fmt: skip
        # (1.12) standstill hold
        hold = (v <= 0.0) & (tb_f + tb_r >= td) & ((tb_f + tb_r) > 0.0)
        # (1.5), (1.6a) tyre forces at the start of the step, (1.11) their Jacobian
        gf0 = W_G0 * BS + j  # the front axle's gathered fields, then the rear's
        gr0 = (W_G0 + NG) * BS + j
        # the lite step's lanes are all on the table (mode 0: no PAC2002, load factors 1)
        mode_f = 0.0 if _NOPAC else ws[gf0 + G_MODE * BS]
        mode_r = 0.0 if _NOPAC else ws[gr0 + G_MODE * BS]
        mu_f, dmu_f = axle_mu(ws[gf0 + G_X * BS], ws[gf0 + G_T * BS], ws[gf0 + G_Y0 * BS],
                              ws[gf0 + G_M0 * BS], ws[gf0 + G_Y1 * BS], ws[gf0 + G_M1 * BS],
                              mode_f, 0.0 if _NOPAC else ws[gf0 + G_MU * BS],
                              0.0 if _NOPAC else ws[gf0 + G_DMU * BS], ld_f, lb_f)  # fmt: skip
        mu_r, dmu_r = axle_mu(ws[gr0 + G_X * BS], ws[gr0 + G_T * BS], ws[gr0 + G_Y0 * BS],
                              ws[gr0 + G_M0 * BS], ws[gr0 + G_Y1 * BS], ws[gr0 + G_M1 * BS],
                              mode_r, 0.0 if _NOPAC else ws[gr0 + G_MU * BS],
                              0.0 if _NOPAC else ws[gr0 + G_DMU * BS], ld_r, lb_r)  # fmt: skip
        fx_f = fz_f * mu_f
        fx_r = fz_r * mu_r
        q_f, q_r = jacobian(fz_f, fz_r, dmu_f, dmu_r, r_e, wf, wr, v)
        cap_d = ws[W_CAP_D * BS + j]
        dv, dwf, dwr, fx_f, fx_r, sat = bounded_step(
            dt, ws[W_H2 * BS + j], v, wf, wr, r_e, ws[W_RE2 * BS + j], pl[P_INV_M * BS + j],
            pl[P_INV_JF * BS + j], pl[P_INV_JR * BS + j], td, tb_f, tb_r, fx_f, fx_r, f_res,
            ws[W_DF_RES * BS + j], q_f, q_r, cap(cap_d, ld_f, fz_f), cap(cap_d, ld_r, fz_r),
            full)  # fmt: skip
        v_new, wf_new, wr_new, gf, gr = advance(
            v, wf, wr, dv, dwf, dwr, r_e, td, tb_f, tb_r, kp_f, kp_r, full)  # fmt: skip
        kf_new, kr_new, both = slips(r_e, wf_new, wr_new, v_new, full)
        # the rare branches (a held lane needs none of them)
        rare = (not hold) & (pw | sat | gf | gr | (not both))
        ws[W_RARE * BS + j] = 1.0 if rare else 0.0
        n_rare += 1 if (act & rare) else 0
        act = act if full else (act & (not rare))
        # the lane's new state: torques and phases where act; the motion where run, zero
        # where held (act but not run); untouched elsewhere
        run = act & (not hold)
        inv_dt = ws[W_INV_H * BS + j]
        x0 = st[S_X * BS + j]
        a0 = st[S_A * BS + j]
        kf0 = st[S_KAPPA_F * BS + j]
        kr0 = st[S_KAPPA_R * BS + j]
        st[S_TB_F * BS + j] = tb_f if act else tb_f0
        st[S_TB_R * BS + j] = tb_r if act else tb_r0
        st[S_TD * BS + j] = td if act else td0
        st[S_ABS_F * BS + j] = ws[W_PH_F * BS + j] if act else st[S_ABS_F * BS + j]
        st[S_ABS_R * BS + j] = ws[W_PH_R * BS + j] if act else st[S_ABS_R * BS + j]
        st[S_X * BS + j] = x0 + ws[W_HALF_H * BS + j] * (v + v_new) if run else x0
        st[S_V * BS + j] = v_new if run else (0.0 if act else v)
        st[S_A * BS + j] = (v_new - v) * inv_dt if run else (0.0 if act else a0)
        st[S_OMEGA_F * BS + j] = wf_new if run else (0.0 if act else wf)
        st[S_OMEGA_R * BS + j] = wr_new if run else (0.0 if act else wr)
        st[S_KAPPA_F * BS + j] = kf_new if run else (0.0 if act else kf0)
        st[S_KAPPA_R * BS + j] = kr_new if run else (0.0 if act else kr0)
        st[S_FX_F * BS + j] = fx_f if run else (0.0 if act else st[S_FX_F * BS + j])
        st[S_FX_R * BS + j] = fx_r if run else (0.0 if act else st[S_FX_R * BS + j])
        awf = r_e * (wf_new - wf) * inv_dt
        awr = r_e * (wr_new - wr) * inv_dt
        st[S_AW_F * BS + j] = awf if run else (0.0 if act else st[S_AW_F * BS + j])
        st[S_AW_R * BS + j] = awr if run else (0.0 if act else st[S_AW_R * BS + j])
    return n_rare


def _copy_with(fn, name, doc, **consts):
    """A copy of the Python function ``fn`` named ``name`` (its own entry in numba's cache)
    whose globals are this module's with ``consts`` replaced: numba compiles each copy
    with its constants folded, as two functions written out (inlining one body at numba's
    IR level into two wrappers cost about 1 CPU-s of compiling per copy, bench_compile.py).
    """
    g = dict(fn.__globals__)
    g.update(consts)
    f = types.FunctionType(fn.__code__, g, name, fn.__defaults__, fn.__closure__)
    f.__qualname__ = name
    f.__doc__ = doc
    return f


_FULL = False  #: the constant of :func:`_lanes_step`: each compiled copy has its own
#: the constant of :func:`_lanes_step`, :func:`_lanes_control`, :func:`_lanes_index`: True
#: in their copies for blocks without load-dependent tyres (load factors 1, the peak slip
#: of the guard kappa*: exactly the values prepare_lanes leaves in ``ws`` for them)
_UNIT = False
#: the constant of :func:`_lanes_step`, :func:`_lanes_index`: True in their copies for the
#: lite step (no PAC2002 lane, load factors 1: every axle on the table, mode 0)
_NOPAC = False

#: :func:`_lanes_step` on its common path (returns the number of lanes left to
#: :func:`_lanes_step_rare`)
_lanes_step_common = _jit(
    _copy_with(_lanes_step, "_lanes_step_common", _lanes_step.__doc__, _FULL=False, _UNIT=False)
)
#: :func:`_lanes_step_common` for a block without load-dependent tyres (of
#: :func:`step_prepared_lite`)
_lanes_step_common_unit = _jit(
    _copy_with(
        _lanes_step,
        "_lanes_step_common_unit",
        _lanes_step.__doc__,
        _FULL=False,
        _UNIT=True,
        _NOPAC=True,
    )
)
#: :func:`_lanes_step` with every branch, for the lanes marked ``W_RARE`` (of both steps:
#: it reads the load factors from ``ws``)
_lanes_step_rare = _jit(
    _copy_with(_lanes_step, "_lanes_step_rare", _lanes_step.__doc__, _FULL=True, _UNIT=False)
)
_lanes_control_unit = _jit(
    _copy_with(_lanes_control, "_lanes_control_unit", _lanes_control.__doc__, _UNIT=True)
)
_lanes_control = _jit(
    _copy_with(_lanes_control, "_lanes_control", _lanes_control.__doc__, _UNIT=False)
)
_lanes_index_unit = _jit(
    _copy_with(_lanes_index, "_lanes_index_unit", _lanes_index.__doc__, _UNIT=True, _NOPAC=True)
)
_lanes_index = _jit(
    _copy_with(_lanes_index, "_lanes_index", _lanes_index.__doc__, _UNIT=False, _NOPAC=False)
)
_PITCH = True  #: the constant of :func:`_lanes_loads` (False in :func:`_lanes_loads_flat`)
_lanes_loads_flat = _jit(
    _copy_with(_lanes_loads, "_lanes_loads_flat", _lanes_loads.__doc__, _PITCH=False)
)
_lanes_loads = _jit(_copy_with(_lanes_loads, "_lanes_loads", _lanes_loads.__doc__, _PITCH=True))


# ----------------------------------------------------------------------------- the step
@_inline
def step_lanes(st, pl, vp, krow, a_req, dt, live, ws, nl, any_ld, any_bosch, any_exact):
    """:func:`step_block` on the first ``nl`` lanes, with a caller's work array
    ``ws[NW * BS]`` and the block's feature flags (:func:`block_flags`) given."""
    nmax = prepare_lanes(pl, ws, dt, live, nl, any_exact)
    step_prepared(st, pl, vp, krow, a_req, live, ws, nl, nmax, any_ld, any_bosch)


@_inline
def prepare_lanes(pl, ws, dt, live, nl, any_exact):
    """The internal steps of a step ``dt`` (1.11b) and the lags' shares per lane into
    ``ws``; returns the largest number of internal steps of the live lanes.

    The fields it writes stay valid for every later step of the same ``dt`` and rows, so
    a driver of a fixed ``dt`` calls it once per run (hoisted out of the time loop), then
    :func:`step_prepared` per step, with lanes only ever leaving ``live``."""
    return _lanes_substeps(pl, ws, dt, live, nl, any_exact)


_ALL = True  #: the constant of :func:`step_prepared` (False in :func:`step_prepared_lite`)


@_inline
def step_prepared(st, pl, vp, krow, a_req, live, ws, nl, nmax, any_ld, any_bosch):
    """:func:`step_lanes` after :func:`prepare_lanes` (``nmax`` its result): the lanes'
    internal steps, the finished lanes masked."""
    n = np.int64(nmax)
    for sub in range(n):
        fsub = float(sub)
        if ws[W_PITCHED * BS] > 0.5:  # (prepare_lanes)
            _lanes_loads(st, pl, ws, live, fsub, nl)
        else:
            _lanes_loads_flat(st, pl, ws, live, fsub, nl)
        if _ALL and any_ld:
            _lanes_load_scales(st, pl, ws, nl)
        _lanes_control(st, pl, ws, a_req, nl)
        if _ALL and any_bosch:
            _lanes_bosch(st, pl, ws, live, fsub, nl)
        n_special, n_new = _lanes_index(st, pl, ws, nl)
        if _ALL and n_special > 0:
            _gather_special(st, ws, vp, krow, live, fsub, nl)
        if n_new > 0:
            _gather(ws, vp, krow, live, fsub, nl)
        if _lanes_step_common(st, pl, ws, live, fsub, nl) > 0:
            _lanes_step_rare(st, pl, ws, live, fsub, nl)


# The step without the features a default vehicle never uses: the load-dependent tyre
# (1.6b), the Bosch cycle (1.10b), the formula beyond the table and PAC2002 (1.6c).  Its
# branches on them are pruned at numba's IR level (``_ALL`` a constant False), so a caller
# of it compiles none of them (about 1.6 CPU-s of a cold run, bench_compile.py).  For a
# block whose rows use none of them (:func:`needs_full_step` False) it runs exactly the
# operations of step_prepared, whose branches on them are then never taken.
step_prepared_lite = _inline(
    _copy_with(
        step_prepared.py_func,
        "step_prepared_lite",
        ":func:`step_prepared` for rows without a load-dependent tyre, the Bosch cycle or "
        "PAC2002 (:func:`needs_full_step` False): ``any_ld`` and ``any_bosch`` ignored.",
        _ALL=False,
        _lanes_control=_lanes_control_unit,
        _lanes_index=_lanes_index_unit,
        _lanes_step_common=_lanes_step_common_unit,
    )
)


def needs_full_step(vp) -> bool:
    """Whether a row of ``vp`` (shape (m, NP)) uses the load-dependent tyre (1.6b), the
    Bosch cycle (1.10b) or PAC2002 (1.6c): then only :func:`step_prepared` steps it
    correctly, else :func:`step_prepared_lite` does the same, bit for bit, and compiles
    less.  The tests are those of :func:`block_flags` and :func:`.tyre.table_arg` (the
    formula beyond the table is reached only through the load factors (1.6b))."""
    vp = np.asarray(vp, dtype=np.float64).reshape(-1, vp.shape[-1])
    return bool(
        np.any(vp[:, P_LOAD_DEP] >= 0.5)
        or np.any(vp[:, P_ABS_BOSCH] >= 0.5)
        or np.any(vp[:, P_PAC] > 0.5)
    )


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
