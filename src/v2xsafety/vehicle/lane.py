"""One lane's step of the braking model on scalars: the pieces the block's lane loops
(:mod:`.block`) call per lane.

Every function here takes and returns floats and bools only, and makes its decisions as
selects (``x if c else y``, ``&``, ``|``): LLVM inlines them into the lane loops and
vectorizes those, so that a branch on one lane does not serialise the block
(docs/model.md, "Which loops vectorize").  Each one performs exactly the floating-point
operations of the row step it was cut from, in the same order; ``full`` (a constant at
every call) selects the arithmetic of the rare branches (see :func:`.block._lanes_step`).

* the slip cycle (1.10) and the Bosch cycle (1.10b) of the ABS: :func:`abs_phase_sel`,
  :func:`abs_cycle_sel`, :func:`bosch_axle_sel`;
* the axle loads (1.3), (1.3b): :func:`axle_loads`;
* the low-level controller (1.4), (1.8), (1.9b): :func:`controller`;
* the hydraulics (1.9), (1.9b): :func:`brake_torque_sel`, :func:`hydraulics`;
* the drive torque (1.8)-(1.8d): :func:`drive_torque`;
* the linearly implicit step (1.11), its force bound (1.11a) and guard (1.11c), the slip
  (1.5): :func:`jacobian`, :func:`rosenbrock`, :func:`bounded_step`, :func:`advance`,
  :func:`slips`.
"""

from __future__ import annotations

import numba as nb

from v2xsafety.vehicle.layout import (
    _JAC_EPS,
    _KAPPA_EPS,
    _OMEGA_EPS,
    ABS_APPLY,
    ABS_HOLD,
    ABS_HOLD_HIGH,
    ABS_HOLD_LOW,
    ABS_OFF,
    ABS_RELEASE,
    ABS_STEP,
    FULL_BRAKE_MPS2,
)

_jit = nb.njit(cache=True, fastmath=False, nogil=True, error_model="numpy")
# bounded_step (two solves) is larger than LLVM's inlining threshold: inlined at numba's
# IR level instead (a call left in a lane loop stops its vectorization)
_inline = nb.njit(cache=True, fastmath=False, nogil=True, error_model="numpy", inline="always")

# the phase codes as floats: the phase machines select among floats only (the phase is
# a float state), so their lane loops have no integer selects and conversions
_OFF = float(ABS_OFF)
_APPLY = float(ABS_APPLY)
_HOLD = float(ABS_HOLD)
_RELEASE = float(ABS_RELEASE)
_STEP = float(ABS_STEP)
_HOLD_LOW = float(ABS_HOLD_LOW)
_HOLD_HIGH = float(ABS_HOLD_HIGH)


# ------------------------------------------------------------------ the phase machines
@_jit
def abs_phase_sel(phase, slip, aw, t_req, t_now, active, s_rel, s_re, a_end):
    """Next phase of the slip cycle (1.10), as selects (``phase`` a float code).

    The same decisions as the branches of the row step: ``aw`` is the wheel's
    circumferential acceleration of the last step [m/s^2]; a wheel re-accelerating faster
    than ``a_end`` ends a release (hold) even above ``s_rel``.
    """
    res = phase
    res = _OFF if ((phase == _APPLY) & (t_now >= t_req)) else res
    res = _APPLY if ((phase == _HOLD) & (slip < s_re)) else res
    res = _HOLD if phase == _RELEASE else res
    rec = (aw > a_end) & ((phase == _RELEASE) | (phase == _HOLD))
    res = (_HOLD if rec else _RELEASE) if slip > s_rel else res
    off = (not active) | (t_req <= 0.0)
    return _OFF if off else res


