"""The scenario: every parameter section of one simulation setup.

A scenario file (TOML) has one table per section below; a missing table or
key takes its default.  See ``scenarios/*.toml`` and ``v2xsafety scenario --help``.

The scenario layer composes the sections and asks the registries of parts: it checks
``comm.scheme`` and ``controller.law`` against them (the sections themselves do not
import a registry), holds the sections of registered parts (``[consensus]``, ``[acc]``,
``[cacc]``, ``[aeb]``, a user's law or delivery model) and hands each part only its own
section and the engine context (:meth:`Scenario.engine_context`,
:meth:`Scenario.delivery_part`, :meth:`v2xsafety.control.laws.base.ControlLaw.row`).

The consensus gains given by their deprecated names in ``[controller]``
(``ControllerParams(cp=...)``, :data:`v2xsafety.control.params.DEPRECATED_KEYS`) are
moved into ``[consensus]`` here (:meth:`Scenario._move_legacy_gains`); the scenario's
``controller`` then reads them back from it (``scenario.controller.cp``, deprecated).
"""

from __future__ import annotations

import copy
from dataclasses import dataclass, field, fields
from typing import Any, ClassVar

from v2xsafety.comm.models.base import DeliveryModel
from v2xsafety.comm.models.registry import delivery_model, model_sections
from v2xsafety.comm.params import CommParams
from v2xsafety.constants import MAX_VEHICLES
from v2xsafety.context import EngineContext
from v2xsafety.control.laws.base import ControlLaw
from v2xsafety.control.params import ConsensusParams, ControllerParams
from v2xsafety.errors import InputError
from v2xsafety.params import Params, param
from v2xsafety.scenario.lead import LeadParams
from v2xsafety.traffic.params import TrafficParams
from v2xsafety.vehicle.contact import ContactParams
from v2xsafety.vehicle.params import (
    PER_VEHICLE_SECTIONS,
    AbsParams,
    BrakeParams,
    TyreParams,
    VehicleParams,
    VehicleSections,
)

START_MODES = ("given", "equilibrium")  #: values of platoon.start


@dataclass(frozen=True)
class AnalysisParams(Params):
    """Slip limit kappa_bar_max and desired standstill gap p_f of paper Sec. 4.

    A section of the scenario, read by :mod:`v2xsafety.analysis` (also importable as
    ``v2xsafety.analysis.params.AnalysisParams``).
    """

    section: ClassVar[str] = "analysis"

    max_slip: float = param(0.10, "", "slip limit kappa_bar_max of eq. (max_s_r)", gt=0.0, lt=1.0)
    final_gap_m: float = param(
        2.0,
        "m",
        "desired bumper-to-bumper gap p_f at standstill (eq. max_accel, corrected form)",
        ge=0.0,
        le=1000.0,
    )


