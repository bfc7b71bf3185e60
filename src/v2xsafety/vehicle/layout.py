"""Array layout and constants of the braking model's kernels (docs/model.md, section 1).

The column meanings ``S_*`` of a vehicle state, ``P_*`` of a packed parameter row
(:func:`v2xsafety.vehicle.pack_vehicle_params`), ``M_*`` of the batch driver's metrics, the
ABS phase codes and the numerical constants shared by :mod:`.tyre`, :mod:`.block` and
:mod:`.kernels` (which re-exports every name).
"""

from __future__ import annotations

from v2xsafety.constants import G  # noqa: F401  (gravitational acceleration [m/s^2])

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
P_EXACT_P = P_TAB + 2 * (N_TAB + 1)  #: 1.0: the brake lag (1.9) is updated exactly, (1.11b)
P_EXACT_D = P_EXACT_P + 1  #: 1.0: the powertrain lag (1.8) is updated exactly, (1.11b)
NP = P_EXACT_D + 1  #: number of parameter columns (value, slope per node, then the flags)

# columns of a block's per-lane parameters pl (:func:`.block.lane_params`): the P_* before
# the table, then the columns after it
L_EXACT_P = P_TAB  #: pl column of P_EXACT_P
L_EXACT_D = P_TAB + 1  #: pl column of P_EXACT_D
L_MU1 = P_TAB + 2  #: pl column of mu(1), the table's last node (traction control, 1.8c)
NPL = P_TAB + 3  #: scalar parameter columns per lane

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