@_jit
def abs_cycle_sel(phase, slip, aw, t_ph, t_req, t_now, active, s_l1, a_m, a_p, a_hi, t_hold):
    """Next phase of the Bosch control cycle (1.10b), as selects (``phase`` a float code).

    ``slip`` is the braking slip, ``aw`` the wheel's circumferential acceleration of the
    last step [m/s^2], ``t_ph`` the time spent in ``phase`` [s]; thresholds -a = -``a_m``,
    +a = ``a_p``, +A = ``a_hi``, lambda_1 = ``s_l1``.  Every phase's successor is computed
    and the one of ``phase`` selected (floats only: no branch, no integer select).
    """
    high = slip > s_l1
    below = aw < -a_m
    # phase 1 (ABS_OFF), build-up
    r_off = _RELEASE if high else (_HOLD if below else _OFF)
    # phase 2 (ABS_HOLD): held on -a until lambda_1
    r_hold = _RELEASE if high else (_OFF if aw >= -a_m else _HOLD)
    # phases 3 and 8 (ABS_RELEASE)
    r_rel = _HOLD_LOW if ((aw >= -a_m) & (slip <= s_l1)) else _RELEASE
    # phase 4 (ABS_HOLD_LOW)
    r_hl = _HOLD_LOW
    r_hl = (_RELEASE if high else _STEP) if t_ph >= t_hold else r_hl
    r_hl = _RELEASE if below else r_hl
    r_hl = _HOLD_HIGH if aw > a_p else r_hl
    r_hl = _APPLY if aw > a_hi else r_hl
    # phases 4 and 6 (ABS_HOLD_HIGH)
    r_hh = _APPLY if aw > a_hi else (_STEP if aw <= a_p else _HOLD_HIGH)
    # phase 5 (ABS_APPLY)
    r_ap = _OFF if t_now >= t_req else (_HOLD_HIGH if aw <= a_hi else _APPLY)
    # phase 7 (ABS_STEP)
    r_st = _RELEASE if (below | high) else (_OFF if t_now >= t_req else _STEP)
    res = r_st
    res = r_ap if phase == _APPLY else res
    res = r_hh if phase == _HOLD_HIGH else res
    res = r_hl if phase == _HOLD_LOW else res
    res = r_rel if phase == _RELEASE else res
    res = r_hold if phase == _HOLD else res
    res = r_off if phase == _OFF else res
    off = (not active) | (t_req <= 0.0)
    return _OFF if off else res


@_jit
def bosch_axle_sel(old, slip, aw, t_old, t_req, t_now, active, s_l1, a_m, a_p, a_hi, t_hold,
                   step_on, period, h):  # fmt: skip
    """(1.10b) one axle of a Bosch lane: (its next phase, the torque law of that phase
    (ABS_OFF .. ABS_RELEASE), the phase clock after the internal step ``h`` [s]).

    The phase clock ``t_old`` [s] restarts at a phase change; in the stepped re-increase
    (phase 7) the law is ABS_APPLY for ``step_on`` of every ``period`` and ABS_HOLD
    between."""
    ph = abs_cycle_sel(old, slip, aw, t_old, t_req, t_now, active, s_l1, a_m, a_p, a_hi,
                       t_hold)  # fmt: skip
    t = t_old if ph == old else 0.0
    stp = ph == _STEP
    tph = (_APPLY if (stp & (t < step_on)) else _HOLD) if ph >= _STEP else ph
    t += h
    t = t - period if (stp & (t >= period)) else t
    return ph, tph, t


# ----------------------------------------------------------------------- the axle loads
@_jit
def axle_loads(a_last, th, om, h, mg, fz0, ad_mh_l, mh_l, mh_pitch, k_p, c_p, h_iy, pden,
               inv_l, pitch):  # fmt: skip
    """(1.3) quasi-static or (1.3b) pitch-mode axle loads at the last step's acceleration
    ``a_last`` [m/s^2], and one semi-implicit Euler step ``h`` [s] of the pitch mode
    (``th`` [rad], ``om`` [rad/s]): returns (F_z,f, F_z,r [N], the new pitch angle and
    rate; used only where ``pitch``).

    ``h_iy = h / I_y`` and ``pden = 1 + h_iy C`` are the step's constants (prepared once
    per run, :func:`.block.prepare_lanes`: the same products the step made)."""
    fz_p = fz0 - ad_mh_l * a_last + (k_p * th + c_p * om) * inv_l
    om_n = (om - h_iy * (mh_pitch * a_last + k_p * th)) / pden
    fz_q = fz0 - mh_l * a_last
    fz_f = fz_p if pitch else fz_q
    fz_f = 0.0 if fz_f < 0.0 else (mg if fz_f > mg else fz_f)
    return fz_f, mg - fz_f, th + h * om_n, om_n


