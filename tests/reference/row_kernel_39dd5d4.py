"""FROZEN pre-block reference (test-only): the AoS row kernel of the braking model as it was
on main at 39dd5d4, before the structure-of-arrays block step (issue 20).

Used by tests/test_vehicle_block.py as the bit-identity oracle of
:func:`v2xsafety.vehicle.kernels.step_block`.  Do not edit or "fix" it: any change to the
physics belongs in ``src/v2xsafety/vehicle``, and then this oracle is replaced on purpose.
Only the docstring is new; the code below is the original ``vehicle/kernels.py``.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from v2xsafety.constants import G  # gravitational acceleration [m/s^2]

# --------------------------------------------------------------------------- state
S_X = 0  #: position [m]
S_V = 1  #: longitudinal speed v [m/s], >= 0
S_A = 2  #: measured longitudinal acceleration of the last step, (v_new - v) / dt [m/s^2]
S_OMEGA_F = 3  #: front axle angular speed omega_f [rad/s], >= 0
S_OMEGA_R = 4  #: rear axle angular speed omega_r [rad/s], >= 0
S_KAPPA_F = 5  #: front slip ratio (R_e omega_f - v) / max(R_e omega_f, v) [-], eq. (1.5)
S_KAPPA_R = 6  #: rear slip ratio [-]
S_TB_F = 7  #: applied front brake torque [N m], >= 0
S_TB_R = 8  #: applied rear brake torque [N m], >= 0
S_ABS_F = 9  #: front ABS phase code (ABS_OFF, ABS_APPLY, ABS_HOLD, ABS_RELEASE)
S_ABS_R = 10  #: rear ABS phase code
S_TD = 11  #: drive torque on the front axle [N m], >= 0
S_FX_F = 12  #: front longitudinal tyre force of the last step [N]
S_FX_R = 13  #: rear longitudinal tyre force of the last step [N]
S_FZ_F = 14  #: front normal load of the last step [N]
S_FZ_R = 15  #: rear normal load of the last step [N]
S_PITCH = 16  #: pitch angle theta of the sprung body, nose down positive [rad], eq. (1.3b)
S_PITCH_RATE = 17  #: pitch rate d theta / dt [rad/s], eq. (1.3b)
S_AW_F = 18  #: front wheel circumferential acceleration R_e d omega_f / dt of the last step [m/s^2]
S_AW_R = 19  #: rear wheel circumferential acceleration of the last step [m/s^2]
S_ABS_T_F = 20  #: time the front ABS has spent in its phase (``abs.cycle = "bosch"``) [s], (1.10b)
S_ABS_T_R = 21  #: time the rear ABS has spent in its phase [s], (1.10b)
NS = 22  #: number of state columns

STATE_NAMES = (
    "x_m", "v_mps", "a_mps2", "omega_front_radps", "omega_rear_radps", "slip_front",
    "slip_rear", "brake_torque_front_nm", "brake_torque_rear_nm", "abs_front", "abs_rear",
    "drive_torque_nm", "fx_front_n", "fx_rear_n", "fz_front_n", "fz_rear_n", "pitch_rad",
    "pitch_rate_radps", "wheel_accel_front_mps2", "wheel_accel_rear_mps2", "abs_time_front_s",
    "abs_time_rear_s",
)  # fmt: skip

# ABS phase codes (eq. 1.10)
ABS_OFF = 0  #: not modulating: the brake follows the request through the hydraulic lag
ABS_APPLY = 1  #: reapply: torque rises at the reapply rate
ABS_HOLD = 2  #: hold: torque kept
ABS_RELEASE = 3  #: release: torque dumped at the largest rate
# further phase codes of the Bosch control cycle (1.10b), ``abs.cycle = "bosch"``; there
# ABS_OFF is the initial build-up (phase 1), ABS_HOLD the hold on -a (phase 2), ABS_RELEASE
# the pressure reduction (phases 3 and 8) and ABS_APPLY the increase above +A (phase 5)
ABS_STEP = 4  #: stepped re-increase: pulses at the step rate separated by holds (phase 7)
ABS_HOLD_LOW = 5  #: hold after a release, waiting for +a (phase 4)
ABS_HOLD_HIGH = 6  #: hold while the wheel acceleration is above +a (phases 4 and 6)

# ---------------------------------------------------------------------- parameters
P_MASS = 0  #: M [kg]
P_MEFF = 1  #: M + (J_f + J_r) / R_e^2 [kg], the inertia the feed-forward accelerates
P_WHEELBASE = 2  #: L [m]
P_LF = 3  #: CG to front axle l_f [m]
P_H = 4  #: CG height h [m]
P_RE = 5  #: R_e [m]
P_JF = 6  #: J_f [kg m^2]
P_JR = 7  #: J_r [kg m^2]
P_DRAG = 8  #: 0.5 rho c_d A_f [kg/m]
P_ROLL = 9  #: f_r [-]
P_TD_MAX = 10  #: largest drive torque [N m]
P_TAU_D = 11  #: powertrain time constant [s]
P_MF_B = 12  #: Magic Formula B
P_MF_C = 13  #: Magic Formula C
P_MF_D = 14  #: Magic Formula D (peak friction, friction_scale applied)
P_MF_E = 15  #: Magic Formula E
P_KAPPA_PEAK = 16  #: slip of the force peak kappa* [-], eq. (1.7)
P_TAU_P = 17  #: brake pressure build-up time constant tau_p [s]
P_TB_MAX_F = 18  #: largest front brake torque [N m]
P_TB_MAX_R = 19  #: largest rear brake torque [N m]
P_TB_RATE = 20  #: largest brake torque rate [N m/s]
P_SHARE_F = 21  #: front share of the brake force [-]
P_ABS_ON = 22  #: 1.0 if ABS enabled, else 0.0
P_SLIP_REL = 23  #: |slip| above which ABS releases [-]
P_SLIP_REAPPLY = 24  #: |slip| below which ABS reapplies [-]
P_REAPPLY_RATE = 25  #: ABS reapply torque rate [N m/s]
P_ABS_CUTOFF = 26  #: ABS cut-off speed [m/s]
P_INV_M = 27  #: 1 / M [1/kg]
P_INV_JF = 28  #: 1 / J_f [1/(kg m^2)]
P_INV_JR = 29  #: 1 / J_r [1/(kg m^2)]
P_FZ0_F = 30  #: static front load M g (L - l_f) / L [N]
P_MH_L = 31  #: load transfer per unit deceleration M h / L [kg]
P_INV_TAU_P = 32  #: 1 / tau_p [1/s]
P_INV_TAU_D = 33  #: 1 / tau_d [1/s]
P_ACCEL_CAP = 34  #: ceiling of the acceleration the drive torque may produce [m/s^2] (inf: none)
P_POWER = 35  #: largest drive power P_max [W] at the driven wheels, eq. (1.8b) (inf: none)
P_TC_ON = 36  #: 1.0 if traction control is on, else 0.0, eq. (1.8c)
P_FZ_NOM = 37  #: nominal axle load F_z0 of the load-dependent tyre, eq. (1.6b) [N]
P_PDX2 = 38  #: load dependence of the peak friction p_Dx2 [-], eq. (1.6b)
P_PKX2R = 39  #: p_Kx2 / p_Kx1, load dependence of the slip stiffness [-], eq. (1.6b)
P_PKX3 = 40  #: p_Kx3, exponential load dependence of the slip stiffness [-], eq. (1.6b)
P_LOAD_DEP = 41  #: 1.0 if the tyre curve depends on the load (any of p_Dx2, p_Kx2, p_Kx3 != 0)
P_H_MAX = 42  #: largest internal step h_max [s] the actuators and wheels need, eq. (1.11b)
P_PITCH_ON = 43  #: 1.0 for the pitch mode (1.3b) (``load_transfer = "pitch"``), 0.0 for (1.3)
P_INV_IY = 44  #: 1 / I_y, inverse pitch inertia of the sprung body [1/(kg m^2)], eq. (1.3b)
P_K_PITCH = 45  #: pitch stiffness K = k_f l_f^2 + k_r l_r^2 [N m/rad], eq. (1.3b)
P_C_PITCH = 46  #: pitch damping C = c_f l_f^2 + c_r l_r^2 [N m s/rad], eq. (1.3b)
P_EPS_AD = 47  #: anti-dive share eps of the load transfer carried by the linkages [-]
P_MH_PITCH = 48  #: (1 - eps) M h, pitch moment per unit deceleration [kg m], eq. (1.3b)
P_AD_MH_L = 49  #: eps M h / L, instantaneous (linkage) transfer per unit deceleration [kg]
P_INV_L = 50  #: 1 / L [1/m]
P_ABS_BOSCH = 51  #: 1.0 for the Bosch control cycle (1.10b) (``abs.cycle = "bosch"``), 0.0 (1.10)
P_AW_MINUS = 52  #: a: pressure held when the wheel acceleration falls below -a [m/s^2], (1.10b)
P_AW_PLUS = 53  #: +a: the wheel acceleration of the holds of phases 4 and 6 [m/s^2], (1.10b)
P_AW_PLUS_HI = 54  #: +A: pressure re-increased above it (phase 5) [m/s^2], (1.10b)
P_SLIP_L1 = 55  #: lambda_1: braking slip above which the pressure is released [-], (1.10b)
P_STEP_RATE = 56  #: torque rate of the re-increase pulses and of phase 5 [N m/s], (1.10b)
P_STEP_ON = 57  #: on-time of one re-increase pulse [s], (1.10b)
P_STEP_PERIOD = 58  #: on-time + hold time of one re-increase pulse [s], (1.10b)
P_HOLD_LOW = 59  #: longest hold of phase 4 before the slip decides [s], (1.10b)
P_ABS_REL_RATE = 60  #: torque rate of the ABS release, min(actuator rate, abs.release_rate) [N m/s]
P_EBD_ON = 61  #: 1.0 for ``brakes.distribution = "ebd"`` (rear torque capped, eq. 1.9b), else 0.0
P_EBD_KEEP = 62  #: 1 - brakes.ebd_margin: share of the rear axle's peak force EBD allows [-]
P_WHEEL_V_MAX = 63  #: driven-wheel surface speed R_e omega_f above which the drive is cut [m/s]
P_PAC = 64  #: 1.0 for the full PAC2002 pure-slip force (1.6c) of a .tir file, else 0.0
P_PAC_FZ0 = 65  #: nominal axle load 2 LFZO FNOMIN of (1.6c) [N]
P_PCX = 66  #: C_x = PCX1 LCX, (1.6c)
P_PDX1 = 67  #: PDX1 LMUX (x friction_scale), (1.6c)
P_PDX2 = 68  #: PDX2 LMUX (x friction_scale), (1.6c)
P_PEX1 = 69  #: PEX1 LEX, (1.6c)
P_PEX2 = 70  #: PEX2 LEX, (1.6c)
P_PEX3 = 71  #: PEX3 LEX, (1.6c)
P_PEX4 = 72  #: PEX4, (1.6c)
P_PKX1 = 73  #: PKX1 LKX, (1.6c)
P_PKX2 = 74  #: PKX2 LKX, (1.6c)
P_PKX3 = 75  #: PKX3, (1.6c)
P_PHX1 = 76  #: PHX1 LHX, horizontal shift S_Hx at the nominal load, (1.6c)
P_PHX2 = 77  #: PHX2 LHX, (1.6c)
P_PVX1 = 78  #: PVX1 LVX LMUX (x friction_scale), vertical shift S_Vx / F_z at the nominal load
P_PVX2 = 79  #: PVX2 LVX LMUX (x friction_scale), (1.6c)
P_ABS_A_END = 80  #: slip cycle: wheel acceleration that ends a release [m/s^2] (inf: none), (1.10)
P_TAB = P_ABS_A_END + 1  #: first column of the tabulated Magic Formula, eq. (1.6a)
N_TAB = 256  #: intervals of the table on |kappa| in [0, 1]
NP = P_TAB + 2 * (N_TAB + 1)  #: number of parameter columns (value, slope per node)

FULL_BRAKE_MPS2 = -1.0e3  #: a_req at or below this means full braking [m/s^2]
_KAPPA_EPS = 1.0e-6  #: R omega, v below this [m/s]: slip defined as 0 (standstill)
_JAC_EPS = 1.0e-3  #: floor of max(R omega, v) in the Jacobian [m/s]
_SCALE_MIN = 0.05  #: floor of the load-dependence factors of eq. (1.6b) [-]
TC_CUT = 0.8  #: share of the locked-wheel tyre torque the traction control keeps past the peak
_OMEGA_EPS = 1.0e-3  #: wheel speed below which the power limit (1.8b) is not applied [rad/s]
CAP_TOL = 1.03  #: bound of the linearised tyre force, eq. (1.11a): 1.03 x the peak
MAX_SUBSTEPS = 10000  #: ceiling of the internal steps per dt, eq. (1.11b)

# outputs of the batch driver
M_DIST = 0  #: stopping distance [m]
M_TIME = 1  #: stopping time [s]
M_MAX_DECEL = 2  #: largest measured deceleration [m/s^2]
M_MFDD = 3  #: mean fully developed deceleration (UN R13-H, between 0.8 v0 and 0.1 v0) [m/s^2]
M_SLIP_F = 4  #: largest |front slip| while v > V_MOVING [-]
M_SLIP_R = 5  #: largest |rear slip| while v > V_MOVING [-]
M_ABS_S = 6  #: time with some axle's ABS modulating [s]
M_LOCK_S = 7  #: time with some axle locked while v > V_MOVING [s]
M_STOPPED = 8  #: 1.0 if the vehicle stopped within the step budget
M_STEPS = 9  #: integration steps simulated
M_AVG_DECEL = 10  #: average deceleration v0^2 / (2 s) over the whole stop [m/s^2]
NM = 11
V_MOVING = 1.0  #: speed above which slip and lock are counted [m/s]
LOCK_SLIP = 0.99  #: |slip| at or above which an axle counts as locked [-]

_jit = nb.njit(cache=True, fastmath=False, nogil=True, error_model="numpy")
# Helpers are inlined at the numba-IR level into their callers: a call between
# njit functions that takes arrays costs reference-count calls, several times
# the arithmetic of a step.
_inline = nb.njit(cache=True, fastmath=False, nogil=True, error_model="numpy", inline="always")


@_jit
def magic_formula(kappa, b, c, d, e):
    """Friction coefficient mu(kappa) and its derivative d mu / d kappa, eq. (1.6).

    Parameters
    ----------
    kappa : float
        Slip ratio [-].
    b, c, d, e : float
        Magic Formula stiffness, shape, peak and curvature factors.

    Returns
    -------
    mu, dmu : float
        Friction coefficient [-] (sign of ``kappa``) and its slope [-].
    """
    bk = b * kappa
    at = math.atan(bk)
    inner = bk - e * (bk - at)
    phi = math.atan(inner)
    mu = d * math.sin(c * phi)
    dinner = b - e * (b - b / (1.0 + bk * bk))
    dmu = d * c * math.cos(c * phi) * dinner / (1.0 + inner * inner)
    return mu, dmu


@_inline
def mf_table(vp, i, kappa):
    """mu(kappa) and d mu / d kappa from row ``i``'s Magic Formula table, eq. (1.6a).

    Piecewise cubic Hermite interpolation of the exact formula (1.6) on
    ``N_TAB`` equal intervals of |kappa| in [0, 1] (nodes hold the exact value
    and slope), using mu(-kappa) = -mu(kappa).  Interpolation error < 2e-6 in mu for
    every preset (tested); much cheaper than evaluating (1.6) with its two atan, sin, cos.
    """
    s = kappa if kappa >= 0.0 else -kappa
    u = s * N_TAB
    j = int(u)
    if j >= N_TAB:
        j = N_TAB - 1
    t = u - j
    hh = 1.0 / N_TAB
    base = P_TAB + 2 * j
    y0 = vp[i, base]
    m0 = vp[i, base + 1] * hh
    y1 = vp[i, base + 2]
    m1 = vp[i, base + 3] * hh
    t2 = t * t
    t3 = t2 * t
    val = (2.0 * t3 - 3.0 * t2 + 1.0) * y0 + (t3 - 2.0 * t2 + t) * m0
    val += (3.0 * t2 - 2.0 * t3) * y1 + (t3 - t2) * m1
    der = (6.0 * t2 - 6.0 * t) * (y0 - y1) + (3.0 * t2 - 4.0 * t + 1.0) * m0
    der += (3.0 * t2 - 2.0 * t) * m1
    der *= N_TAB
    if kappa < 0.0:
        val = -val
    return val, der


@_inline
def slip_ratio(omega, v, r_e):
    """kappa = (R_e omega - v) / max(R_e omega, v), eq. (1.5); 0 at standstill."""
    rw = r_e * omega
    m = rw if rw > v else v
    if m < _KAPPA_EPS:
        return 0.0
    return (rw - v) / m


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
    """:func:`init_state` with the parameters in row ``k`` of ``vp``."""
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


@_inline
def _abs_phase(phase, slip, aw, t_req, t_now, active, s_rel, s_re, a_end):
    """Next ABS phase of one axle from its braking slip ``slip`` = -kappa, eq. (1.10).

    ``aw`` is the wheel's circumferential acceleration of the last step [m/s^2]: a wheel
    re-accelerating faster than ``a_end`` is recovering, so a release ends (hold) even
    while the slip is still above ``s_rel`` (``a_end = inf``, the default actuator: never).
    """
    if not active or t_req <= 0.0:
        return ABS_OFF
    if slip > s_rel:
        if aw > a_end and (phase == ABS_RELEASE or phase == ABS_HOLD):
            return ABS_HOLD
        return ABS_RELEASE
    if phase == ABS_RELEASE:
        return ABS_HOLD
    if phase == ABS_HOLD and slip < s_re:
        return ABS_APPLY
    if phase == ABS_APPLY and t_now >= t_req:
        return ABS_OFF
    return phase


@_inline
def _abs_cycle(phase, slip, aw, t_ph, t_req, t_now, active, s_l1, a_m, a_p, a_hi, t_hold):
    """Next phase of one axle in the Bosch control cycle (1.10b).

    ``slip`` is the braking slip -kappa, ``aw`` the wheel's circumferential acceleration
    R_e d omega / dt of the last step [m/s^2], ``t_ph`` the time spent in ``phase`` [s];
    thresholds -a = -``a_m``, +a = ``a_p``, +A = ``a_hi``, lambda_1 = ``s_l1``.
    """
    if not active or t_req <= 0.0:
        return ABS_OFF
    if phase == ABS_OFF:  # phase 1, build-up through (1.9)
        if slip > s_l1:
            return ABS_RELEASE
        if aw < -a_m:
            return ABS_HOLD
        return ABS_OFF
    if phase == ABS_HOLD:  # phase 2: held on -a until lambda_1
        if slip > s_l1:
            return ABS_RELEASE
        if aw >= -a_m:  # -a passed in the stable range: the build-up goes on
            return ABS_OFF
        return ABS_HOLD
    if phase == ABS_RELEASE:  # phases 3 and 8: until the deceleration is back above -a
        if aw >= -a_m and slip <= s_l1:  # (and the slip back below lambda_1)
            return ABS_HOLD_LOW
        return ABS_RELEASE
    if phase == ABS_HOLD_LOW:  # phase 4
        if aw > a_hi:
            return ABS_APPLY
        if aw > a_p:
            return ABS_HOLD_HIGH
        if aw < -a_m:
            return ABS_RELEASE
        if t_ph >= t_hold:  # no +a within the hold: the slip decides (low friction)
            return ABS_RELEASE if slip > s_l1 else ABS_STEP
        return ABS_HOLD_LOW
    if phase == ABS_HOLD_HIGH:  # phases 4 and 6: held while above +a
        if aw > a_hi:
            return ABS_APPLY
        if aw <= a_p:
            return ABS_STEP
        return ABS_HOLD_HIGH
    if phase == ABS_APPLY:  # phase 5: increase while above +A
        if t_now >= t_req:
            return ABS_OFF
        if aw <= a_hi:
            return ABS_HOLD_HIGH
        return ABS_APPLY
    # ABS_STEP, phase 7: pulses until -a (phase 8: release at once, without lambda_1)
    if aw < -a_m or slip > s_l1:
        return ABS_RELEASE
    if t_now >= t_req:
        return ABS_OFF
    return ABS_STEP


@_inline
def _brake_torque(phase, t_now, t_req, t_max, lag, rate, reapply, release, dt):
    """Brake torque after one step of the hydraulics, eq. (1.9), modulated by ABS.

    ``lag`` is dt / tau_p; ``rate`` the actuator's largest torque rate (unmodulated
    build-up), ``reapply`` and ``release`` the ABS's own gradients (each at most
    ``rate``, :func:`v2xsafety.vehicle.braking.pack_vehicle_params`) [N m/s].
    """
    if phase == ABS_OFF:
        dtq = (t_req - t_now) * lag
        lim = rate * dt
        if dtq > lim:
            dtq = lim
        elif dtq < -lim:
            dtq = -lim
        t_new = t_now + dtq
    elif phase == ABS_APPLY:
        t_new = t_now + reapply * dt
        if t_new > t_req:
            t_new = t_req if t_req > t_now else t_now
    elif phase == ABS_HOLD:
        t_new = t_now if t_now < t_req else t_req
    else:
        t_new = t_now - release * dt
    if t_new < 0.0:
        t_new = 0.0
    elif t_new > t_max:
        t_new = t_max
    return t_new


@_inline
def load_scales(vp, k, fz):
    """Load-dependence factors (lambda_D, lambda_B) of the tyre curve at axle load ``fz``
    [N], eq. (1.6b); (1, 1) for a load-independent tyre.

    ``mu(kappa; F_z) = lambda_D mu_0(lambda_B kappa)`` with ``mu_0`` the curve at the
    nominal load, ``lambda_D = 1 + p_Dx2 df_z`` and
    ``lambda_B = (1 + (p_Kx2 / p_Kx1) df_z) exp(p_Kx3 df_z) / lambda_D``,
    ``df_z = (F_z - F_z0) / F_z0``; both floored at 0.05.
    """
    if vp[k, P_LOAD_DEP] < 0.5:
        return 1.0, 1.0
    fz0 = vp[k, P_FZ_NOM]
    dfz = (fz - fz0) / fz0
    lam_d = 1.0 + vp[k, P_PDX2] * dfz
    if lam_d < _SCALE_MIN:
        lam_d = _SCALE_MIN
    lam_b = (1.0 + vp[k, P_PKX2R] * dfz) * math.exp(vp[k, P_PKX3] * dfz) / lam_d
    if lam_b < _SCALE_MIN:
        lam_b = _SCALE_MIN
    return lam_d, lam_b


@_inline
def tyre_mu(vp, k, kappa, lam_d, lam_b):
    """mu(kappa; F_z) and d mu / d kappa at the load factors of eq. (1.6b).

    The table (1.6a) when the tyre is load-independent (exactly the same arithmetic);
    else ``lambda_D mu_0(lambda_B kappa)``, from the table while |lambda_B kappa| <= 1
    and from the formula (1.6) beyond.
    """
    if lam_d == 1.0 and lam_b == 1.0:
        return mf_table(vp, k, kappa)
    x = lam_b * kappa
    if -1.0 <= x <= 1.0:
        mu, dmu = mf_table(vp, k, x)
    else:
        mu, dmu = magic_formula(x, vp[k, P_MF_B], vp[k, P_MF_C], vp[k, P_MF_D], vp[k, P_MF_E])
    return lam_d * mu, lam_d * lam_b * dmu


@_jit
def pac_mu(vp, k, kappa, fz):
    """F_x0 / F_z and its slope in kappa, the PAC2002 / MF-Tyre 5.2 longitudinal force in
    pure slip at axle load ``fz`` [N], eq. (1.6c) (Pacejka, Tyre and Vehicle Dynamics, 2nd
    ed., sec. 4.3.2, eqs. 4.E9-4.E18, at zero camber and no turn slip).

    ``kappa_x = kappa + S_Hx``, ``S_Hx = p_Hx1 + p_Hx2 df_z``; ``C_x = p_Cx1``;
    ``mu_x = p_Dx1 + p_Dx2 df_z``; ``E_x = (p_Ex1 + p_Ex2 df_z + p_Ex3 df_z^2)
    (1 - p_Ex4 sgn kappa_x) <= 1``; ``K_x / F_z = (p_Kx1 + p_Kx2 df_z) exp(p_Kx3 df_z)``;
    ``B_x = K_x / (C_x D_x)``; ``S_Vx / F_z = p_Vx1 + p_Vx2 df_z``;
    ``F_x0 / F_z = mu_x sin(C_x atan(B_x kappa_x - E_x (B_x kappa_x - atan(B_x kappa_x))))
    + S_Vx / F_z``, the scaling factors lambda folded into the columns ``P_P*X*``.
    """
    fz0 = vp[k, P_PAC_FZ0]
    dfz = (fz - fz0) / fz0
    kx = kappa + vp[k, P_PHX1] + vp[k, P_PHX2] * dfz
    c = vp[k, P_PCX]
    mux = vp[k, P_PDX1] + vp[k, P_PDX2] * dfz
    lo = _SCALE_MIN * vp[k, P_PDX1]
    if mux < lo:  # as lambda_D of (1.6b); never reached where check_load_dependence passed
        mux = lo
    sgn = 1.0 if kx > 0.0 else (-1.0 if kx < 0.0 else 0.0)
    e = (vp[k, P_PEX1] + vp[k, P_PEX2] * dfz + vp[k, P_PEX3] * dfz * dfz) * (
        1.0 - vp[k, P_PEX4] * sgn
    )
    if e > 1.0:
        e = 1.0
    kk = (vp[k, P_PKX1] + vp[k, P_PKX2] * dfz) * math.exp(vp[k, P_PKX3] * dfz)
    klo = _SCALE_MIN * vp[k, P_PKX1]
    if kk < klo:
        kk = klo
    mu, dmu = magic_formula(kx, kk / (c * mux), c, mux, e)
    return mu + vp[k, P_PVX1] + vp[k, P_PVX2] * dfz, dmu


@_inline
def _rosenbrock(dt, v, wf, wr, r_e, inv_m, inv_jf, inv_jr, td, tb_f, tb_r, fx_f, fx_r,
                f_res, df_res, q_f, q_r):  # fmt: skip
    """The closed-form linearly implicit step (1.11) of (omega_f, omega_r, v).

    ``q_k = F_z,k max(d mu / d kappa, 0) / m_k^2`` carries the tyre-force Jacobian.
    Returns (dv, d omega_f, d omega_r).
    """
    # right-hand sides (1.1), (1.2)
    f_wf = (td - tb_f - r_e * fx_f) * inv_jf
    f_wr = (-tb_r - r_e * fx_r) * inv_jr
    f_v = (fx_f + fx_r - f_res) * inv_m
    rwf = r_e * wf
    rwr = r_e * wr
    # g * d kappa / d omega = q R v,  -g * d kappa / d v = q R omega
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


@_inline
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
    When ``dt`` exceeds the internal step ``h_max = vp[k, P_H_MAX]`` the step is made of
    ``n = ceil(dt / h_max)`` equal internal steps (1.11b), each the full sequence of
    :func:`_substep` with the same request; ``n = 1`` (every default vehicle at
    dt = 1 ms) is exactly one :func:`_substep` of ``dt``.
    """
    h_max = vp[k, P_H_MAX]
    n = 1
    h = dt
    if dt > h_max:
        n = int(math.ceil(dt / h_max))
        if n > MAX_SUBSTEPS:
            n = MAX_SUBSTEPS
        h = dt / n
    for _ in range(n):  # one inlined copy of the step (compile time)
        _substep(state, i, a_req, vp, k, h)


