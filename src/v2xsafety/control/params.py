"""Parameters of the engine's controller settings and of the consensus law (eqs. (1), (4)).

Two sections (issue 22):

``[controller]`` (:class:`ControllerParams`)
    the law selector and the engine's settings, which hold for every law: the sample
    time, the acceleration noise, the spacing policy of the engine's errors (eq. (1),
    ``obs[:, O_P]``), the neighbour graph ``W`` handed to every law, the powertrain's
    ceiling, brake-only after the warning and the refusal of unstable loops;
``[consensus]`` (:class:`ConsensusParams`)
    the gains of the paper's consensus law and its add-on, owned by that law as ``[acc]``
    and ``[cacc]`` are owned by theirs.

The gains' old keys in ``[controller]`` (``controller.cp``, ``controller.delta_cp``, ...)
stay as deprecated aliases of ``consensus.*`` (:data:`DEPRECATED_KEYS`): in a scenario
file, ``--set``, a sweep axis, ``ControllerParams(cp=...)`` and ``scenario.controller.cp``
(a :class:`DeprecatedKeyWarning` naming the new key).  docs/assumptions.md, "The
[controller] / [consensus] split", gives the reason for each field.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field
from typing import Any, ClassVar

from v2xsafety.constants import G
from v2xsafety.params import Params, param

__all__ = [
    "ControllerParams",
    "ConsensusParams",
    "TOPOLOGIES",
    "GAIN_KEYS",
    "DEPRECATED_KEYS",
    "DeprecatedKeyWarning",
    "DeprecatedInterfaceWarning",
    "deprecated_key_note",
]

TOPOLOGIES = ("predecessor", "bidirectional", "leader_predecessor")

#: the consensus law's fields, once in [controller] (issue 22 moved them to [consensus])
GAIN_KEYS = ("cp", "cv", "cp0", "cv0", "delta_cp", "delta_cv", "gain_unit")
#: deprecated key -> its key now, as ``section.key``
DEPRECATED_KEYS = {f"controller.{k}": f"consensus.{k}" for k in GAIN_KEYS}


class DeprecatedKeyWarning(DeprecationWarning):
    """A scenario key, override, sweep axis or attribute spelled by its deprecated alias.

    A :class:`DeprecationWarning` that is shown by default (once per key), so that the
    command line prints it as one ``warning: ...`` line on stderr.
    """


class DeprecatedInterfaceWarning(DeprecationWarning):
    """A plugin part, or a caller, using a function's interface from before issue 22
    (``pack(scenario)``, ``f(scenario, ...)``): its sibling for code, not keys.

    Shown by default, like :class:`DeprecatedKeyWarning`, so that the command line (a
    ``--plugin`` module of the old form) prints it as one ``warning: ...`` line.
    """


warnings.filterwarnings("default", category=DeprecatedKeyWarning)
warnings.filterwarnings("default", category=DeprecatedInterfaceWarning)


def deprecated_key_note(old: str) -> str:
    """The one-line note for the deprecated key ``old`` (``"controller.cp"``)."""
    return (
        f"{old} is deprecated: use {DEPRECATED_KEYS[old]} (the consensus law's gains moved "
        "from [controller] to its own section [consensus], issue 22)"
    )


def _warn_deprecated(old: str, stacklevel: int = 3) -> None:
    warnings.warn(deprecated_key_note(old), DeprecatedKeyWarning, stacklevel=stacklevel)


@dataclass(frozen=True)
class ConsensusParams(Params):
    """Gains c^p, c^v, c_0^p, c_0^v and add-on Delta_c^p, Delta_c^v of eq. (4) (paper Sec. 5).

    The section ``[consensus]`` of the consensus law
    (:mod:`v2xsafety.control.laws.consensus`).  The gains multiply the errors of the
    engine's spacing policy (``controller.standstill_spacing_m``,
    ``controller.time_headway_s``) over the neighbour graph ``controller.topology``.
    """

    section: ClassVar[str] = "consensus"

    cp: float = param(0.10, "1/s^2 (si) or g/m", "relative position gain c^p_ij", ge=0.0, le=100.0)
    cv: float = param(0.23, "1/s (si) or g s/m", "relative velocity gain c^v_ij", ge=0.0, le=100.0)
    cp0: float = param(0.08, "1/s^2 (si) or g/m", "absolute position gain c_0^p", ge=0.0, le=100.0)
    cv0: float = param(0.05, "1/s (si) or g s/m", "absolute velocity gain c_0^v", ge=0.0, le=100.0)
    delta_cp: float = param(
        0.04, "1/s^2 (si) or g/m", "add-on position gain Delta_c^p", ge=0.0, le=100.0
    )
    delta_cv: float = param(
        0.11, "1/s (si) or g s/m", "add-on velocity gain Delta_c^v", ge=0.0, le=100.0
    )
    gain_unit: str = param(
        "g",
        "",
        "unit of the gains: 'si' (1/s^2, 1/s) or 'g' (per g: multiplied by 9.81 m/s^2)",
        choices=("si", "g"),
    )

    def si_gains(self) -> tuple[float, float, float, float, float, float]:
        """(c^p, c^v, c_0^p, c_0^v, Delta c^p, Delta c^v) in SI units (1/s^2, 1/s).

        ``gain_unit = "g"``: the paper's numbers are per g, multiplied by
        :data:`v2xsafety.constants.G` = 9.81 m/s^2; ``"si"``: as given.
        """
        s = G if self.gain_unit == "g" else 1.0
        return (
            self.cp * s, self.cv * s, self.cp0 * s, self.cv0 * s,
            self.delta_cp * s, self.delta_cv * s,
        )  # fmt: skip


@dataclass(frozen=True)
class ControllerParams(Params):
    """The law selector and the engine's settings, common to every control law.

    ``law`` names a control law of the registry :mod:`v2xsafety.control.laws`; the
    section takes any name and the scenario asks the registry (which refuses an unknown
    one and stores the registered spelling).  The consensus law's gains are in
    :class:`ConsensusParams` (``[consensus]``); ``ControllerParams(cp=...)`` and
    ``controller.cp`` remain as deprecated aliases (:class:`DeprecatedKeyWarning`): a
    scenario moves such gains into its ``[consensus]`` section
    (:class:`v2xsafety.scenario.Scenario`), and reading ``scenario.controller.cp`` gives
    that section's value.
    """

    section: ClassVar[str] = "controller"
    #: fields that are not keys of the section (no param(): not read from a file, not
    #: written, not described)
    NOT_KEYS: ClassVar[tuple[str, ...]] = ("legacy_gains",)

    law: str = param(
        "consensus",
        "",
        "control law of the followers: consensus (the paper's eq. (4), gains in "
        "[consensus]), acc, cacc, aeb or a registered one (v2xsafety.control.laws)",
    )
    topology: str = param(
        "predecessor", "", "neighbour graph N_i (the matrix W the engine hands every law)",
        choices=TOPOLOGIES,
    )  # fmt: skip
    sample_time_s: float = param(0.01, "s", "controller sampling time T_s", gt=0.0, le=1.0)
    noise_variance_m2ps4: float = param(
        0.0, "m^2/s^4", "variance of the Gaussian acceleration noise (paper: 0.2)", ge=0.0, le=10.0
    )
    standstill_spacing_m: float = param(
        10.0,
        "m",
        "desired CG-to-CG distance at standstill of the engine's spacing errors, eq. (1) "
        "(paper Sec. 5)",
        gt=0.0,
        le=200.0,
    )
    time_headway_s: float = param(
        0.0,
        "s",
        "time headway h of the spacing policy: desired gap d + h v_i (0: constant spacing)",
        ge=0.0,
        le=5.0,
    )
    max_accel_mps2: float = param(
        2.0,
        "m/s^2",
        "ceiling of the acceleration the powertrain produces for any law's request (ISO "
        "15622 ACC limit above 20 m/s: 2.0 m/s^2); vehicle.max_drive_accel_mps2 caps it too",
        gt=0.0,
        le=15.0,
    )
    brake_only_after_warning: bool = param(
        False,
        "",
        "once informed of the danger a follower never requests a positive acceleration",
    )
    allow_unstable: bool = param(
        False,
        "",
        "simulate gains whose closed loop (eq. (2), sampled at T_s) is unstable instead of "
        "refusing them",
    )
    #: consensus gains given by their deprecated names (``ControllerParams(cp=...)``),
    #: as (name, value) pairs; a scenario moves them into ``[consensus]``.  Not a key.
    legacy_gains: tuple[tuple[str, Any], ...] = field(default=(), repr=False)

    def to_dict(self) -> dict[str, Any]:
        """The section as a plain dict of TOML-compatible values (its keys only)."""
        out = super().to_dict()
        out.pop("legacy_gains", None)
        return out

    def gains_section(self) -> ConsensusParams:
        """The consensus gains this section stands for (no warning).

        The ``[consensus]`` section of the scenario this section belongs to, else the
        gains given by their deprecated names over the defaults.
        """
        attached = self.__dict__.get("_consensus")
        if attached is not None:
            return attached
        return ConsensusParams(**dict(self.legacy_gains))

    def si_gains(self) -> tuple[float, float, float, float, float, float]:
        """Deprecated: :meth:`ConsensusParams.si_gains` of ``[consensus]``."""
        warnings.warn(
            "ControllerParams.si_gains() is deprecated: use the [consensus] section's, "
            "scenario.section_params('consensus').si_gains() (issue 22)",
            DeprecatedKeyWarning,
            stacklevel=2,
        )
        return self.gains_section().si_gains()


def _legacy_property(name: str) -> property:
    def get(self: ControllerParams) -> Any:
        _warn_deprecated(f"controller.{name}")
        return getattr(self.gains_section(), name)

    get.__doc__ = f"Deprecated alias of ``consensus.{name}`` (:class:`ConsensusParams`)."
    return property(get)


for _name in GAIN_KEYS:
    setattr(ControllerParams, _name, _legacy_property(_name))

_dataclass_init = ControllerParams.__init__


def _init(self: ControllerParams, *args: Any, **kwargs: Any) -> None:
    """The dataclass's ``__init__``, also taking the gains by their deprecated names."""
    given = {k: kwargs.pop(k) for k in GAIN_KEYS if k in kwargs}
    _dataclass_init(self, *args, **kwargs)
    if not given:
        return
    for k in given:
        _warn_deprecated(f"controller.{k}")
    merged = {**dict(self.legacy_gains), **given}
    checked = ConsensusParams(**merged)  # InputError naming the field
    pairs = tuple((k, getattr(checked, k)) for k in GAIN_KEYS if k in merged)
    object.__setattr__(self, "legacy_gains", pairs)


_init.__wrapped__ = _dataclass_init  # type: ignore[attr-defined]
ControllerParams.__init__ = _init  # type: ignore[method-assign]
