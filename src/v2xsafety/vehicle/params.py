"""Parameter sections of the vehicle model: chassis, tyre, brakes and ABS.

Defaults are the paper's vehicle (Sec. 5: M = 1580 kg, R_e = 0.30 m,
wheelbase 2.34 m); every other value is documented with its source or
reasoning in docs/assumptions.md (section "Vehicle").  Equation numbers refer
to docs/model.md, section 1.

All four sections follow the list rule of :mod:`v2xsafety.params`
(``per_vehicle = True``): a field holds one value for every vehicle or a list
with one value per vehicle (lead first); :meth:`~v2xsafety.params.Params.for_vehicle`
gives one vehicle's plain section.  ``vehicle.preset`` ("car" or "van", see
:mod:`v2xsafety.vehicle.presets`) supplies the ``[vehicle]`` and ``[brakes]``
values a scenario does not give.  The tyre's road curves (the surface presets of the Magic
Formula and their checks) are in :mod:`v2xsafety.vehicle.surfaces`, the ``.tir`` reader in
:mod:`v2xsafety.vehicle.tir`; both are re-exported here.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, fields
from typing import Any, ClassVar, NamedTuple

from v2xsafety.errors import InputError
from v2xsafety.params import Params, param
from v2xsafety.vehicle.presets import PRESET_NAMES, PRESETS
from v2xsafety.vehicle.surfaces import (  # noqa: F401 (the tyre's curves, re-exported)
    CURVE_FIELDS,
    MAGIC_FORMULA,
    MU_LOCK_MIN,
    SURFACES,
    fill_tyre_curve,
    magic_formula_checks,
)
from v2xsafety.vehicle.tir import (  # noqa: F401 (the file reader, re-exported)
    MAX_TIR_BYTES,
    TIR_NEUTRAL,
    TIR_SCALING_REFUSED,
    TIR_SCALING_USED,
    TIR_USED,
    _read_tir_cached,
    read_tir,
)

#: ``abs.cycle``: the slip-threshold controller (1.10, default) or the Bosch cycle (1.10b)
ABS_CYCLES = ("slip", "bosch")

#: ``brakes.distribution``: the fixed split (default, the paper's car) or EBD (1.9b)
BRAKE_DISTRIBUTIONS = ("fixed", "ebd")

#: ``vehicle.load_transfer``: the pitch mode (1.3b, default) or quasi-static (1.3)
LOAD_TRANSFER_MODELS = ("pitch", "quasi_static")

#: Accepted dynamic index I_y / (M l_f l_r) of a given ``pitch_inertia_kgm2``: passenger
#: cars lie near 1 (Gillespie, ch. 5); 0.2-5 admits any body from a low sports car to a
#: long-overhang bus while keeping the pitch mode within reach of the internal step
DYNAMIC_INDEX_RANGE = (0.2, 5.0)


def preset_fields(
    cls: type[Params], preset: str | Sequence[str], given: Mapping[str, Any] = ()
) -> dict[str, Any]:
    """The fields of section ``cls`` with the values of ``preset`` where not ``given``.

    Parameters
    ----------
    cls : type
        :class:`VehicleParams` or :class:`BrakeParams` (the sections presets cover).
    preset : str or sequence of str
        A preset name of :mod:`v2xsafety.vehicle.presets`, or one per vehicle.
    given : mapping
        Values the user gave; they win over the preset.

    Returns
    -------
    dict
        ``given`` plus, for every field some preset sets, its value: a scalar when
        every vehicle's preset agrees, else a list with one value per vehicle.
        Unknown names are left for the section's own validation to report.
    """
    if isinstance(preset, str):
        names = [preset]
    else:  # one per vehicle; another type (a number) is left for the section to report
        names = list(preset) if isinstance(preset, list | tuple) else []
    canon = {p.lower(): p for p in PRESET_NAMES}
    if not names or not all(isinstance(n, str) and n.lower() in canon for n in names):
        return dict(given)
    tables = [PRESETS[canon[n.lower()]].get(cls.section, {}) for n in names]
    defaults = {f.name: f.default for f in fields(cls)}
    out = dict(given)
    for key in sorted({k for t in tables for k in t}, key=list(defaults).index):
        if key in out:
            continue
        vals = [t.get(key, defaults[key]) for t in tables]
        out[key] = vals[0] if all(v == vals[0] for v in vals) else vals
    return out


@dataclass(frozen=True)
class VehicleParams(Params):
    """Chassis of each vehicle: one value for all, or a list with one per vehicle.

    ``preset`` names the vehicle type.  Its values are filled in by the scenario
    loader and by :meth:`from_preset`; the plain constructor takes the values it is
    given (the field defaults are the "car"), so build a van with
    ``VehicleParams.from_preset("van")`` (and ``BrakeParams.from_preset("van")``).
    """

    section: ClassVar[str] = "vehicle"
    per_vehicle: ClassVar[bool] = True

    preset: str = param(
        "car",
        "",
        "vehicle type whose values fill the [vehicle] and [brakes] fields not given "
        "(car: the paper's 1580 kg car; van: a loaded 2.5 t van, docs/assumptions.md)",
        choices=PRESET_NAMES,
    )

    mass_kg: float = param(1580.0, "kg", "vehicle mass M (paper Sec. 5)", ge=100.0, le=60000.0)
    wheelbase_m: float = param(2.34, "m", "wheelbase W_b (paper Sec. 5)", ge=0.5, le=20.0)
    cg_to_front_axle_m: float = param(
        0.936, "m", "distance l_f from the centre of gravity to the front axle", gt=0.0
    )
    cg_height_m: float = param(0.55, "m", "height h of the centre of gravity", gt=0.0, le=3.0)
    wheel_radius_m: float = param(
        0.30, "m", "effective tyre radius R_e (paper Sec. 5)", ge=0.1, le=2.0
    )
    wheel_inertia_front_kgm2: float = param(
        1.8, "kg m^2", "rotational inertia J_f of the front axle (both wheels)", ge=0.05,
        le=100.0,
    )  # fmt: skip
    wheel_inertia_rear_kgm2: float = param(
        1.6, "kg m^2", "rotational inertia J_r of the rear axle (both wheels)", ge=0.05,
        le=100.0,
    )  # fmt: skip
    length_m: float = param(4.7, "m", "body length (for bumper-to-bumper gaps)", gt=0.0, le=30.0)
    drag_coefficient: float = param(0.30, "", "aerodynamic drag coefficient c_d", ge=0.0, le=2.0)
    frontal_area_m2: float = param(2.2, "m^2", "frontal area A_f", ge=0.0, le=20.0)
    air_density_kgpm3: float = param(1.2, "kg/m^3", "air density rho", ge=0.0, le=2.0)
    rolling_resistance: float = param(
        0.010, "", "rolling resistance coefficient f_r", ge=0.0, le=0.1
    )
    max_drive_accel_mps2: float = param(
        3.0, "m/s^2", "largest acceleration the powertrain can deliver", ge=0.0, le=15.0
    )
    powertrain_tau_s: float = param(
        0.3, "s", "first-order time constant tau_d of the drive torque", gt=0.0, le=5.0
    )
    max_power_w: float = param(
        150e3,
        "W",
        "largest drive power at the driven wheels, T_d omega <= P_max (eq. 1.8b; 150 kW: "
        "a mid-size petrol or diesel car)",
        gt=0.0,
        le=2e6,
    )
    max_wheel_speed_mps: float = param(
        69.4,
        "m/s",
        "wheel-speed limit (rev limiter): the drive torque is cut while the driven wheels' "
        "surface speed R_e omega_f exceeds it, with or without traction control (eq. 1.8d; "
        "69.4 m/s = 250 km/h, the usual electronic top-speed limit)",
        ge=5.0,
        le=150.0,
    )
    traction_control: bool = param(
        True,
        "",
        "traction control: the drive torque is cut so the driven axle's slip stays at or "
        "below the tyre's peak slip (eq. 1.8c)",
    )
    # Load transfer, eq. (1.3) / (1.3b).  Suspension defaults: ride frequencies 1.2 Hz
    # front, 1.4 Hz rear and damping ratio 0.3 (Gillespie, Fundamentals of Vehicle
    # Dynamics, SAE 1992, ch. 5-6: passenger cars ~1.0-1.5 Hz, front below rear, damping
    # ratio 0.2-0.4) on the paper car's static axle loads of 948 / 632 kg, k = m (2 pi f)^2,
    # c = 2 zeta sqrt(k m), to 3 significant figures (docs/assumptions.md)
    load_transfer: str = param(
        "pitch",
        "",
        "load transfer: pitch (the body's pitch mode on its suspension, eq. 1.3b) or "
        "quasi_static (instantaneous, eq. 1.3: the model before the pitch mode)",
        choices=LOAD_TRANSFER_MODELS,
    )
    suspension_rate_front_npm: float = param(
        53900.0, "N/m", "ride rate k_f of the front axle at the wheels (both wheels; 1.2 Hz "
        "on the car's 948 kg front load), eq. (1.3b)", ge=1.0e3, le=1.0e7,
    )  # fmt: skip
    suspension_rate_rear_npm: float = param(
        48900.0, "N/m", "ride rate k_r of the rear axle at the wheels (both wheels; 1.4 Hz "
        "on the car's 632 kg rear load), eq. (1.3b)", ge=1.0e3, le=1.0e7,
    )  # fmt: skip
    suspension_damping_front_nspm: float = param(
        4290.0, "N s/m", "damping c_f of the front axle at the wheels (both wheels; damping "
        "ratio 0.3), eq. (1.3b)", ge=0.0, le=1.0e6,
    )  # fmt: skip
    suspension_damping_rear_nspm: float = param(
        3340.0, "N s/m", "damping c_r of the rear axle at the wheels (both wheels; damping "
        "ratio 0.3), eq. (1.3b)", ge=0.0, le=1.0e6,
    )  # fmt: skip
    pitch_inertia_kgm2: float = param(
        0.0, "kg m^2", "pitch inertia I_y of the sprung body about its centre of gravity "
        "(0: M l_f l_r, a dynamic index k^2 / (l_f l_r) of 1), eq. (1.3b)", ge=0.0, le=1.0e6,
    )  # fmt: skip
    anti_dive: float = param(
        0.0, "", "anti-dive share eps of the load transfer carried by the suspension "
        "linkages (instantaneous, no pitch), eq. (1.3b)", ge=0.0, le=1.0,
    )  # fmt: skip

    @classmethod
    def from_preset(cls, name: str | Sequence[str], **overrides: Any) -> VehicleParams:
        """The chassis of preset ``name`` ("car" or "van", or one per vehicle).

        Parameters
        ----------
        name : str or sequence of str
            Preset of :mod:`v2xsafety.vehicle.presets`.
        **overrides
            Field values that win over the preset's.

        Examples
        --------
        >>> VehicleParams.from_preset("van", mass_kg=2800.0).mass_kg
        2800.0
        """
        given = {"preset": list(name) if not isinstance(name, str) else name, **overrides}
        return cls(**preset_fields(cls, name, given))

    def _check(self) -> None:
        if not self.cg_to_front_axle_m < self.wheelbase_m:
            raise InputError(
                f"cg_to_front_axle_m = {self.cg_to_front_axle_m!r} is out of range: "
                f"allowed (0, wheelbase_m = {self.wheelbase_m!r}) m"
            )
        if self.pitch_inertia_kgm2 != 0.0:
            ref = (
                self.mass_kg
                * self.cg_to_front_axle_m
                * (self.wheelbase_m - self.cg_to_front_axle_m)
            )
            lo, hi = DYNAMIC_INDEX_RANGE[0] * ref, DYNAMIC_INDEX_RANGE[1] * ref
            if not lo <= self.pitch_inertia_kgm2 <= hi:
                raise InputError(
                    f"pitch_inertia_kgm2 = {self.pitch_inertia_kgm2!r} is out of range for "
                    f"this vehicle: allowed 0 (M l_f l_r) or [{lo:.4g}, {hi:.4g}] kg m^2 "
                    f"(dynamic index I_y / (M l_f l_r) in [{DYNAMIC_INDEX_RANGE[0]}, "
                    f"{DYNAMIC_INDEX_RANGE[1]}])"
                )

    @property
    def pitch_inertia(self) -> float:
        """Pitch inertia I_y [kg m^2] of eq. (1.3b): ``pitch_inertia_kgm2``, or when it is 0
        M l_f l_r (dynamic index 1; Gillespie, Fundamentals of Vehicle Dynamics, ch. 5)."""
        _require_uniform(self)
        if self.pitch_inertia_kgm2 > 0.0:
            return self.pitch_inertia_kgm2
        lf = self.cg_to_front_axle_m
        return self.mass_kg * lf * (self.wheelbase_m - lf)


@dataclass(frozen=True)
class TyreParams(Params):
    """Tyre-road contact: a Magic Formula surface preset (eq. 1.6)."""

    section: ClassVar[str] = "tyre"
    per_vehicle: ClassVar[bool] = True

    surface: str = param(
        "dry", "", "road surface preset (Magic Formula B, C, D, E)", choices=SURFACES
    )
    friction_scale: float = param(
        1.0, "", "multiplier on the preset's peak friction D (mu_peak = scale * D)", ge=0.05, le=1.5
    )
    # Any Magic Formula curve, eq. (1.6).  All four 0 (the default): the curve of tir_file,
    # else of the surface preset.  Any of them nonzero: a custom curve of the four values
    # (e = 0 included).  All or nothing: a scenario that gives some of them has the others
    # filled from tir_file / the surface preset by the loader (fill_tyre_curve, so the
    # resolved scenario states all four); the constructor refuses b, c or d missing.
    # friction_scale still multiplies d.
    b: float = param(0.0, "", "Magic Formula stiffness factor B (0 with c, d, e: the "
                     "preset's; give one and the others are filled from the preset)", ge=0.0,
                     le=100.0)  # fmt: skip
    c: float = param(0.0, "", "Magic Formula shape factor C (all-or-nothing with b, d, e)",
                     ge=0.0, le=3.0)  # fmt: skip
    d: float = param(0.0, "", "Magic Formula peak friction D (all-or-nothing with b, c, e)",
                     ge=0.0, le=2.0)  # fmt: skip
    e: float = param(
        0.0, "", "Magic Formula curvature factor E (all-or-nothing with b, c, d)",
        ge=-10.0, le=10.0,
    )  # fmt: skip
    tir_file: str = param(
        "",
        "",
        "MF-Tyre / PAC2002 property file (.tir) whose longitudinal pure-slip coefficients "
        "(PCX1, PDX1-2, PEX1-4, PKX1-3, PHX1-2, PVX1-2, FNOMIN and their scaling factors, "
        "eq. 1.6c) replace the surface preset; others that act are refused; relative to "
        "the scenario file",
    )
    # Load dependence, eq. (1.6b), a subset of PAC2002 / MF 5.2 (0: load-independent)
    nominal_load_n: float = param(
        4000.0, "N", "nominal wheel load F_z0 of the load dependence (FNOMIN)", gt=0.0, le=1e5
    )
    p_dx2: float = param(
        0.0, "", "peak friction D (1 + p_dx2 dfz), dfz = (F_z - F_z0) / F_z0 (PDX2 / PDX1)",
        ge=-1.0, le=1.0,
    )  # fmt: skip
    p_kx2: float = param(
        0.0, "", "slip stiffness K / F_z = (p_Kx1 + p_kx2 dfz) exp(p_kx3 dfz), p_Kx1 = B C D "
        "(PKX2)", ge=-100.0, le=100.0,
    )  # fmt: skip
    p_kx3: float = param(
        0.0, "", "exponential load dependence of the slip stiffness (PKX3)", ge=-5.0, le=5.0
    )

    # Combined-slip reduction of the lateral force, eq. (1.13) (Magic Formula 5.2 / PAC2002
    # weighting function G_y,kappa).  Defaults: the PAC2002 example tyre of the MSC ADAMS/Tire
    # handbook, as published with the CommonRoad vehicle models (Althoff et al., 2020).
    r_by1: float = param(
        7.1433, "", "slope factor of the lateral force reduction (RBY1)", gt=0.0, le=100.0
    )
    r_by2: float = param(
        9.1916, "", "variation of that slope with the slip angle (RBY2)", ge=0.0, le=100.0
    )
    r_by3: float = param(-0.027856, "rad", "slip-angle shift of that slope (RBY3)", ge=-0.5, le=0.5)
    r_cy1: float = param(
        1.0719, "", "shape factor of the lateral force reduction (RCY1)", gt=0.0, le=2.0
    )
    r_ey1: float = param(
        -0.27572, "", "curvature factor of the lateral force reduction (REY1)", ge=-10.0, le=1.0
    )
    r_hy1: float = param(
        5.7448e-6, "", "slip shift of the lateral force reduction (RHY1)", ge=-0.1, le=0.1
    )
    reserve_slip_angle_deg: float = param(
        2.0,
        "deg",
        "slip angle of the manoeuvre at which the lateral reserve is judged (lane change: 1-3)",
        gt=0.0,
        le=20.0,
    )

    def _check(self) -> None:
        if self.tir_file:
            tir = read_tir(self.tir_file)
            moved = [
                n for n in ("p_dx2", "p_kx2", "p_kx3", "nominal_load_n")
                if getattr(self, n) != _TYRE_DEFAULTS[n] and getattr(self, n) != tir[n]
            ]  # fmt: skip
            if moved:
                raise InputError(
                    f"{moved[0]} = {getattr(self, moved[0])!r} conflicts with tyre.tir_file, "
                    "which gives the load dependence: set one or the other"
                )
        if self.custom_curve:
            missing = [f"tyre.{f}" for f in ("b", "c", "d") if getattr(self, f) == 0.0]
            if missing:
                raise InputError(
                    f"{', '.join(missing)} not given (0): b, c, d and e describe one curve; give "
                    "all four (in a scenario file or --set the ones not given are filled "
                    "from the surface preset or tir_file)"
                )
        b, c, d, e = self._base_coefficients()
        why = magic_formula_checks(b, c, d * self.friction_scale, e)
        if why is not None:
            src = f"tir_file {self.tir_file!r}" if self.tir_file else f"surface {self.surface!r}"
            raise InputError(f"{why} (curve from {src} and the coefficients given)")
        # eq. (1.13) normalises by G_0, its value at zero slip: r_Hy1 is a small offset,
        # and a G_0 near or below 0 would flip or blow up the reserve
        alpha = math.radians(self.reserve_slip_angle_deg)
        b = self.r_by1 * math.cos(math.atan(self.r_by2 * (alpha - self.r_by3)))
        x = b * self.r_hy1
        g0 = math.cos(self.r_cy1 * math.atan(x - self.r_ey1 * (x - math.atan(x))))
        if not g0 >= 0.9:
            raise InputError(
                f"r_hy1 = {self.r_hy1!r} is out of range for r_by1 = {self.r_by1!r}, r_cy1 = "
                f"{self.r_cy1!r} at reserve_slip_angle_deg = {self.reserve_slip_angle_deg!r}: "
                f"allowed values that keep the zero-slip weighting G_0 >= 0.9 (here {g0:.3g}); "
                "make |r_hy1| smaller"
            )

    def _base_coefficients(self) -> tuple[float, float, float, float]:
        if self.tir_file:
            t = read_tir(self.tir_file)
            base = (t["b"], t["c"], t["d"], t["e"])
        else:
            base = MAGIC_FORMULA[self.surface]
        if not self.custom_curve:
            return base
        b = self.b if self.b > 0.0 else base[0]
        c = self.c if self.c > 0.0 else base[1]
        d = self.d if self.d > 0.0 else base[2]
        return b, c, d, self.e

    @property
    def custom_curve(self) -> bool:
        """Whether b, c, d, e describe the curve (any of them nonzero)."""
        return self.b != 0.0 or self.c != 0.0 or self.d != 0.0 or self.e != 0.0

    @property
    def coefficients(self) -> tuple[float, float, float, float]:
        """(B, C, D, E) of the curve, with D multiplied by ``friction_scale``.

        ``tir_file`` wins over the ``surface`` preset; when any of ``b``, ``c``, ``d``,
        ``e`` is nonzero, the nonzero ones of ``b``, ``c``, ``d`` and ``e`` (as given) win.
        """
        _require_uniform(self)
        b, c, d, e = self._base_coefficients()
        return b, c, d * self.friction_scale, e

    @property
    def load_params(self) -> tuple[float, float, float, float]:
        """(F_z0 per wheel [N], p_dx2, p_kx2, p_kx3) of eq. (1.6b), from tir_file if given."""
        if self.tir_file:
            t = read_tir(self.tir_file)
            return t["nominal_load_n"], t["p_dx2"], t["p_kx2"], t["p_kx3"]
        return self.nominal_load_n, self.p_dx2, self.p_kx2, self.p_kx3

    @property
    def load_dependent(self) -> bool:
        """Whether the curve depends on the load, eq. (1.6b)."""
        _fz0, pd, pk2, pk3 = self.load_params
        return pd != 0.0 or pk2 != 0.0 or pk3 != 0.0


_TYRE_DEFAULTS = {f.name: f.default for f in fields(TyreParams)}


def _require_uniform(section: Params) -> None:
    lists = section.per_vehicle_lists()
    if lists:
        name = next(iter(lists))
        raise InputError(
            f"{section.section}.{name} has one value per vehicle: take one vehicle's "
            f"section with {section.section}.for_vehicle(i) (or Scenario.vehicle_sections(i))"
        )


@dataclass(frozen=True)
class BrakeParams(Params):
    """Hydraulic brake actuator (eq. 1.9) and the front/rear brake distribution."""

    section: ClassVar[str] = "brakes"
    per_vehicle: ClassVar[bool] = True

    tau_p_s: float = param(
        0.05, "s", "pressure build-up time constant tau_p (first-order lag)", gt=0.0, le=1.0
    )
    max_torque_front_nm: float = param(
        6000.0, "N m", "largest brake torque on the front axle", gt=0.0, le=1e5
    )
    max_torque_rear_nm: float = param(
        3000.0, "N m", "largest brake torque on the rear axle", gt=0.0, le=1e5
    )
    max_torque_rate_nmps: float = param(
        1.0e5, "N m/s", "largest rate of change of brake torque per axle", gt=0.0, le=1e7
    )
    front_share: float = param(
        0.80,
        "",
        "share of the requested brake force on the front axle (fixed split)",
        gt=0.0,
        lt=1.0,
    )
    distribution: str = param(
        "fixed",
        "",
        "brake-force distribution: fixed (front_share and the torque caps, the paper's car) "
        "or ebd (electronic brake-force distribution: the rear torque is capped so the rear "
        "axle keeps ebd_margin to its peak force under its measured load, eq. 1.9b)",
        choices=BRAKE_DISTRIBUTIONS,
    )
    ebd_margin: float = param(
        0.10,
        "",
        "ebd: share of the rear axle's peak force (mu_peak F_z,r R_e) kept in reserve",
        ge=0.0,
        le=0.5,
    )

    @classmethod
    def from_preset(cls, name: str | Sequence[str], **overrides: Any) -> BrakeParams:
        """The brakes of vehicle preset ``name`` ("car" or "van", or one per vehicle).

        Parameters
        ----------
        name : str or sequence of str
            Preset of :mod:`v2xsafety.vehicle.presets` (the ``vehicle.preset`` value).
        **overrides
            Field values that win over the preset's.
        """
        return cls(**preset_fields(cls, name, overrides))


@dataclass(frozen=True)
class AbsParams(Params):
    """Anti-lock braking controller, one per axle: slip thresholds (eq. 1.10, ``cycle =
    "slip"``, the default) or the Bosch wheel-acceleration/slip control cycle (eq. 1.10b,
    ``cycle = "bosch"``; its fields are used only then).

    The slip thresholds are fractions of the surface's peak-force slip kappa*
    (eq. 1.7): the controller is given the road's peak slip, an idealised
    road-friction estimate.
    """

    section: ClassVar[str] = "abs"
    per_vehicle: ClassVar[bool] = True

    enabled: bool = param(True, "", "ABS on (true) or off (false)")
    release_slip_factor: float = param(
        1.2, "", "release pressure when |slip| > factor * peak slip", gt=0.0, le=5.0
    )
    reapply_slip_factor: float = param(
        0.7, "", "build pressure up again when |slip| < factor * peak slip", gt=0.0, le=5.0
    )
    reapply_rate_nmps: float = param(
        1.0e4, "N m/s", "rate of brake torque rise in the ABS reapply phase (at most "
        "brakes.max_torque_rate_nmps)", gt=0.0, le=1e7,
    )  # fmt: skip
    release_rate_nmps: float = param(
        1.0e5, "N m/s", "rate of brake torque fall in the ABS release phases (at most "
        "brakes.max_torque_rate_nmps; a faster actuator executes it, never exceeds it)",
        gt=0.0, le=1e7,
    )  # fmt: skip
    cutoff_speed_mps: float = param(
        1.0, "m/s", "speed below which ABS stops modulating", ge=0.0, le=10.0
    )
    # The control cycle, eq. (1.10) or (1.10b).  The Bosch cycle's phases follow the Bosch
    # Automotive Handbook ("ABS control cycle"); its numbers are choices (docs/assumptions.md)
    cycle: str = param(
        "slip",
        "",
        "ABS control cycle: slip (release / hold / reapply on slip thresholds, eq. 1.10) or "
        "bosch (the wheel-acceleration and slip cycle of Bosch ABS, phases 1-8, eq. 1.10b)",
        choices=ABS_CYCLES,
    )
    decel_threshold_mps2: float = param(
        50.0, "m/s^2", "bosch cycle: -a, the wheel circumferential deceleration R_e d omega/dt "
        "beyond which the pressure is held (phase 2) and, after a release, the end of the "
        "release (phases 3, 8)", gt=0.0, le=200.0,
    )  # fmt: skip
    accel_threshold_mps2: float = param(
        5.0, "m/s^2", "bosch cycle: +a, the wheel acceleration above which the pressure is "
        "held after a release (phases 4, 6) and below which the stepped re-increase starts",
        gt=0.0, le=200.0,
    )  # fmt: skip
    accel_threshold_high_mps2: float = param(
        30.0, "m/s^2", "bosch cycle: +A (> +a), the wheel acceleration above which the "
        "pressure is re-increased at step_rate_nmps (phase 5)", gt=0.0, le=500.0,
    )  # fmt: skip
    lambda1_slip_factor: float = param(
        1.3, "", "bosch cycle: slip threshold lambda_1 = factor * peak slip above which the "
        "pressure is released (phase 3)", gt=0.0, le=5.0,
    )  # fmt: skip
    step_rate_nmps: float = param(
        2.0e4, "N m/s", "bosch cycle: brake torque rate of each re-increase pulse (phase 7) "
        "and of the increase above +A (phase 5)", gt=0.0, le=1e7,
    )  # fmt: skip
    step_on_s: float = param(
        0.002, "s", "bosch cycle: on-time of one re-increase pulse (phase 7)", gt=0.0, le=0.1
    )
    step_hold_s: float = param(
        0.010, "s", "bosch cycle: hold between two re-increase pulses (phase 7)", gt=0.0,
        le=0.5,
    )  # fmt: skip
    hold_s: float = param(
        0.02, "s", "bosch cycle: longest hold after a release without +a (phase 4); then a "
        "slip above lambda_1 releases again, else the stepped re-increase starts", gt=0.0,
        le=0.5,
    )  # fmt: skip

    def _check(self) -> None:
        if not self.reapply_slip_factor < self.release_slip_factor:
            raise InputError(
                f"reapply_slip_factor = {self.reapply_slip_factor!r} is out of range: "
                f"allowed (0, release_slip_factor = {self.release_slip_factor!r})"
            )
        if not self.accel_threshold_mps2 < self.accel_threshold_high_mps2:
            raise InputError(
                f"accel_threshold_mps2 = {self.accel_threshold_mps2!r} is out of range: "
                f"allowed (0, accel_threshold_high_mps2 = {self.accel_threshold_high_mps2!r})"
            )


class VehicleSections(NamedTuple):
    """The four plain (scalar) sections of one vehicle (:meth:`Scenario.vehicle_sections`)."""

    vehicle: VehicleParams
    tyre: TyreParams
    brakes: BrakeParams
    abs: AbsParams


#: Scenario sections that follow the list rule (one value or one per vehicle).
PER_VEHICLE_SECTIONS = ("vehicle", "tyre", "brakes", "abs")