@_inline
def _substep(state, i, a_req, vp, k, dt):
    """One internal step ``dt`` [s] of vehicle row ``i`` (see :func:`vehicle_step_row`).

    Order: loads from the last measured acceleration, quasi-static (1.3) or through the
    pitch mode (1.3b) (whose state then advances one semi-implicit Euler step), load
    factors (1.6b),
    low-level controller (1.8), ABS phase (1.10), brake hydraulics (1.9), drive
    torque with its power limit (1.8b) and traction control (1.8c), tyre forces (1.6),
    then one linearly implicit Euler step of wheels and chassis (1.11) with the tyre
    forces bounded by the road's peak (1.11a), and the standstill hold (1.12).
    """
    m = vp[k, P_MASS]
    mg = m * G
    r_e = vp[k, P_RE]
    inv_m = vp[k, P_INV_M]
    inv_jf = vp[k, P_INV_JF]
    inv_jr = vp[k, P_INV_JR]

    v = state[i, S_V]
    wf = state[i, S_OMEGA_F]
    wr = state[i, S_OMEGA_R]

    a_last = state[i, S_A]
    if vp[k, P_PITCH_ON] > 0.5:
        # (1.3b) pitch mode: the load from the body's pitch state and the linkages' share,
        # then one semi-implicit Euler step of I_y theta'' = (1 - eps) M (-a) h - K theta
        # - C theta' (damping implicit, stiffness explicit; stable while h omega_p < 2)
        th = state[i, S_PITCH]
        om = state[i, S_PITCH_RATE]
        k_p = vp[k, P_K_PITCH]
        c_p = vp[k, P_C_PITCH]
        inv_iy = vp[k, P_INV_IY]
        fz_f = vp[k, P_FZ0_F] - vp[k, P_AD_MH_L] * a_last + (k_p * th + c_p * om) * vp[k, P_INV_L]
        om = (om - dt * inv_iy * (vp[k, P_MH_PITCH] * a_last + k_p * th)) / (
            1.0 + dt * inv_iy * c_p
        )
        state[i, S_PITCH] = th + dt * om
        state[i, S_PITCH_RATE] = om
    else:
        # (1.3) quasi-static load transfer from the last measured acceleration
        fz_f = vp[k, P_FZ0_F] - vp[k, P_MH_L] * a_last
    if fz_f < 0.0:
        fz_f = 0.0
    elif fz_f > mg:
        fz_f = mg
    fz_r = mg - fz_f
    # (1.6b) load dependence of the tyre curve (1, 1 for a load-independent tyre)
    ld_f, lb_f = load_scales(vp, k, fz_f)
    ld_r, lb_r = load_scales(vp, k, fz_r)

    # (1.4) resistances, opposing motion only
    f_res = 0.0
    df_res = 0.0
    if v > 0.0:
        f_res = vp[k, P_DRAG] * v * v + vp[k, P_ROLL] * mg
        df_res = 2.0 * vp[k, P_DRAG] * v

    # (1.8) low-level controller: feed-forward force -> brake / drive torque requests
    tmax_f = vp[k, P_TB_MAX_F]
    tmax_r = vp[k, P_TB_MAX_R]
    td_cmd = 0.0
    if a_req <= FULL_BRAKE_MPS2:
        treq_f = tmax_f
        treq_r = tmax_r
    else:
        f_need = vp[k, P_MEFF] * a_req + f_res
        if f_need < 0.0:
            share = vp[k, P_SHARE_F]
            treq_f = -f_need * share * r_e
            treq_r = -f_need * (1.0 - share) * r_e
            if treq_f > tmax_f:
                treq_f = tmax_f
            if treq_r > tmax_r:
                treq_r = tmax_r
        else:
            treq_f = 0.0
            treq_r = 0.0
            td_cmd = f_need * r_e
            if td_cmd > vp[k, P_TD_MAX]:
                td_cmd = vp[k, P_TD_MAX]
    # (1.9b) electronic brake-force distribution: the rear request is capped at a share
    # (1 - margin) of the torque the rear tyres transmit at their peak under the axle's
    # measured load; under partial braking the withheld torque goes to the front axle
    ebd = vp[k, P_EBD_ON] > 0.5
    t_ebd = 0.0
    if ebd:
        t_ebd = vp[k, P_EBD_KEEP] * r_e * vp[k, P_MF_D] * ld_r * fz_r
        if treq_r > t_ebd:
            if a_req > FULL_BRAKE_MPS2:
                treq_f += treq_r - t_ebd
                if treq_f > tmax_f:
                    treq_f = tmax_f
            treq_r = t_ebd

    # (1.10) ABS phases from the slip of the last step, then (1.9) hydraulics; with a
    # load-dependent tyre the slip is compared in units of the peak slip at the axle's load
    active = vp[k, P_ABS_ON] > 0.5 and v > vp[k, P_ABS_CUTOFF]
    s_rel = vp[k, P_SLIP_REL]
    s_re = vp[k, P_SLIP_REAPPLY]
    tb_f = state[i, S_TB_F]
    tb_r = state[i, S_TB_R]
    if vp[k, P_ABS_BOSCH] < 0.5:
        a_end = vp[k, P_ABS_A_END]
        ph_f = _abs_phase(int(state[i, S_ABS_F]), -state[i, S_KAPPA_F] * lb_f, state[i, S_AW_F],
                          treq_f, tb_f, active, s_rel, s_re, a_end)  # fmt: skip
        ph_r = _abs_phase(int(state[i, S_ABS_R]), -state[i, S_KAPPA_R] * lb_r, state[i, S_AW_R],
                          treq_r, tb_r, active, s_rel, s_re, a_end)  # fmt: skip
        tph_f = ph_f
        tph_r = ph_r
        reapply = vp[k, P_REAPPLY_RATE]
    else:
        # (1.10b) the Bosch control cycle on the wheel acceleration of the last step and
        # the slip (in units of the peak slip at the axle's load, as in (1.10))
        s_l1 = vp[k, P_SLIP_L1]
        a_m = vp[k, P_AW_MINUS]
        a_p = vp[k, P_AW_PLUS]
        a_hi = vp[k, P_AW_PLUS_HI]
        t_hold = vp[k, P_HOLD_LOW]
        t_on = vp[k, P_STEP_ON]
        period = vp[k, P_STEP_PERIOD]
        old_f = int(state[i, S_ABS_F])
        old_r = int(state[i, S_ABS_R])
        ph_f = _abs_cycle(old_f, -state[i, S_KAPPA_F] * lb_f, state[i, S_AW_F],
                          state[i, S_ABS_T_F], treq_f, tb_f, active, s_l1, a_m, a_p, a_hi,
                          t_hold)  # fmt: skip
        ph_r = _abs_cycle(old_r, -state[i, S_KAPPA_R] * lb_r, state[i, S_AW_R],
                          state[i, S_ABS_T_R], treq_r, tb_r, active, s_l1, a_m, a_p, a_hi,
                          t_hold)  # fmt: skip
        t_f = state[i, S_ABS_T_F] if ph_f == old_f else 0.0
        t_r = state[i, S_ABS_T_R] if ph_r == old_r else 0.0
        # the torque law of each phase: the holds hold, a step pulse applies while
        # on (the first t_on of each period), phase 5 applies
        tph_f = ph_f
        tph_r = ph_r
        if ph_f >= ABS_STEP:
            tph_f = ABS_APPLY if (ph_f == ABS_STEP and t_f < t_on) else ABS_HOLD
        if ph_r >= ABS_STEP:
            tph_r = ABS_APPLY if (ph_r == ABS_STEP and t_r < t_on) else ABS_HOLD
        t_f += dt
        t_r += dt
        if ph_f == ABS_STEP and t_f >= period:
            t_f -= period
        if ph_r == ABS_STEP and t_r >= period:
            t_r -= period
        state[i, S_ABS_T_F] = t_f
        state[i, S_ABS_T_R] = t_r
        reapply = vp[k, P_STEP_RATE]
    lag = dt * vp[k, P_INV_TAU_P]
    rate = vp[k, P_TB_RATE]
    release = vp[k, P_ABS_REL_RATE]
    tb_f = _brake_torque(tph_f, tb_f, treq_f, tmax_f, lag, rate, reapply, release, dt)
    tb_r_old = tb_r
    tb_r = _brake_torque(tph_r, tb_r, treq_r, tmax_r, lag, rate, reapply, release, dt)
    if ebd and tb_r > t_ebd:
        # (1.9b) a falling cap (the load leaving the rear axle) is followed through the
        # ABS valves: the rear torque is dumped at the release rate, not through the lag
        lo = tb_r_old - release * dt
        tb_r = t_ebd if t_ebd > lo else lo
    td = state[i, S_TD] + (td_cmd - state[i, S_TD]) * dt * vp[k, P_INV_TAU_D]
    if td < 0.0:
        td = 0.0
    # the automatic-acceleration ceiling (controller.max_accel_mps2, ISO 15622): the drive
    # torque never produces more than that acceleration against the road load
    td_cap = (vp[k, P_MEFF] * vp[k, P_ACCEL_CAP] + f_res) * r_e
    if td > td_cap:
        td = td_cap
    # (1.8b) engine power at the driven wheels: T_d omega_f <= P_max
    if wf > _OMEGA_EPS and td * wf > vp[k, P_POWER]:
        td = vp[k, P_POWER] / wf
    # (1.8c) traction control on the driven (front) axle: at most the torque the tyre
    # transmits at its peak; past the peak slip, a share TC_CUT of the torque it transmits
    # locked, so the wheel slows back below the peak
    if td > 0.0 and vp[k, P_TC_ON] > 0.5:
        if state[i, S_KAPPA_F] * lb_f > vp[k, P_KAPPA_PEAK]:
            # mu(1) <= mu(kappa) past the peak (the curve falls monotonically to lock)
            td_tc = TC_CUT * r_e * fz_f * vp[k, P_TAB + 2 * N_TAB] * ld_f
        else:
            td_tc = r_e * fz_f * vp[k, P_MF_D] * ld_f
        if td > td_tc:
            td = td_tc if td_tc > 0.0 else 0.0
    # (1.8d) wheel-speed limit (rev limiter), with or without traction control: the drive
    # torque is cut while the driven wheel's surface speed exceeds P_WHEEL_V_MAX
    if td > 0.0 and r_e * wf > vp[k, P_WHEEL_V_MAX]:
        td = 0.0

    state[i, S_TB_F] = tb_f
    state[i, S_TB_R] = tb_r
    state[i, S_TD] = td
    state[i, S_ABS_F] = ph_f
    state[i, S_ABS_R] = ph_r
    state[i, S_FZ_F] = fz_f
    state[i, S_FZ_R] = fz_r

    # (1.12) standstill hold: stopped with brakes that out-torque the drive
    if v <= 0.0 and tb_f + tb_r >= td and (tb_f + tb_r) > 0.0:
        state[i, S_V] = 0.0
        state[i, S_A] = 0.0
        state[i, S_OMEGA_F] = 0.0
        state[i, S_OMEGA_R] = 0.0
        state[i, S_KAPPA_F] = 0.0
        state[i, S_KAPPA_R] = 0.0
        state[i, S_FX_F] = 0.0
        state[i, S_FX_R] = 0.0
        state[i, S_AW_F] = 0.0
        state[i, S_AW_R] = 0.0
        return

    # (1.5), (1.6a) slips and tyre forces at the start of the step
    kf = state[i, S_KAPPA_F]
    kr = state[i, S_KAPPA_R]
    if vp[k, P_PAC] > 0.5:
        mu_f, dmu_f = pac_mu(vp, k, kf, fz_f)
        mu_r, dmu_r = pac_mu(vp, k, kr, fz_r)
    else:
        mu_f, dmu_f = tyre_mu(vp, k, kf, ld_f, lb_f)
        mu_r, dmu_r = tyre_mu(vp, k, kr, ld_r, lb_r)
    fx_f = fz_f * mu_f
    fx_r = fz_r * mu_r

    # (1.11) Jacobian of the stiff tyre coupling (slopes past the peak clipped to 0)
    g_f = fz_f * dmu_f if dmu_f > 0.0 else 0.0
    g_r = fz_r * dmu_r if dmu_r > 0.0 else 0.0
    rwf = r_e * wf
    rwr = r_e * wr
    mf = rwf if rwf > v else v
    mr = rwr if rwr > v else v
    if mf < _JAC_EPS:
        mf = _JAC_EPS
    if mr < _JAC_EPS:
        mr = _JAC_EPS
    mf2 = mf * mf
    mr2 = mr * mr
    inv_m2 = 1.0 / (mf2 * mr2)  # one division for both axles
    q_f = g_f * mr2 * inv_m2
    q_r = g_r * mf2 * inv_m2
    # (1.11a) the linearised tyre force F_x + q (R_e v d omega - R_e omega dv) of the step
    # must stay within the road's peak +-lambda_D D F_z (tolerance CAP_TOL): where the
    # tangent overshoots it, that axle's force is held at the bound for the step and the
    # step is solved again (a loop of at most two passes: one inlined copy of the solve)
    cap_f = CAP_TOL * vp[k, P_MF_D] * ld_f * fz_f
    cap_r = CAP_TOL * vp[k, P_MF_D] * ld_r * fz_r
    dv = 0.0
    dwf = 0.0
    dwr = 0.0
    for _pass in range(2):
        dv, dwf, dwr = _rosenbrock(dt, v, wf, wr, r_e, inv_m, inv_jf, inv_jr, td, tb_f,
                                   tb_r, fx_f, fx_r, f_res, df_res, q_f, q_r)  # fmt: skip
        if _pass == 1:
            break
        lin_f = fx_f + q_f * r_e * (v * dwf - wf * dv)
        lin_r = fx_r + q_r * r_e * (v * dwr - wr * dv)
        sat_f = lin_f > cap_f or lin_f < -cap_f
        sat_r = lin_r > cap_r or lin_r < -cap_r
        if not (sat_f or sat_r):
            break
        if sat_f:
            fx_f = cap_f if lin_f > 0.0 else -cap_f
            q_f = 0.0
        if sat_r:
            fx_r = cap_r if lin_r > 0.0 else -cap_r
            q_r = 0.0

    v_new = v + dv
    wf_new = wf + dwf
    wr_new = wr + dwr
    if wf_new < 0.0:
        wf_new = 0.0
    if wr_new < 0.0:
        wr_new = 0.0
    if v_new <= 0.0:
        v_new = 0.0
        if tb_f + tb_r >= td:
            wf_new = 0.0
            wr_new = 0.0
    # (1.11c) a braked wheel (net torque <= 0) that rolled no faster than the road cannot
    # overtake it by more than its peak slip: where a step would, it ends rolling freely
    if v_new > 0.0:
        if td <= tb_f and rwf <= v and r_e * wf_new - v_new > vp[k, P_KAPPA_PEAK] / lb_f * (
            r_e * wf_new
        ):
            wf_new = v_new / r_e
        if rwr <= v and r_e * wr_new - v_new > vp[k, P_KAPPA_PEAK] / lb_r * (r_e * wr_new):
            wr_new = v_new / r_e

    state[i, S_X] += 0.5 * dt * (v + v_new)
    state[i, S_A] = (v_new - v) * (1.0 / dt)
    state[i, S_AW_F] = r_e * (wf_new - wf) * (1.0 / dt)
    state[i, S_AW_R] = r_e * (wr_new - wr) * (1.0 / dt)
    state[i, S_V] = v_new
    state[i, S_OMEGA_F] = wf_new
    state[i, S_OMEGA_R] = wr_new
    # (1.5) with one division for both axles
    rwf = r_e * wf_new
    rwr = r_e * wr_new
    mf = rwf if rwf > v_new else v_new
    mr = rwr if rwr > v_new else v_new
    if mf >= _KAPPA_EPS and mr >= _KAPPA_EPS:
        inv = 1.0 / (mf * mr)
        state[i, S_KAPPA_F] = (rwf - v_new) * mr * inv
        state[i, S_KAPPA_R] = (rwr - v_new) * mf * inv
    else:
        state[i, S_KAPPA_F] = slip_ratio(wf_new, v_new, r_e)
        state[i, S_KAPPA_R] = slip_ratio(wr_new, v_new, r_e)
    state[i, S_FX_F] = fx_f
    state[i, S_FX_R] = fx_r