# ------------------------------------------------------------------------ the actuators
@_jit
def controller(a, v, r_e, drag, roll_mg, meff, share, share_r, tmax_f, tmax_r, td_max, ebd,
               ebd_k, ld_r, fz_r):  # fmt: skip
    """(1.4) road load, (1.8) low-level controller and (1.9b) EBD of a requested
    acceleration ``a`` [m/s^2] at speed ``v``: returns (front and rear brake torque
    requests, drive torque command [N m], the EBD cap [N m], the road load [N], its slope
    in v [N s/m]).

    The lane's constant products are given (prepared once per run, the same operations):
    ``roll_mg = f_r (M g)`` [N], ``share_r = 1 - share``, ``ebd_k = (keep R_e) D`` [m]."""
    moving = v > 0.0
    f_res = drag * v * v + roll_mg if moving else 0.0
    df_res = 2.0 * drag * v if moving else 0.0
    full = a <= FULL_BRAKE_MPS2
    f_need = meff * a + f_res
    bf = -f_need * share * r_e
    br = -f_need * share_r * r_e
    bf = tmax_f if bf > tmax_f else bf
    br = tmax_r if br > tmax_r else br
    tdc = f_need * r_e
    tdc = td_max if tdc > td_max else tdc
    brk = f_need < 0.0
    treq_f = tmax_f if full else (bf if brk else 0.0)
    treq_r = tmax_r if full else (br if brk else 0.0)
    td_cmd = 0.0 if (full | brk) else tdc
    # (1.9b) EBD: the rear request capped, the withheld torque to the front axle
    t_ebd = ebd_k * ld_r * fz_r
    t_ebd = t_ebd if ebd else 0.0
    cut = ebd & (treq_r > t_ebd)
    tf2 = treq_f + (treq_r - t_ebd)
    tf2 = tmax_f if tf2 > tmax_f else tf2
    treq_f = tf2 if (cut & (a > FULL_BRAKE_MPS2)) else treq_f
    treq_r = t_ebd if cut else treq_r
    return treq_f, treq_r, td_cmd, t_ebd, f_res, df_res


@_jit
def brake_torque_sel(phase, t_now, t_req, t_max, lag, lim, reap_dt, rel_dt):
    """Brake torque after one step of the hydraulics (1.9) under the torque law ``phase``
    (ABS_OFF: the lag, ABS_APPLY, ABS_HOLD, ABS_RELEASE), as selects; ``lim``,
    ``reap_dt``, ``rel_dt`` are the largest rate, the reapply rate and the release rate
    times the step dt [N m]."""
    dtq = (t_req - t_now) * lag
    dtq = lim if dtq > lim else (-lim if dtq < -lim else dtq)
    t_off = t_now + dtq
    t_ap = t_now + reap_dt
    t_ap = (t_req if t_req > t_now else t_now) if t_ap > t_req else t_ap
    t_ho = t_now if t_now < t_req else t_req
    t_re = t_now - rel_dt
    t_new = t_re
    t_new = t_ho if phase == _HOLD else t_new
    t_new = t_ap if phase == _APPLY else t_new
    t_new = t_off if phase == _OFF else t_new
    return 0.0 if t_new < 0.0 else (t_max if t_new > t_max else t_new)


@_jit
def hydraulics(tph_f, tph_r, tb_f0, tb_r0, treq_f, treq_r, tmax_f, tmax_r, lag, lim,
               reap_dt, rel_dt, ebd, t_ebd):  # fmt: skip
    """(1.9) both axles' brake torques after an internal step dt under their torque laws
    ``tph_*`` (the rates times dt: ``lim``, ``reap_dt``, ``rel_dt`` [N m]), (1.9b) a falling
    EBD cap ``t_ebd`` followed at the release rate."""
    tb_f = brake_torque_sel(tph_f, tb_f0, treq_f, tmax_f, lag, lim, reap_dt, rel_dt)
    tb_r = brake_torque_sel(tph_r, tb_r0, treq_r, tmax_r, lag, lim, reap_dt, rel_dt)
    lo = tb_r0 - rel_dt
    capped = t_ebd if t_ebd > lo else lo
    tb_r = capped if (ebd & (tb_r > t_ebd)) else tb_r
    return tb_f, tb_r