@dataclass(frozen=True)
class PlatoonParams(Params):
    """The string of vehicles: vehicle 0 is the lead that faces the danger."""

    section: ClassVar[str] = "platoon"

    initial_speeds_kph: tuple[float, ...] = param(
        (80.0, 95.0),
        "km/h",
        "initial speed of each vehicle, lead first",
        ge=0.0,
        le=300.0,
        min_len=2,
    )
    initial_gaps_m: tuple[float, ...] = param(
        (20.0,),
        "m",
        "initial distance from each vehicle to its predecessor, measured as "
        "initial_gap_reference says (CG to CG by default)",
        gt=0.0,
        le=1000.0,
    )
    initial_gap_reference: str = param(
        "cg",
        "",
        "what initial_gaps_m measure: cg (centre of gravity to centre of gravity) or bumper "
        "(rear bumper of the predecessor to front bumper, as test protocols give them)",
        choices=("cg", "bumper"),
    )
    start: str = param(
        "given",
        "",
        "given: the gaps of initial_gaps_m; equilibrium: each follower starts at its control "
        "law's desired gap at its initial speed (standstill spacing + time headway x speed), "
        "times gap_factor, which then replace initial_gaps_m",
        choices=START_MODES,
    )
    gap_factor: float = param(
        1.0,
        "",
        "start = equilibrium: the initial gaps as a multiple of the law's desired gaps, in the "
        "law's own measure (1: at rest; a sweep axis for the distance from equilibrium)",
        gt=0.0,
        le=100.0,
    )

    def _check(self) -> None:
        n = len(self.initial_speeds_kph)
        if n > MAX_VEHICLES:  # before the per-vehicle checks, which grow with n
            raise InputError(
                f"initial_speeds_kph has {n} entries: at most {MAX_VEHICLES} vehicles "
                "(docs/assumptions.md, 'Resources')"
            )
        if self.start == "given" and self.gap_factor != 1.0:
            raise InputError(
                f"gap_factor = {self.gap_factor!r} is not allowed with start = 'given': allowed "
                "1.0 (the factor scales the law's equilibrium gaps: set start = 'equilibrium')"
            )
        # start = equilibrium: the scenario computes the gaps (Scenario.__post_init__)
        if self.start == "given" and len(self.initial_gaps_m) != n - 1:
            raise InputError(
                f"initial_gaps_m has {len(self.initial_gaps_m)} entries: "
                f"exactly {n - 1} needed (one per follower of the {n} vehicles in "
                f"{self.section}.initial_speeds_kph)"
            )

    @property
    def n_vehicles(self) -> int:
        """Number of vehicles N, the lead included."""
        return len(self.initial_speeds_kph)


@dataclass(frozen=True)
class DangerParams(Params):
    """The danger event and the lead vehicle's own (ADAS) braking response."""

    section: ClassVar[str] = "danger"

    mode: str = param(
        "scripted",
        "",
        "scripted: the danger occurs at time_s; bernoulli: each step with rate_per_s * T_s",
        choices=("scripted", "bernoulli"),
    )
    time_s: float = param(0.0, "s", "time of a scripted danger", ge=0.0)
    rate_per_s: float = param(
        0.01, "1/s", "mean rate of dangers in bernoulli mode", gt=0.0, le=100.0
    )
    lead_decel_mps2: float = param(
        5.0, "m/s^2", "deceleration the lead's ADAS requests after detection", gt=0.0, le=15.0
    )


@dataclass(frozen=True)
class SimParams(Params):
    """Time integration and randomness."""

    section: ClassVar[str] = "sim"

    dt_s: float = param(
        0.001, "s", "integration time step of the vehicle dynamics", ge=1e-5, le=0.1
    )
    horizon_s: float = param(15.0, "s", "simulated duration", gt=0.0, le=36000.0)
    seed: int = param(0, "", "seed of every random draw", ge=0, le=2**63 - 1)
    trace_every: int = param(10, "", "keep every n-th integration step in traces", ge=1, le=100000)