@_inline
def vehicle_step(state, i, a_req, vp, dt):
    """:func:`vehicle_step_row` with the parameters in row ``i`` of ``vp`` (one row per vehicle)."""
    vehicle_step_row(state, i, a_req, vp, i, dt)


@_jit
def _run_row(state, i, k, v0, a_req, vp, dt, max_steps, out, trace, every):
    """One straight-line stop of row ``i`` with parameter row ``k``: metrics into ``out[i]``,
    optional trace rows.

    Accumulators live in local variables (no memory round trips per step).
    Returns the number of trace rows written (``trace`` may have 0 rows).
    """
    init_state_row(state, i, v0, vp, k)
    v0 = state[i, S_V]
    v_b = 0.8 * v0
    v_e = 0.1 * v0
    x_b = -1.0
    x_e = -1.0
    max_decel = 0.0
    slip_f = 0.0
    slip_r = 0.0
    abs_steps = 0
    lock_steps = 0
    steps = 0
    stopped = v0 <= 0.0
    n_tr = 0
    n_keep = trace.shape[0]
    if n_keep > 0:
        trace[0, 0] = 0.0
        for c in range(NS):
            trace[0, c + 1] = state[i, c]
        n_tr = 1
    while not stopped and steps < max_steps:
        v_old = state[i, S_V]
        x_old = state[i, S_X]
        vehicle_step_row(state, i, a_req, vp, k, dt)
        steps += 1
        v = state[i, S_V]
        if v <= v_b and x_b < 0.0:
            x = state[i, S_X]
            x_b = x_old + (x - x_old) * (v_old - v_b) / (v_old - v)
        if v <= v_e and x_e < 0.0:
            x = state[i, S_X]
            x_e = x_old + (x - x_old) * (v_old - v_e) / (v_old - v)
        dec = -state[i, S_A]
        if dec > max_decel:
            max_decel = dec
        if state[i, S_ABS_F] != ABS_OFF or state[i, S_ABS_R] != ABS_OFF:
            abs_steps += 1
        if v > V_MOVING:
            sf = abs(state[i, S_KAPPA_F])
            sr = abs(state[i, S_KAPPA_R])
            if sf > slip_f:
                slip_f = sf
            if sr > slip_r:
                slip_r = sr
            if sf >= LOCK_SLIP or sr >= LOCK_SLIP:
                lock_steps += 1
        elif v <= 0.0:
            stopped = True
        if n_tr < n_keep and (steps % every == 0 or stopped):
            trace[n_tr, 0] = steps * dt
            for c in range(NS):
                trace[n_tr, c + 1] = state[i, c]
            n_tr += 1
    out[i, M_DIST] = state[i, S_X]
    out[i, M_TIME] = steps * dt
    out[i, M_MAX_DECEL] = max_decel
    if x_e > x_b >= 0.0:
        out[i, M_MFDD] = (v_b * v_b - v_e * v_e) / (2.0 * (x_e - x_b))
    else:
        out[i, M_MFDD] = np.nan
    if stopped and state[i, S_X] > 0.0:
        out[i, M_AVG_DECEL] = v0 * v0 / (2.0 * state[i, S_X])
    else:
        out[i, M_AVG_DECEL] = np.nan
    out[i, M_SLIP_F] = slip_f
    out[i, M_SLIP_R] = slip_r
    out[i, M_ABS_S] = abs_steps * dt
    out[i, M_LOCK_S] = lock_steps * dt
    out[i, M_STOPPED] = 1.0 if stopped else 0.0
    out[i, M_STEPS] = steps
    return n_tr