@_jit
def drive_torque(td_cmd, td0, lag_d, exact_d, dt, inv_tau_d, td_cap0, f_res, r_e, p_max, wf,
                 past, fz_f, mu1, d_peak, ld_f, tc_on, tc_re, wheel_v_max, full):  # fmt: skip
    """(1.8) the drive torque through the powertrain lag (explicit ``dt / tau_d``, or the
    exact share ``lag_d`` (1.11b)), its ceilings: the acceleration cap, the power limit
    (1.8b), traction control (1.8c) (``past``: the front slip beyond the peak) and the
    wheel-speed limit (1.8d).  Returns (T_d [N m], whether the power limit binds: with
    ``full=False`` its division is left out and the lane marked rare).  ``td_cap0 = M_eff
    a_cap`` [N] and ``tc_re = TC_CUT R_e`` [m] are the lane's constant products."""
    e_d = td_cmd - td0
    td = td0 + (e_d * lag_d if exact_d else e_d * dt * inv_tau_d)
    td = 0.0 if td < 0.0 else td
    td_cap = (td_cap0 + f_res) * r_e
    td = td_cap if td > td_cap else td
    pw = (wf > _OMEGA_EPS) & (td * wf > p_max)
    td = (p_max / wf if full else td) if pw else td
    td_tc = tc_re * fz_f * mu1 * ld_f if past else r_e * fz_f * d_peak * ld_f
    tc = (td > 0.0) & tc_on & (td > td_tc)
    td = (td_tc if td_tc > 0.0 else 0.0) if tc else td
    td = 0.0 if ((td > 0.0) & (r_e * wf > wheel_v_max)) else td
    return td, pw


# --------------------------------------------------------- the linearly implicit step
@_jit
def jacobian(fz_f, fz_r, dmu_f, dmu_r, r_e, wf, wr, v):
    """(1.11) the tyre-force Jacobian's factors ``q_k = F_z,k max(d mu / d kappa, 0) /
    m_k^2``, ``m_k = max(R_e omega_k, v, eps)``, with one division for both axles."""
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
    return g_f * mr2 * inv_m2, g_r * mf2 * inv_m2


@_jit
def rosenbrock(dt, dt2, v, wf, wr, r_e, r_e2, inv_m, inv_jf, inv_jr, td, tb_f, tb_r, fx_f,
               fx_r, f_res, df_res, q_f, q_r):  # fmt: skip
    """The closed-form linearly implicit step (1.11) of (omega_f, omega_r, v).

    ``q_k = F_z,k max(d mu / d kappa, 0) / m_k^2`` carries the tyre-force Jacobian;
    ``dt2 = dt dt``, ``r_e2 = R_e R_e`` (the lane's constants, prepared once per run).
    Returns (dv, d omega_f, d omega_r).
    """
    f_wf = (td - tb_f - r_e * fx_f) * inv_jf
    f_wr = (-tb_r - r_e * fx_r) * inv_jr
    f_v = (fx_f + fx_r - f_res) * inv_m
    rwf = r_e * wf
    rwr = r_e * wr
    a_f = r_e2 * v * q_f * inv_jf
    b_f = r_e * rwf * q_f * inv_jf
    c_f = r_e * v * q_f * inv_m
    a_r = r_e2 * v * q_r * inv_jr
    b_r = r_e * rwr * q_r * inv_jr
    c_r = r_e * v * q_r * inv_m
    dd = (rwf * q_f + rwr * q_r + df_res) * inv_m
    p_f = 1.0 + dt * a_f
    p_r = 1.0 + dt * a_r
    inv_p = 1.0 / (p_f * p_r)
    ip_f = p_r * inv_p
    ip_r = p_f * inv_p
    num = dt * f_v + dt2 * (c_f * f_wf * ip_f + c_r * f_wr * ip_r)
    den = 1.0 + dt * dd - dt2 * (c_f * b_f * ip_f + c_r * b_r * ip_r)
    dv = num / den
    dwf = (dt * f_wf + dt * b_f * dv) * ip_f
    dwr = (dt * f_wr + dt * b_r * dv) * ip_r
    return dv, dwf, dwr


