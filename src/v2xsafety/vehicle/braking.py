"""Python shell of the braking kernels: parameter packing, batch runs, results."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy.optimize import brentq

from v2xsafety.constants import KPH
from v2xsafety.errors import InputError
from v2xsafety.tables import nullable
from v2xsafety.vehicle import kernels as k
from v2xsafety.vehicle.combined_slip import lateral_reserve
from v2xsafety.vehicle.params import (
    AbsParams,
    BrakeParams,
    TyreParams,
    VehicleParams,
    VehicleSections,
    read_tir,
)

__all__ = [
    "BrakingResult",
    "DEFAULT_DT_S",
    "DEFAULT_TRACE_EVERY",
    "pack_platoon_vehicles",
    "pack_vehicle_params",
    "peak_slip",
    "simulate_braking",
    "vehicle_lateral_reserve",
    "vehicle_lengths",
]

METRIC_NAMES = (
    "stopping_distance_m",
    "stopping_time_s",
    "max_decel_mps2",
    "mfdd_mps2",
    "average_decel_mps2",
    "max_slip_front",
    "max_slip_rear",
    "abs_active_s",
    "wheel_locked_s",
)
SERIAL_BELOW = 16  # batches smaller than this run on the calling thread (same results)
_METRIC_COLS = (
    k.M_DIST, k.M_TIME, k.M_MAX_DECEL, k.M_MFDD, k.M_AVG_DECEL, k.M_SLIP_F, k.M_SLIP_R,
    k.M_ABS_S, k.M_LOCK_S,
)  # fmt: skip


def peak_slip(b: float, c: float, d: float, e: float) -> float:
    """Slip kappa* > 0 of the Magic Formula force peak, eq. (1.7).

    The peak is where C phi = pi/2, i.e. the root of
    ``B k - E (B k - atan(B k)) = tan(pi / (2 C))`` (left side increasing in k
    for E <= 1).  When C <= 1 the curve has no interior peak and 1 is returned.

    Parameters
    ----------
    b, c, d, e : float
        Magic Formula coefficients (``d`` does not move the peak).

    Returns
    -------
    float
        Peak slip [-], in (0, 1].
    """
    if c <= 1.0:
        return 1.0
    target = math.tan(math.pi / (2.0 * c))

    def f(kappa: float) -> float:
        bk = b * kappa
        return bk - e * (bk - math.atan(bk)) - target

    if f(1.0) <= 0.0:
        return 1.0
    return float(brentq(f, 0.0, 1.0, xtol=1e-14, rtol=1e-14))


def _sections(source: Any, vehicle, tyre, brakes, abs_):
    if source is not None:
        vehicle = vehicle or source.vehicle
        tyre = tyre or source.tyre
        brakes = brakes or source.brakes
        abs_ = abs_ or source.abs
    out = (
        vehicle or VehicleParams(),
        tyre or TyreParams(),
        brakes or BrakeParams(),
        abs_ or AbsParams(),
    )
    for sec in out:
        lists = sec.per_vehicle_lists()
        if lists:
            raise InputError(
                f"{sec.section}.{next(iter(lists))} has one value per vehicle: one parameter "
                "row describes one vehicle; use pack_platoon_vehicles(scenario), or "
                f"{sec.section}.for_vehicle(i) / scenario.vehicle_sections(i) for vehicle i"
            )
    return out


def pack_vehicle_params(
    source: Any = None,
    *,
    vehicle: VehicleParams | None = None,
    tyre: TyreParams | None = None,
    brakes: BrakeParams | None = None,
    abs: AbsParams | None = None,  # noqa: A002 - the scenario section's name
) -> np.ndarray:
    """One parameter row ``vp[NP]`` for :mod:`v2xsafety.vehicle.kernels`.

    Parameters
    ----------
    source : Scenario, optional
        Any object with ``vehicle``, ``tyre``, ``brakes`` and ``abs`` sections.
    vehicle, tyre, brakes, abs : section dataclasses, optional
        Override (or, without ``source``, give) single sections; missing ones
        take their defaults.

    Returns
    -------
    ndarray, shape (NP,)
        Stack rows with :func:`numpy.vstack` for a batch.

    Raises
    ------
    InputError
        A section holds per-vehicle lists (use :func:`pack_platoon_vehicles`).
    """
    veh, tyr, brk, ab = _sections(source, vehicle, tyre, brakes, abs)
    row = np.zeros(k.NP)
    kp = _pack_tyre(row, tyr, veh)
    _pack_body(row, veh)
    _pack_brakes(row, brk, ab, kp)
    row[k.P_WHEEL_V_MAX] = veh.max_wheel_speed_mps
    row[k.P_H_MAX] = internal_step(veh, brk, ab, tyr)
    row[k.P_EXACT_P], row[k.P_EXACT_D] = (float(e) for e in exact_lags(veh, brk, ab, tyr))
    return row


def _pack_body(row: np.ndarray, veh: VehicleParams) -> None:
    """The body, wheels, powertrain and pitch mode (eqs. (1.1)-(1.3b)) into ``row``."""
    r = veh.wheel_radius_m
    row[k.P_MASS] = veh.mass_kg
    j_sum = veh.wheel_inertia_front_kgm2 + veh.wheel_inertia_rear_kgm2
    row[k.P_MEFF] = veh.mass_kg + j_sum / r**2
    row[k.P_WHEELBASE] = veh.wheelbase_m
    row[k.P_LF] = veh.cg_to_front_axle_m
    row[k.P_H] = veh.cg_height_m
    row[k.P_RE] = r
    row[k.P_JF] = veh.wheel_inertia_front_kgm2
    row[k.P_JR] = veh.wheel_inertia_rear_kgm2
    row[k.P_DRAG] = 0.5 * veh.air_density_kgpm3 * veh.drag_coefficient * veh.frontal_area_m2
    row[k.P_ROLL] = veh.rolling_resistance
    row[k.P_TD_MAX] = veh.mass_kg * veh.max_drive_accel_mps2 * r
    row[k.P_TAU_D] = veh.powertrain_tau_s
    row[k.P_INV_M] = 1.0 / veh.mass_kg
    row[k.P_INV_JF] = 1.0 / veh.wheel_inertia_front_kgm2
    row[k.P_INV_JR] = 1.0 / veh.wheel_inertia_rear_kgm2
    lw, lf = veh.wheelbase_m, veh.cg_to_front_axle_m
    row[k.P_FZ0_F] = veh.mass_kg * k.G * (lw - lf) / lw
    row[k.P_MH_L] = veh.mass_kg * veh.cg_height_m / lw
    row[k.P_INV_TAU_D] = 1.0 / veh.powertrain_tau_s
    row[k.P_ACCEL_CAP] = np.inf  # no automatic-acceleration ceiling (the engine sets it)
    row[k.P_POWER] = veh.max_power_w
    row[k.P_TC_ON] = 1.0 if veh.traction_control else 0.0
    i_y, k_p, c_p = pitch_mode(veh)
    eps = veh.anti_dive
    row[k.P_PITCH_ON] = 1.0 if veh.load_transfer == "pitch" else 0.0
    row[k.P_INV_IY] = 1.0 / i_y
    row[k.P_K_PITCH] = k_p
    row[k.P_C_PITCH] = c_p
    row[k.P_EPS_AD] = eps
    row[k.P_MH_PITCH] = (1.0 - eps) * veh.mass_kg * veh.cg_height_m
    row[k.P_AD_MH_L] = eps * veh.mass_kg * veh.cg_height_m / lw
    row[k.P_INV_L] = 1.0 / lw


def _pack_tyre(row: np.ndarray, tyr: TyreParams, veh: VehicleParams) -> float:
    """The tyre (Magic Formula, load dependence, a .tir file's PAC2002 and the friction
    table) into ``row``; returns its peak slip."""
    b, c, d, e = tyr.coefficients
    kp = peak_slip(b, c, d, e)
    row[k.P_MF_B], row[k.P_MF_C], row[k.P_MF_D], row[k.P_MF_E] = b, c, d, e
    row[k.P_KAPPA_PEAK] = kp
    fz0, p_dx2, p_kx2, p_kx3 = tyr.load_params
    row[k.P_FZ_NOM] = 2.0 * fz0  # two wheels per axle
    p_kx1 = b * c * d / tyr.friction_scale  # PAC2002 p_Kx1 = B C D at the nominal load
    row[k.P_PDX2] = p_dx2
    row[k.P_PKX2R] = p_kx2 / p_kx1
    row[k.P_PKX3] = p_kx3
    row[k.P_LOAD_DEP] = 1.0 if tyr.load_dependent else 0.0
    if tyr.load_dependent:
        check_load_dependence(tyr, veh)
    # (1.6c) the full PAC2002 pure-slip force of a .tir file (friction_scale acts as LMUX)
    if tyr.tir_file:
        t = read_tir(tyr.tir_file)
        fs = tyr.friction_scale
        row[k.P_PAC] = 1.0
        row[k.P_PAC_FZ0] = 2.0 * t["nominal_load_n"]  # two wheels per axle
        for col, key, scale in (
            (k.P_PCX, "pac_pcx1", 1.0), (k.P_PDX1, "pac_pdx1", fs), (k.P_PDX2, "pac_pdx2", fs),
            (k.P_PEX1, "pac_pex1", 1.0), (k.P_PEX2, "pac_pex2", 1.0),
            (k.P_PEX3, "pac_pex3", 1.0), (k.P_PEX4, "pac_pex4", 1.0),
            (k.P_PKX1, "pac_pkx1", 1.0), (k.P_PKX2, "pac_pkx2", 1.0),
            (k.P_PKX3, "pac_pkx3", 1.0), (k.P_PHX1, "pac_phx1", 1.0),
            (k.P_PHX2, "pac_phx2", 1.0), (k.P_PVX1, "pac_pvx1", fs), (k.P_PVX2, "pac_pvx2", fs),
        ):  # fmt: skip
            row[col] = t[key] * scale
    nodes = np.linspace(0.0, 1.0, k.N_TAB + 1)
    mu, dmu = magic_formula_np(nodes, b, c, d, e)
    row[k.P_TAB : k.P_TAB + 2 * (k.N_TAB + 1) : 2] = mu
    row[k.P_TAB + 1 : k.P_TAB + 2 * (k.N_TAB + 1) : 2] = dmu
    return kp


def _pack_brakes(row: np.ndarray, brk: BrakeParams, ab: AbsParams, kp: float) -> None:
    """The brake actuator, its distribution and the ABS (eqs. (1.8d)-(1.10b)) into ``row``."""
    row[k.P_TAU_P] = brk.tau_p_s
    row[k.P_TB_MAX_F] = brk.max_torque_front_nm
    row[k.P_TB_MAX_R] = brk.max_torque_rear_nm
    row[k.P_TB_RATE] = brk.max_torque_rate_nmps
    row[k.P_SHARE_F] = brk.front_share
    row[k.P_INV_TAU_P] = 1.0 / brk.tau_p_s
    row[k.P_ABS_ON] = 1.0 if ab.enabled else 0.0
    row[k.P_SLIP_REL] = ab.release_slip_factor * kp
    row[k.P_SLIP_REAPPLY] = ab.reapply_slip_factor * kp
    # the ABS's own gradients, executed by the actuator up to its largest rate (eq. 1.10):
    # a faster actuator does not make the controller dump or build faster than tuned
    row[k.P_REAPPLY_RATE] = min(ab.reapply_rate_nmps, brk.max_torque_rate_nmps)
    row[k.P_ABS_REL_RATE] = min(ab.release_rate_nmps, brk.max_torque_rate_nmps)
    # (1.10) an actuator that builds faster than the ABS releases can lock the wheel deep
    # past the slip threshold before a release acts; the slip cycle's release then also
    # ends on the wheel's re-acceleration +A (inf: an actuator no faster, the default)
    faster = brk.max_torque_rate_nmps > ab.release_rate_nmps
    row[k.P_ABS_A_END] = ab.accel_threshold_high_mps2 if faster else np.inf
    row[k.P_ABS_CUTOFF] = ab.cutoff_speed_mps
    # (1.10b) the Bosch control cycle (thresholds and pulses; unused by the slip cycle)
    row[k.P_ABS_BOSCH] = 1.0 if ab.cycle == "bosch" else 0.0
    row[k.P_AW_MINUS] = ab.decel_threshold_mps2
    row[k.P_AW_PLUS] = ab.accel_threshold_mps2
    row[k.P_AW_PLUS_HI] = ab.accel_threshold_high_mps2
    row[k.P_SLIP_L1] = ab.lambda1_slip_factor * kp
    row[k.P_STEP_RATE] = min(ab.step_rate_nmps, brk.max_torque_rate_nmps)
    row[k.P_STEP_ON] = ab.step_on_s
    row[k.P_STEP_PERIOD] = ab.step_on_s + ab.step_hold_s
    row[k.P_HOLD_LOW] = ab.hold_s
    # (1.9b) brake-force distribution
    row[k.P_EBD_ON] = 1.0 if brk.distribution == "ebd" else 0.0
    row[k.P_EBD_KEEP] = 1.0 - brk.ebd_margin


def pitch_mode(veh: VehicleParams) -> tuple[float, float, float]:
    """Pitch inertia, stiffness and damping (I_y, K, C) of the sprung body, eq. (1.3b).

    ``K = k_f l_f^2 + k_r l_r^2`` [N m/rad] and ``C = c_f l_f^2 + c_r l_r^2`` [N m s/rad]
    from the axles' ride rates and dampers (both wheels), ``l_r = L - l_f``; ``I_y``
    [kg m^2] is ``vehicle.pitch_inertia_kgm2`` or, when 0, ``M l_f l_r``.
    """
    lf = veh.cg_to_front_axle_m
    lr = veh.wheelbase_m - lf
    k_p = veh.suspension_rate_front_npm * lf**2 + veh.suspension_rate_rear_npm * lr**2
    c_p = veh.suspension_damping_front_nspm * lf**2 + veh.suspension_damping_rear_nspm * lr**2
    return veh.pitch_inertia, k_p, c_p


#: Internal steps per full-scale torque change, eq. (1.11b): a torque rate may move the
#: brake torque by at most R_e M g / STEPS_PER_TORQUE (1/40 of the torque of a 1 g stop)
#: per internal step, and the hydraulic and powertrain lags updated explicitly get
#: >= STEPS_PER_LAG steps per time constant (faster ones are updated exactly).
STEPS_PER_TORQUE = 40.0
STEPS_PER_LAG = 10.0
WHEEL_V_REF = 30.0  #: speed at which the wheel time constant of eq. (1.11b) is taken [m/s]
STEPS_PER_PITCH = 20.0  #: internal steps per undamped period of the pitch mode, eq. (1.11b)
STEPS_PER_PULSE = 2.0  #: internal steps per re-increase pulse of the Bosch cycle, eq. (1.10b)


def internal_step(
    veh: VehicleParams, brk: BrakeParams, ab: AbsParams, tyr: TyreParams | None = None
) -> float:
    """Largest internal step h_max [s] of the kernels for one vehicle, eq. (1.11b).

    ``h_max = min(R_e M g / (40 max(min(rate_max, release_rate), reapply_rate)),
    min(J_f, J_r) v_ref / (R_e^2 B C D M g), tau_p / 10, tau_d / 10)``.  The first term:
    the ABS (1.10) and EBD (1.9b) react once per internal step, so a gradient they command
    (the release, executed at most at the actuator's rate, and the reapply) may dump or
    build at most 1/40 of the torque of a 1 g stop per step; the actuator's own faster
    build-up is the lag (1.9), which the wheel and the tyre's bound (1.11a) follow.  The
    Bosch cycle (1.10b) interrupts the build-up itself (phase 2, on the wheel's
    deceleration), so there ``max(rate_max, reapply_rate)`` as before this term changed,
    which it did only for an actuator faster than the release (87 internal steps per ms
    at 1e7 N m/s without the Bosch cycle before).  The second resolves the
    wheel's own time constant J v / (R_e^2 K F_z) (slip stiffness K = B C D, eq. 1.6)
    with the whole weight on the axle at v_ref = 30 m/s (below that speed the linearly
    implicit step (1.11) keeps the linear part stable, and the ABS and the tyre's peak
    are met at speeds of that order).  A first-order lag, the brake's (1.9) or the
    powertrain's (1.8), enters only when it is slow, tau / 10 at least the other terms:
    then it gets >= 10 explicit steps per time constant and does not lower h_max; a faster
    lag is updated exactly over the step (:func:`exact_lags`) and forces no internal
    steps (so h_max is the minimum of the other terms).  With the Bosch cycle (1.10b)
    also its step rate and 2 steps per pulse; with the pitch mode (1.3b) also
    ``h_max <= 2 pi / (20 omega_p)``, ``omega_p = sqrt(K / I_y)``: 20 steps per undamped
    period (its semi-implicit Euler step is stable for h omega_p < 2; the defaults' 37.8 ms
    never binds).  A larger ``dt`` is integrated in
    ``ceil(dt / h_max)`` equal internal steps.  The defaults give h_max = 1.16 ms (the
    torque rate), so the default dt = 1 ms is one step.
    """
    return _stiff_step(veh, brk, ab, tyr or TyreParams())


def exact_lags(
    veh: VehicleParams, brk: BrakeParams, ab: AbsParams, tyr: TyreParams | None = None
) -> tuple[bool, bool]:
    """Whether the brake lag (1.9) and the powertrain lag (1.8) are updated exactly.

    A lag with ``tau / STEPS_PER_LAG`` below the internal step the rest of the model needs
    (:func:`internal_step` without the lags) would force internal steps of its own; it is
    instead advanced exactly over each internal step h, its share of the gap ``1 - exp(-h
    / tau)`` (eq. 1.11b), and the rate limit of (1.9) clips the step's change as before.
    A slower lag keeps the explicit update ``h / tau`` (bit for bit the earlier kernel).
    """
    h = _stiff_step(veh, brk, ab, tyr or TyreParams())
    return brk.tau_p_s / STEPS_PER_LAG < h, veh.powertrain_tau_s / STEPS_PER_LAG < h


def _stiff_step(veh: VehicleParams, brk: BrakeParams, ab: AbsParams, tyr: TyreParams) -> float:
    """:func:`internal_step` (whose lag terms never bind: see there)."""
    b, c, d, _e = tyr.coefficients
    mg = veh.mass_kg * k.G
    t_ref = veh.wheel_radius_m * mg
    # the gradients the controllers command: the release (ABS, EBD), at most the
    # actuator's rate, and the reapply; the actuator's own build-up is the lag (1.9),
    # except under the Bosch cycle, whose phase 2 interrupts the build-up itself on the
    # wheel's deceleration -a (1.10b)
    bosch = ab.enabled and ab.cycle == "bosch"
    build = brk.max_torque_rate_nmps if bosch else ab.release_rate_nmps
    rate = max(min(brk.max_torque_rate_nmps, build), ab.reapply_rate_nmps)
    j_min = min(veh.wheel_inertia_front_kgm2, veh.wheel_inertia_rear_kgm2)
    tau_w = j_min * WHEEL_V_REF / (veh.wheel_radius_m**2 * b * c * d * mg)
    terms = [tau_w, t_ref / (STEPS_PER_TORQUE * rate)]
    if bosch:
        # (1.10b): the step rate is a torque rate too, and every re-increase pulse gets
        # at least STEPS_PER_PULSE internal steps
        terms.append(t_ref / (STEPS_PER_TORQUE * ab.step_rate_nmps))
        terms.append(ab.step_on_s / STEPS_PER_PULSE)
    if veh.load_transfer == "pitch":
        i_y, k_p, _c_p = pitch_mode(veh)
        terms.append(2.0 * math.pi / (STEPS_PER_PITCH * math.sqrt(k_p / i_y)))
    # a lag enters as min(h, tau / STEPS_PER_LAG) only when slow, tau / STEPS_PER_LAG >= h
    # (then it does not bind); a faster one is updated exactly (exact_lags)
    return min(terms)


def check_load_dependence(tyr: TyreParams, veh: VehicleParams) -> None:
    """Raise InputError unless eq. (1.6b) stays physical at every load the vehicle can put
    on one axle, 0 < F_z <= M g (its factors lambda_D, lambda_B > 0.05 there)."""
    fz_wheel, p_dx2, p_kx2, p_kx3 = tyr.load_params
    fz0 = 2.0 * fz_wheel
    b, c, d, _e = tyr.coefficients
    p_kx1 = b * c * d / tyr.friction_scale
    for fz in np.linspace(0.0, veh.mass_kg * k.G, 201):
        dfz = (fz - fz0) / fz0
        lam_d = 1.0 + p_dx2 * dfz
        if not lam_d > 0.05:
            raise InputError(
                f"tyre.p_dx2 = {p_dx2!r} is out of range for this vehicle: the peak "
                f"friction factor 1 + p_dx2 dfz falls to {lam_d:.3g} at an axle load of "
                f"{fz:.0f} N (dfz = {dfz:.3g}); allowed values keep it above 0.05 for axle "
                f"loads in [0, M g = {veh.mass_kg * k.G:.0f}] N"
            )
        kx = (p_kx1 + p_kx2 * dfz) * math.exp(p_kx3 * dfz)
        if not kx / (lam_d * p_kx1) > 0.05:
            raise InputError(
                f"tyre.p_kx2 = {p_kx2!r} is out of range for this vehicle (with p_kx3 = "
                f"{p_kx3!r}): the slip stiffness (p_Kx1 + p_Kx2 dfz) exp(p_Kx3 dfz) falls "
                f"to {kx:.3g} at an axle load of {fz:.0f} N (p_Kx1 = B C D = {p_kx1:.3g}); "
                "allowed values keep it positive (above 0.05 of the nominal) for axle loads "
                f"in [0, M g = {veh.mass_kg * k.G:.0f}] N"
            )


def pack_platoon_vehicles(scenario: Any) -> tuple[np.ndarray, np.ndarray]:
    """Parameter rows of a platoon's vehicles, one per distinct vehicle.

    Parameters
    ----------
    scenario : Scenario
        Its ``vehicle``, ``tyre``, ``brakes`` and ``abs`` sections may hold one
        value per vehicle (the list rule).

    Returns
    -------
    vp : ndarray, shape (U, NP), float64
        One :func:`pack_vehicle_params` row per distinct vehicle, in order of first
        appearance (lead first); identical vehicles share a row, so a uniform platoon
        has U = 1 whatever its length.
    vrow : ndarray, shape (N,), int64
        ``vp`` row of each vehicle: vehicle i's parameters are ``vp[vrow[i]]``.
    """
    n = scenario.platoon.n_vehicles
    by_sections: dict[Any, int] = {}
    by_bytes: dict[bytes, int] = {}
    rows: list[np.ndarray] = []
    vrow = np.empty(n, dtype=np.int64)
    for i in range(n):
        secs = scenario.vehicle_sections(i)
        u = by_sections.get(secs)
        if u is None:
            row = pack_vehicle_params(
                vehicle=secs.vehicle, tyre=secs.tyre, brakes=secs.brakes, abs=secs.abs
            )
            u = by_bytes.setdefault(row.tobytes(), len(rows))
            if u == len(rows):
                rows.append(row)
            by_sections[secs] = u
        vrow[i] = u
    return np.ascontiguousarray(np.vstack(rows), dtype=np.float64), vrow


def vehicle_lengths(scenario: Any) -> np.ndarray:
    """Body length of each vehicle, lead first, ``vehicle.length_m`` [m], shape (N,)."""
    n = scenario.platoon.n_vehicles
    return np.array([scenario.vehicle_sections(i).vehicle.length_m for i in range(n)])


def vehicle_lateral_reserve(scenario: Any, max_slip: np.ndarray) -> np.ndarray:
    """:func:`lateral_reserve` of each vehicle with its own tyre, eq. (1.13).

    Parameters
    ----------
    scenario : Scenario
    max_slip : array_like, shape (..., N)
        Peak |slip| of one axle [-], last axis one entry per vehicle (lead first).

    Returns
    -------
    ndarray, shape (..., N)
        The lateral reserve in [0, 1] (NaN passes through).
    """
    s = np.asarray(max_slip, dtype=float)
    n = scenario.platoon.n_vehicles
    if s.ndim == 0 or s.shape[-1] != n:
        raise InputError(f"max_slip has shape {s.shape}: the last axis needs {n} vehicles")
    out = np.empty_like(s)
    for i in range(n):
        out[..., i] = lateral_reserve(s[..., i], scenario.vehicle_sections(i).tyre)
    return out


def magic_formula_np(
    kappa: np.ndarray, b: float, c: float, d: float, e: float
) -> tuple[np.ndarray, np.ndarray]:
    """Vectorised eq. (1.6): mu(kappa) and d mu / d kappa, by the kernel's own formula."""
    mu, dmu = _MF_VEC(np.asarray(kappa, dtype=float), b, c, d, e)
    return np.asarray(mu, dtype=float), np.asarray(dmu, dtype=float)


_MF_VEC = np.vectorize(k.magic_formula, otypes=[float, float])


@dataclass
class BrakingResult:
    """Metrics of straight-line stops (one entry per run) and an optional trace.

    Attributes
    ----------
    speeds_kph : ndarray
        Initial speeds [km/h].
    metrics : dict of str to ndarray
        ``stopping_distance_m``, ``stopping_time_s``, ``max_decel_mps2``,
        ``mfdd_mps2`` (UN R13-H mean fully developed deceleration between 0.8 v0 and
        0.1 v0), ``average_decel_mps2`` (v0^2 / (2 s) over the whole stop),
        ``mean_decel_mps2`` (deprecated alias of ``mfdd_mps2``, removed in the next version),
        ``max_slip_front``, ``max_slip_rear`` (largest |slip| while v > 1 m/s),
        ``abs_active_s``, ``wheel_locked_s`` (some axle locked, v > 1 m/s),
        ``lateral_reserve_front``, ``lateral_reserve_rear`` (share of the pure-slip
        lateral force left at the peak slip, eq. 1.13).
    stopped : ndarray of bool
        Whether each run reached standstill within the step budget.
    steps : ndarray of int
        Integration steps per run.
    trace : dict of str to ndarray, optional
        Time series of the first run (``time_s`` and every state column).
    """

    speeds_kph: np.ndarray
    metrics: dict[str, np.ndarray]
    stopped: np.ndarray
    steps: np.ndarray
    trace: dict[str, np.ndarray] | None = field(default=None)

    def summary(self, index: int = 0) -> dict[str, float]:
        """The metrics of run ``index`` as plain floats."""
        return {name: float(v[index]) for name, v in self.metrics.items()}

    def to_table(self) -> dict[str, np.ndarray]:
        """The trace as columns (name -> 1-D array), for :func:`v2xsafety.io.write_table`."""
        if self.trace is None:
            raise InputError("no trace was recorded: call simulate_braking(..., trace=True)")
        return dict(self.trace)


def _step_budget(vp: np.ndarray, v0: np.ndarray, a_req: np.ndarray, dt: float) -> int:
    # a generous bound: the slowest of the locked-wheel and requested decelerations, x 3, + 5 s
    mu_lock = vp[:, k.P_TAB + 2 * k.N_TAB]  # mu(1), the locked wheel
    mu_lo = np.minimum(np.minimum(vp[:, k.P_MF_D] * 0.3, mu_lock), 1.0)
    a_lo = np.where(np.isfinite(a_req) & (a_req > k.FULL_BRAKE_MPS2), -a_req, np.inf)
    dec = np.minimum(mu_lo * k.G, a_lo)
    t = 5.0 + 3.0 * np.max(v0 / np.maximum(dec, 1e-3), initial=0.0)
    return int(math.ceil(t / dt))


def run_braking_batch(
    vp: np.ndarray, v0_mps: np.ndarray, a_req: np.ndarray, dt: float, max_steps: int | None = None
) -> np.ndarray:
    """Run :func:`kernels.brake_batch` on checked arrays; returns ``out[n, NM]``.

    ``v0_mps`` [m/s] finite and >= 0; ``a_req`` [m/s^2] a braking request, at most
    ``-MIN_DECEL_REQUEST_MPS2`` (at or below :data:`~v2xsafety.vehicle.layout.FULL_BRAKE_MPS2`,
    or -inf: full braking); ``dt`` [s] > 0.  A request >= 0 never stops the vehicle (the
    low-level controller holds the speed against the road load), and a smaller one than
    that bound asks less than the road load alone decelerates, its stop lasting minutes to
    days: both are refused rather than run to the step budget.
    """
    vp = np.ascontiguousarray(np.atleast_2d(vp), dtype=np.float64)
    n = max(vp.shape[0], np.size(v0_mps), np.size(a_req))
    if vp.shape[0] not in (1, n):
        raise InputError(f"vp has {vp.shape[0]} rows: expected 1 (shared) or {n}")
    # writable copies (a broadcast view is read-only: another array type to numba, so a
    # second specialisation of the drivers' _run_block beside brake_trace's)
    v0 = np.array(np.broadcast_to(np.asarray(v0_mps, float), (n,)))
    ar = np.array(np.broadcast_to(np.asarray(a_req, float), (n,)))
    bad = np.flatnonzero(~(np.isfinite(v0) & (v0 >= 0.0)))
    if bad.size:
        raise InputError(f"v0_mps[{bad[0]}] = {float(v0[bad[0]])!r} is out of range: allowed "
                         "[0, inf) m/s")  # fmt: skip
    bad = np.flatnonzero(~(ar <= -MIN_DECEL_REQUEST_MPS2))  # also nan
    if bad.size:
        raise InputError(f"a_req[{bad[0]}] = {float(ar[bad[0]])!r} is out of range: allowed "
                         f"[-inf, -{MIN_DECEL_REQUEST_MPS2}] m/s^2 (a braking request; -inf "
                         "is full braking)")  # fmt: skip
    try:
        dt = float(dt)
    except (TypeError, ValueError):
        raise InputError(f"dt = {dt!r} is not a number: allowed (0, inf) s") from None
    if not (math.isfinite(dt) and dt > 0.0):
        raise InputError(f"dt = {dt!r} is out of range: allowed (0, inf) s")
    if max_steps is None:
        max_steps = _step_budget(vp, v0, ar, dt)
    out = np.zeros((n, k.NM))
    # the drivers over the lite block step when no row needs more (fewer kernels compiled)
    if k.needs_full_step(vp):
        kernel = k.brake_batch if n >= SERIAL_BELOW else k.brake_batch_serial
    else:
        kernel = k.brake_batch_lite if n >= SERIAL_BELOW else k.brake_batch_serial_lite
    kernel(vp, v0, ar, float(dt), int(max_steps), out)
    return out


#: Smallest requested deceleration of a stop [m/s^2] (:func:`simulate_braking`, ``brake
#: --decel-request``, :func:`run_braking_batch`): about the road load's own deceleration
#: (f_r g = 0.098 m/s^2 for the car); a smaller request asks the brakes for less than
#: rolling alone gives and its stop lasts minutes to days (1e-3 m/s^2 from 100 km/h:
#: 7.7 h), so it is refused rather than run to the step budget.
MIN_DECEL_REQUEST_MPS2 = 0.1


def check_decel_request(value: Any, name: str = "decel_request") -> None:
    """Refuse a requested deceleration [m/s^2] outside [``MIN_DECEL_REQUEST_MPS2``, 50]
    (``name``: the field or option to name in the one-line error)."""
    if isinstance(value, bool) or not (
        math.isfinite(value) and MIN_DECEL_REQUEST_MPS2 <= value <= 50.0
    ):
        raise InputError(
            f"{name} = {value!r} is out of range: allowed [{MIN_DECEL_REQUEST_MPS2}, 50] "
            "m/s^2 (a smaller request brakes less than the road load does)"
        )


#: Time step and trace thinning of :func:`simulate_braking` without a scenario: the
#: defaults of ``sim.dt_s`` [s] and ``sim.trace_every`` (a test pins them together).
DEFAULT_DT_S = 1e-3
DEFAULT_TRACE_EVERY = 10


def _braking_source(source: Any, vehicle: int) -> tuple[VehicleSections, float, int]:
    """The vehicle's own sections and the default dt [s] and thinning of ``source``."""
    if (source is None or isinstance(source, VehicleSections)) and not (
        isinstance(vehicle, (int, np.integer)) and not isinstance(vehicle, bool) and vehicle == 0
    ):
        given = "the default vehicle" if source is None else "one VehicleSections"
        raise InputError(
            f"vehicle {vehicle!r} is out of range: allowed 0 ({given}: give a Scenario "
            "to choose a vehicle of its platoon)"
        )
    if source is None:
        return VehicleSections(VehicleParams(), TyreParams(), BrakeParams(), AbsParams()), (
            DEFAULT_DT_S
        ), DEFAULT_TRACE_EVERY  # fmt: skip
    if isinstance(source, VehicleSections):
        return source, DEFAULT_DT_S, DEFAULT_TRACE_EVERY
    if not hasattr(source, "vehicle_sections"):
        raise InputError(
            f"simulate_braking takes a Scenario or VehicleSections, not {type(source).__name__}"
        )
    return source.vehicle_sections(vehicle), source.sim.dt_s, source.sim.trace_every


def _stop_trace(
    vp: np.ndarray, v0: float, a_req: float, dt: float, max_steps: int, every: int
) -> dict[str, np.ndarray]:
    """The time series of one stop (the first of the batch), every ``every`` steps."""
    n_keep = max_steps // every + 2
    buf = np.zeros((n_keep, k.NS + 1))
    out1 = np.zeros((1, k.NM))
    vp1 = vp[:1].copy()
    trace = k.brake_trace if k.needs_full_step(vp1) else k.brake_trace_lite
    n = trace(vp1, v0, a_req, dt, max_steps, every, out1, buf)
    tr = {"time_s": buf[:n, 0].copy()}
    for c, name in enumerate(k.STATE_NAMES):
        tr[name] = buf[:n, c + 1].copy()
    tr["abs_front"] = tr["abs_front"].astype(np.int8)
    tr["abs_rear"] = tr["abs_rear"].astype(np.int8)
    # the request, as in platoon traces: null exactly where full braking is requested
    full = not a_req > k.FULL_BRAKE_MPS2
    tr["requested_accel_mps2"] = nullable(np.full(n, np.nan if full else float(a_req)))
    tr["full_braking"] = np.full(n, full)
    return tr


def simulate_braking(
    scenario: Any = None,
    speeds_kph: float | Sequence[float] | np.ndarray = 100.0,
    decel_request: float | None = None,
    dt: float | None = None,
    trace: bool = False,
    trace_every: int | None = None,
    vehicle: int = 0,
) -> BrakingResult:
    """Straight-line stops of one vehicle from ``speeds_kph`` to standstill.

    Parameters
    ----------
    scenario : Scenario or VehicleSections, optional
        The vehicle's own sections (:class:`~v2xsafety.vehicle.params.VehicleSections`:
        vehicle, tyre, brakes, ABS), or a scenario to take them (and ``sim.dt_s``,
        ``sim.trace_every``) from; the defaults when None.
    speeds_kph : float or sequence of float
        Initial speeds [km/h], one run each, in [0, 300].
    decel_request : float, optional
        Requested deceleration [m/s^2], > 0; None is full braking.
    dt : float, optional
        Time step [s]; default ``scenario.sim.dt_s`` (:data:`DEFAULT_DT_S` without one).
    trace : bool
        Record the time series of the first run.
    trace_every : int, optional
        Keep every n-th step in the trace (default ``scenario.sim.trace_every``, or
        :data:`DEFAULT_TRACE_EVERY`).
    vehicle : int
        Which vehicle of the scenario's platoon brakes (0 = lead): its parameters when
        the sections hold one value per vehicle; only 0 with VehicleSections or the
        default vehicle (another value is refused).

    Returns
    -------
    BrakingResult
    """
    speeds = np.atleast_1d(np.asarray(speeds_kph, dtype=float))
    if speeds.ndim != 1 or speeds.size == 0:
        raise InputError("speeds_kph must be a number or a non-empty list of numbers")
    if not np.all(np.isfinite(speeds)) or np.any(speeds < 0.0) or np.any(speeds > 300.0):
        raise InputError(f"speeds_kph = {speeds.tolist()!r} is out of range: allowed [0, 300] km/h")
    if decel_request is None:
        a_req = -math.inf
    else:
        check_decel_request(decel_request)
        a_req = -float(decel_request)
    secs, default_dt, default_every = _braking_source(scenario, vehicle)
    dt = float(default_dt if dt is None else dt)
    fastest = min(secs.brakes.tau_p_s, secs.vehicle.powertrain_tau_s)
    if not (math.isfinite(dt) and 0.0 < dt <= fastest):
        raise InputError(
            f"dt = {dt!r} is out of range: allowed (0, {fastest!r}] s "
            "(no larger than brakes.tau_p_s and vehicle.powertrain_tau_s)"
        )
    row = pack_vehicle_params(secs)
    vp = row[None, :]  # one parameter row shared by every stop
    v0 = speeds * KPH
    ar = np.full(speeds.size, a_req)
    max_steps = _step_budget(vp, v0, ar, dt)
    out = run_braking_batch(vp, v0, ar, dt, max_steps)
    pairs = zip(METRIC_NAMES, _METRIC_COLS, strict=True)
    metrics = {name: out[:, col].copy() for name, col in pairs}
    for axle in ("front", "rear"):  # eq. (1.13) at the peak slip
        metrics[f"lateral_reserve_{axle}"] = lateral_reserve(metrics[f"max_slip_{axle}"], secs.tyre)
    # deprecated alias of mfdd_mps2 (its name until 0.1.0; removed in the next version)
    metrics["mean_decel_mps2"] = metrics["mfdd_mps2"]
    tr = None
    if trace:
        every = int(default_every if trace_every is None else trace_every)
        tr = _stop_trace(vp, float(v0[0]), float(a_req), dt, max_steps, every)
    return BrakingResult(
        speeds_kph=speeds,
        metrics=metrics,
        stopped=out[:, k.M_STOPPED] > 0.5,
        steps=out[:, k.M_STEPS].astype(np.int64),
        trace=tr,
    )