@nb.njit(cache=True, parallel=True, nogil=True, error_model="numpy")
def brake_batch(vp, v0, a_req, dt, max_steps, out):
    """Independent straight-line stops, one per row, in parallel over rows.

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
    Rows never interact (no reductions across rows) and each row runs the
    same operations whichever thread takes it, so every row's result is
    bit-identical whatever the batch size or thread count.
    """
    n = v0.shape[0]
    stride = 0 if vp.shape[0] == 1 else 1  # 0: one parameter row shared by all stops
    state = np.zeros((n, NS))
    no_trace = np.zeros((0, NS + 1))
    for i_ in nb.prange(n):
        # an int64 index, as the serial callers pass: the parfor's own index type would make
        # numba compile the whole (inlined) _run_row a second time (bench_compile.py)
        i = np.int64(i_)
        k = i * stride
        _run_row(state, i, k, v0[i], a_req[i], vp, dt, max_steps, out, no_trace, 1)


@_jit
def brake_batch_serial(vp, v0, a_req, dt, max_steps, out):
    """:func:`brake_batch` on the calling thread (small batches: no pool wake-up)."""
    n = v0.shape[0]
    stride = 0 if vp.shape[0] == 1 else 1
    state = np.zeros((n, NS))
    no_trace = np.zeros((0, NS + 1))
    for i in range(n):
        k = i * stride
        _run_row(state, i, k, v0[i], a_req[i], vp, dt, max_steps, out, no_trace, 1)


@_jit
def brake_trace(vp, v0, a_req, dt, max_steps, every, out, trace):
    """One stop of row 0 of ``vp``, recording every ``every``-th step into ``trace``.

    ``trace[:, 0]`` is time [s], ``trace[:, 1:]`` the state columns; ``out`` has
    shape (1, NM).  Returns the number of trace rows written (the first is
    t = 0, the last the stop).
    """
    state = np.zeros((1, NS))
    return _run_row(state, 0, 0, v0, a_req, vp, dt, max_steps, out, trace, every)