@_inline
def bounded_step(dt, dt2, v, wf, wr, r_e, r_e2, inv_m, inv_jf, inv_jr, td, tb_f, tb_r, fx_f,
                 fx_r, f_res, df_res, q_f, q_r, cap_f, cap_r, full):  # fmt: skip
    """(1.11), (1.11a) the step of (v, omega_f, omega_r), the linearised force bounded by
    the road's peak ``cap_*``: a second pass with the saturated axle's force held at the
    bound (only with ``full``; else the lane is marked rare).  Returns (dv, d omega_f,
    d omega_r, the forces F_x,f, F_x,r [N] the step used, whether an axle saturated)."""
    dv, dwf, dwr = rosenbrock(dt, dt2, v, wf, wr, r_e, r_e2, inv_m, inv_jf, inv_jr, td, tb_f,
                              tb_r, fx_f, fx_r, f_res, df_res, q_f, q_r)  # fmt: skip
    lin_f = fx_f + q_f * r_e * (v * dwf - wf * dv)
    lin_r = fx_r + q_r * r_e * (v * dwr - wr * dv)
    sat_f = (lin_f > cap_f) | (lin_f < -cap_f)
    sat_r = (lin_r > cap_r) | (lin_r < -cap_r)
    fx_f = (cap_f if lin_f > 0.0 else -cap_f) if sat_f else fx_f
    q_f = 0.0 if sat_f else q_f
    fx_r = (cap_r if lin_r > 0.0 else -cap_r) if sat_r else fx_r
    q_r = 0.0 if sat_r else q_r
    dv2, dwf2, dwr2 = rosenbrock(dt, dt2, v, wf, wr, r_e, r_e2, inv_m, inv_jf, inv_jr, td,
                                 tb_f, tb_r, fx_f, fx_r, f_res, df_res, q_f, q_r)  # fmt: skip
    sat = sat_f | sat_r
    dv = dv2 if (sat & full) else dv
    dwf = dwf2 if (sat & full) else dwf
    dwr = dwr2 if (sat & full) else dwr
    return dv, dwf, dwr, fx_f, fx_r, sat


@_jit
def cap(cap_d, ld, fz):
    """(1.11a) the bound of an axle's force [N]: CAP_TOL times its peak D lambda_D F_z
    (``cap_d = CAP_TOL D``, the lane's constant)."""
    return cap_d * ld * fz


@_jit
def advance(v, wf, wr, dv, dwf, dwr, r_e, td, tb_f, tb_r, kp_f, kp_r, full):
    """The new (v, omega_f, omega_r) of a step: wheels not reversing, the stop with its
    lock (1.12), the guard (1.11c) (a braked wheel does not overtake the road by more than
    its peak slip ``kp_* = kappa* / lambda_B``; with ``full=False`` only detected).
    Returns (v, omega_f, omega_r, whether the front and rear guards bind)."""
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
    mov = v_new > 0.0
    rwf = r_e * wf
    rwr = r_e * wr
    gf = mov & (td <= tb_f) & (rwf <= v) & (r_e * wf_new - v_new > kp_f * (r_e * wf_new))
    gr = mov & (rwr <= v) & (r_e * wr_new - v_new > kp_r * (r_e * wr_new))
    wf_new = (v_new / r_e if full else wf_new) if gf else wf_new
    wr_new = (v_new / r_e if full else wr_new) if gr else wr_new
    return v_new, wf_new, wr_new, gf, gr


@_jit
def slips(r_e, wf, wr, v, full):
    """(1.5) both axles' slips with one division (0 at standstill: with ``full=False`` the
    standstill case is only detected).  Returns (kappa_f, kappa_r, whether both wheels
    are above the standstill threshold)."""
    rwf = r_e * wf
    rwr = r_e * wr
    mf = rwf if rwf > v else v
    mr = rwr if rwr > v else v
    both = (mf >= _KAPPA_EPS) & (mr >= _KAPPA_EPS)
    inv = 1.0 / (mf * mr)
    k_f1 = (rwf - v) * mr * inv
    k_r1 = (rwr - v) * mf * inv
    k_f2 = 0.0 if mf < _KAPPA_EPS else (rwf - v) / mf
    k_r2 = 0.0 if mr < _KAPPA_EPS else (rwr - v) / mr
    kf = k_f1 if both else (k_f2 if full else k_f1)
    kr = k_r1 if both else (k_r2 if full else k_r1)
    return kf, kr, both