@dataclass(frozen=True)
class Scenario:
    """A complete, validated simulation setup.

    Build one with :func:`v2xsafety.scenario.load_scenario` (from a TOML file)
    or directly from the section dataclasses.
    """

    name: str = "scenario"
    description: str = ""
    vehicle: VehicleParams = field(default_factory=VehicleParams)
    tyre: TyreParams = field(default_factory=TyreParams)
    brakes: BrakeParams = field(default_factory=BrakeParams)
    abs: AbsParams = field(default_factory=AbsParams)
    controller: ControllerParams = field(default_factory=ControllerParams)
    comm: CommParams = field(default_factory=CommParams)
    platoon: PlatoonParams = field(default_factory=PlatoonParams)
    danger: DangerParams = field(default_factory=DangerParams)
    sim: SimParams = field(default_factory=SimParams)
    analysis: AnalysisParams = field(default_factory=AnalysisParams)
    traffic: TrafficParams = field(default_factory=TrafficParams)
    lead: LeadParams = field(default_factory=LeadParams)
    contact: ContactParams = field(default_factory=ContactParams)
    #: sections owned by parts (control laws: ``[acc]``, ``[cacc]``, a user's; delivery
    #: models): (name, section) pairs; every registered part's section is present, defaults
    #: if not set, and so is every handed-in part's (below); a section of an unregistered
    #: part may be given too (``replace(priv=PrivParams(...))``)
    parts: tuple[tuple[str, Params], ...] = ()
    #: parts handed in, not registered (ControlLaw, DeliveryModel objects): names that
    #: ``controller.law`` and ``comm.scheme`` may take in this scenario besides the
    #: registered ones, and their sections a scenario file may hold
    #: (``load_scenario(path, parts=[law, model])``); not compared, not written
    handed_in: tuple[Any, ...] = field(default=(), compare=False, repr=False)

    SECTIONS: ClassVar[tuple[str, ...]] = (
        "vehicle", "tyre", "brakes", "abs", "controller", "comm", "platoon", "danger", "sim",
        "analysis", "traffic", "lead", "contact",
    )  # fmt: skip

    def __post_init__(self) -> None:
        self._check_handed_in()
        self._canonical_names()
        given = dict(self.parts)
        for name, cls in {**part_sections(), **self._handed_in_sections()}.items():
            if name not in given:
                given[name] = cls()
        for name, sec in given.items():
            if name in self.SECTIONS or not isinstance(sec, Params):
                raise InputError(
                    f"section [{name}] is not a part's section: a part's section is a "
                    "Params instance under a name that is not a fixed section's"
                )
        self._move_legacy_gains(given)
        object.__setattr__(self, "parts", tuple(sorted(given.items())))
        if self.platoon.start == "equilibrium":
            object.__setattr__(self, "platoon", self._equilibrium_platoon())
        self._check()

    def _check_handed_in(self) -> None:
        """InputError unless every handed-in part is a ControlLaw or a DeliveryModel."""
        for part in self.handed_in:
            if not isinstance(part, ControlLaw | DeliveryModel):
                raise InputError(
                    f"part {part!r} is not allowed: a ControlLaw or a DeliveryModel object"
                )

    def _handed(self, kind: type, name: Any) -> Any:
        """The handed-in part of type ``kind`` called ``name`` (any letter case), or None."""
        low = str(name).lower()
        for part in self.handed_in:
            if isinstance(part, kind) and part.name.lower() == low:
                return part
        return None

    def _handed_in_sections(self) -> dict[str, type[Params]]:
        """The sections of the handed-in parts, name -> class."""
        out = {p.params.section: p.params for p in self.handed_in if p.params is not None}
        for name in out:
            if name in self.SECTIONS:
                raise InputError(
                    f"a handed-in part's section [{name}] is a fixed section: give its params "
                    "class a section name of its own"
                )
        return out

    def law_part(self) -> ControlLaw:
        """The control law ``controller.law`` names: a handed-in one, else the registry's."""
        from v2xsafety.control.laws import get_law

        return self._handed(ControlLaw, self.controller.law) or get_law(self.controller.law)

    def _model_named(self, name: Any) -> DeliveryModel:
        """The delivery model called ``name``: a handed-in one, else the registry's."""
        return self._handed(DeliveryModel, name) or delivery_model(name)

    def _canonical_names(self) -> None:
        """``comm.scheme`` and ``controller.law`` checked against the handed-in parts and
        the registries, stored in their spelling (InputError naming the field otherwise)."""
        scheme = self._model_named(self.comm.scheme).name
        if scheme != self.comm.scheme:
            object.__setattr__(self, "comm", self.comm.replace(scheme=scheme))
        law = self.law_part().name
        if law != self.controller.law:
            object.__setattr__(self, "controller", self.controller.replace(law=law))

    def _move_legacy_gains(self, parts: dict[str, Params]) -> None:
        """Move gains given as ``ControllerParams(cp=...)`` into ``parts["consensus"]``.

        A gain given both ways with different values, the ``[consensus]`` one not its
        default, is an InputError naming both keys.  The scenario keeps its own copy of
        ``controller`` that reads the gains from ``[consensus]`` (the deprecated
        ``controller.cp`` ...): a copy, since a section may be shared by scenarios.
        """
        sec = parts.get(ConsensusParams.section)
        if not isinstance(sec, ConsensusParams):  # the consensus law replaced by a user's
            return
        ctrl = self.controller
        legacy = dict(ctrl.legacy_gains)
        if legacy:
            defaults = ConsensusParams()
            for key, value in legacy.items():
                now = getattr(sec, key)
                if now != value and now != getattr(defaults, key):
                    raise InputError(
                        f"controller.{key} = {value!r} and consensus.{key} = {now!r} "
                        f"disagree: give it once, as consensus.{key} (controller.{key} is "
                        "its deprecated alias)"
                    )
            sec = sec.replace(**legacy)
            parts[ConsensusParams.section] = sec
            ctrl = ctrl.replace(legacy_gains=())
        else:
            ctrl = copy.copy(ctrl)
        object.__setattr__(ctrl, "_consensus", sec)
        object.__setattr__(self, "controller", ctrl)

    def engine_context(self) -> EngineContext:
        """What the engine hands a part besides its own section (sample time, vehicles,
        seed, time step, horizon)."""
        return EngineContext(
            sample_time_s=self.controller.sample_time_s,
            dt_s=self.sim.dt_s,
            n_vehicles=self.platoon.n_vehicles,
            seed=self.sim.seed,
            horizon_s=self.sim.horizon_s,
        )

    def delivery_part(self, scheme: str | DeliveryModel | None = None) -> DeliveryModel:
        """The delivery model ``scheme`` (default ``comm.scheme``), bound to its section.

        A model that owns a section (``DeliveryModel.params``) gets this scenario's
        instance of it (:meth:`~v2xsafety.comm.models.base.DeliveryModel.bind`) when the
        scenario has that section (every registered or handed-in model's is there); an
        unregistered model handed in as an object whose section the scenario lacks keeps
        the section it was bound to, or gets its params class's defaults.  A model
        without a section is returned as it is.  ``scheme`` may be a name (any letter
        case: a handed-in part's or a registered one) or a model object.
        """
        if isinstance(scheme, DeliveryModel):
            model = scheme
        else:
            model = self._model_named(self.comm.scheme if scheme is None else scheme)
        if model.params is None:
            return model
        name = model.params.section
        if name in self.section_names:
            sec = self.section_params(name)
        elif model.section is not None:
            return model
        else:
            sec = model.params()
        return model if model.section is sec else model.bind(sec)

    def _equilibrium_platoon(self) -> PlatoonParams:
        """``platoon`` with the gaps at the law's spacing policy (``platoon.start``).

        Follower i starts ``gap_factor * (s_0 + h v_i)`` behind vehicle i - 1, with ``s_0``,
        ``h`` and the measure (CG to CG or bumper to bumper) of the law's spacing policy
        (:attr:`v2xsafety.control.laws.ControlLaw.spacing`) and ``v_i`` its initial speed,
        written in ``platoon.initial_gap_reference``.
        """
        from v2xsafety.constants import KPH

        pl = self.platoon
        law = self.law_part()
        if law.spacing is None:
            raise InputError(
                f"platoon.start = 'equilibrium' is not allowed with controller.law = "
                f"{law.name!r}: the law declares no spacing policy (use start = 'given')"
            )
        policy = law.spacing_policy(self)
        gaps = []
        for k, v in enumerate(pl.initial_speeds_kph[1:]):
            g = pl.gap_factor * policy.gap_m(v * KPH)
            half = 0.5 * (self._length(k) + self._length(k + 1))
            if policy.reference != pl.initial_gap_reference:
                g += half if policy.reference == "bumper" else -half
            gaps.append(float(g))
        try:
            return pl.replace(initial_gaps_m=tuple(gaps))
        except InputError as exc:
            raise InputError(
                f"platoon.start = 'equilibrium' gives {exc} (law {law.name!r}: "
                f"{policy.standstill_m:g} m + {policy.headway_s:g} s x speed, "
                f"{policy.reference}, times platoon.gap_factor = {pl.gap_factor:g})"
            ) from None

    @property
    def section_names(self) -> tuple[str, ...]:
        """Every section of this scenario: the fixed ones, then those of registered parts."""
        return self.SECTIONS + tuple(name for name, _ in self.parts)

    def _check(self) -> None:
        """Constraints across sections."""
        n = self.platoon.n_vehicles
        for sec in PER_VEHICLE_SECTIONS:  # the list rule: one value, or one per vehicle
            for name, length in getattr(self, sec).per_vehicle_lists().items():
                if length not in (1, n):
                    raise InputError(
                        f"{sec}.{name} has {length} values: allowed 1 (all vehicles) or {n} "
                        "(one per vehicle of platoon.initial_speeds_kph)"
                    )
        fastest = min(  # of the fastest vehicle
            self.brakes.values_of("tau_p_s") + self.vehicle.values_of("powertrain_tau_s")
        )
        if self.sim.dt_s > fastest:
            lo = next(f for f in fields(self.sim) if f.name == "dt_s").metadata["ge"]
            raise InputError(
                f"sim.dt_s = {self.sim.dt_s!r} is out of range: allowed [{lo!r}, {fastest!r}] s "
                "(no larger than the fastest actuator time constant, brakes.tau_p_s or "
                "vehicle.powertrain_tau_s)"
            )
        tr = self.traffic
        if tr.source == "sumo" and tr.queue_dynamics == "transient":
            if self.comm.queue_model != "stationary":
                raise InputError(
                    f"comm.queue_model = {self.comm.queue_model!r} is not allowed with "
                    "traffic.queue_dynamics = 'transient': choose stationary (the transient "
                    "law is the M(t)/M/1 queue)"
                )
        if self.danger.mode == "scripted" and not self.danger.time_s < self.sim.horizon_s:
            raise InputError(
                f"danger.time_s = {self.danger.time_s!r} is out of range: allowed [0, "
                f"sim.horizon_s = {self.sim.horizon_s!r}) s (a danger after the horizon is "
                "never simulated)"
            )
        cg = self.cg_gaps_m()
        bumper = self.platoon.initial_gap_reference == "bumper"
        for k, gap in enumerate(self.platoon.initial_gaps_m):
            half = 0.5 * (self._length(k) + self._length(k + 1))
            if bumper:
                if not gap > 0.0:
                    raise InputError(
                        f"platoon.initial_gaps_m[{k}] = {gap!r} is out of range: allowed > 0 m "
                        f"(bumper to bumper: vehicles {k} and {k + 1} touch or overlap at t = 0)"
                    )
            elif not cg[k] > half:
                raise InputError(
                    f"platoon.initial_gaps_m[{k}] = {gap!r} is out of range: allowed > {half!r} m "
                    f"(CG to CG: at or below half the sum of their vehicle.length_m, vehicles "
                    f"{k} and {k + 1} overlap at t = 0)"
                )
        ratio = self.controller.sample_time_s / self.sim.dt_s
        if ratio < 1.0 - 1e-9 or abs(ratio - round(ratio)) > 1e-6:
            raise InputError(
                f"controller.sample_time_s = {self.controller.sample_time_s!r} is out of range: "
                f"allowed a whole multiple of sim.dt_s = {self.sim.dt_s!r} s"
            )

    def _length(self, i: int) -> float:
        """``vehicle.length_m`` of vehicle ``i`` (one value or one per vehicle) [m]."""
        lengths = self.vehicle.values_of("length_m")
        return float(lengths[min(i, len(lengths) - 1)])

    def cg_gaps_m(self) -> tuple[float, ...]:
        """The initial gaps as the engine uses them: centre of gravity to centre of gravity [m].

        ``platoon.initial_gaps_m`` as given when ``platoon.initial_gap_reference = "cg"``;
        with ``"bumper"`` each bumper-to-bumper gap plus half of both vehicles'
        ``vehicle.length_m`` (vehicle k and its predecessor k - 1), the one place where the
        two readings meet.

        Returns
        -------
        tuple of float
            One CG-to-CG distance per follower [m].
        """
        gaps = tuple(float(g) for g in self.platoon.initial_gaps_m)
        if self.platoon.initial_gap_reference != "bumper":
            return gaps
        return tuple(
            g + 0.5 * (self._length(k) + self._length(k + 1)) for k, g in enumerate(gaps)
        )

    @property
    def control_substeps(self) -> int:
        """Integration steps per controller sample, T_s / dt."""
        return int(round(self.controller.sample_time_s / self.sim.dt_s))

    def vehicle_sections(self, i: int) -> VehicleSections:
        """The plain vehicle, tyre, brakes and ABS sections of vehicle ``i`` (0 = lead).

        Raises
        ------
        InputError
            ``i`` is not a vehicle of ``platoon.initial_speeds_kph``.
        """
        n = self.platoon.n_vehicles
        if isinstance(i, bool) or not isinstance(i, int) or not 0 <= i < n:
            raise InputError(
                f"vehicle {i!r} is out of range: allowed 0 to {n - 1} (the vehicles of "
                "platoon.initial_speeds_kph, lead = 0)"
            )
        return VehicleSections(*(getattr(self, sec).for_vehicle(i) for sec in PER_VEHICLE_SECTIONS))

    def section_params(self, name: str) -> Params:
        """The section dataclass called ``name`` (a fixed section or a part's)."""
        if name in self.SECTIONS:
            return getattr(self, name)
        for part, sec in self.parts:
            if part == name:
                return sec
        raise InputError(f"unknown section {name!r}")

    def to_dict(self) -> dict[str, Any]:
        """The resolved scenario as nested plain dicts (TOML-compatible)."""
        out: dict[str, Any] = {"name": self.name, "description": self.description}
        for s in self.section_names:
            out[s] = self.section_params(s).to_dict()
        return out

    def replace(self, **sections: Any) -> Scenario:
        """A validated copy with some sections replaced (fixed or parts' sections).

        A keyword that is neither a field nor a part's section of this scenario adds the
        section of an unregistered part: ``replace(priv=PrivParams(...))`` (its
        ``section`` must be the keyword); ``handed_in=(law, model)`` hands parts in.
        """
        kw = {f.name: getattr(self, f.name) for f in fields(self)}
        parts = dict(self.parts)
        ctrl = sections.get("controller")
        legacy = dict(getattr(ctrl, "legacy_gains", ()))
        if legacy and "consensus" not in sections and "consensus" in parts:
            # gains given by their deprecated names replace this scenario's [consensus]
            sections = {**sections, "controller": ctrl.replace(legacy_gains=()),
                        "consensus": parts["consensus"].replace(**legacy)}  # fmt: skip
        for name, sec in sections.items():
            if name in parts:
                parts[name] = sec
            elif name in kw:
                kw[name] = sec
            elif isinstance(sec, Params) and getattr(sec, "section", None) == name:
                parts[name] = sec  # an unregistered part's own section
            else:
                raise InputError(
                    f"unknown section {name!r}: a fixed section, a part's, or a Params "
                    f"instance whose section is {name!r}"
                )
        kw["parts"] = tuple(parts.items())
        return Scenario(**kw)


def part_sections() -> dict[str, type[Params]]:
    """Sections owned by registered parts (control laws, delivery models), name -> class.

    Raises
    ------
    InputError
        A part's section has the name of a fixed section, or two parts claim one name
        with different classes.
    """
    from v2xsafety.control.laws import law_sections

    out = dict(law_sections())
    for name, cls in model_sections().items():
        if name in Scenario.SECTIONS or out.get(name, cls) is not cls:
            raise InputError(
                f"delivery model section [{name}] is taken (a fixed section or another "
                "part's): give its params class a section name of its own"
            )
        out[name] = cls
    return out


SECTION_TYPES: dict[str, type[Params]] = {
    f.name: f.default_factory  # type: ignore[misc]
    for f in fields(Scenario)
    if f.name in Scenario.SECTIONS
}


def section_types() -> dict[str, type[Params]]:
    """Every section a scenario file may have now: the fixed ones and the parts'."""
    return {**SECTION_TYPES, **part_sections()}
