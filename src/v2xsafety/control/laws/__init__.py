"""Control laws as parts: the registry behind ``controller.law``.

Built in, one file each: ``consensus`` (the paper's eqs. (1)/(4) with the add-on, the
default), ``acc`` (constant time-gap ACC, Rajamani 2012), ``cacc`` (Ploeg et al. 2011) and
``aeb`` (an AEB function with FCW and driver, for the standard AEB tests).
A user law is one ``numba.njit`` kernel registered with :func:`register_law` (see
:mod:`v2xsafety.control.laws.base` for the contract); it then runs through
:func:`~v2xsafety.experiments.simulate_platoon`, ``run``, ``sweep`` and ``reproduce``
(on the command line load the module that registers it with ``--plugin``).

>>> from numba import njit
>>> from v2xsafety.control.laws import register_law
>>> from v2xsafety.control.laws.base import O_GAP, O_V
>>> @njit
... def follow(i, obs, W, theta_i, row):    # brake harder the closer the predecessor
...     return row[0] * (obs[i, O_GAP] - 10.0) + row[1] * (obs[i - 1, O_V] - obs[i, O_V])
>>> law = register_law("p_law", follow, pack=lambda params, ctx: [0.3, 0.8], replace=True)

A law sees only its own section and the engine context: ``pack(params, ctx)``,
``spacing(params)``, ``warning_response(params)``.  A law registered with the interface
before issue 22, ``pack(scenario)`` (one argument named ``scenario`` or ``sc``), still
runs: its callables then get the whole scenario, and the registration warns
(:class:`~v2xsafety.control.params.DeprecatedInterfaceWarning`, shown by default); README,
"The house as parts", shows the one-line change.  A one-argument ``pack`` of any other
name is an InputError: ``pack`` takes ``(params, ctx)``.
"""

from __future__ import annotations

import inspect
import warnings
from collections.abc import Callable, Sequence
from dataclasses import fields
from typing import Any

import numpy as np

from v2xsafety.control.laws import acc, aeb, cacc, consensus
from v2xsafety.control.laws.base import N_OBS, ControlLaw
from v2xsafety.control.laws.base import positional_arity as _positional_arity
from v2xsafety.control.params import DeprecatedInterfaceWarning
from v2xsafety.errors import InputError

__all__ = [
    "ControlLaw",
    "N_OBS",
    "register_law",
    "unregister_law",
    "get_law",
    "law_names",
    "law_sections",
    "pack_law_row",
    "warning_response_of",
    "spacing_policy_of",
]

_LAWS: dict[str, ControlLaw] = {}
_BUILTIN_SECTIONS = {"controller", "vehicle", "tyre", "brakes", "abs", "comm", "platoon",
                     "danger", "sim", "analysis", "traffic", "lead", "contact"}  # fmt: skip


def _add(law: ControlLaw, replace: bool) -> ControlLaw:
    key = law.name.lower()
    if key in _LAWS and not replace:
        raise InputError(
            f"control law {law.name!r} is already registered: pass replace=True to replace it"
        )
    _LAWS[key] = law
    return law


for _m in (consensus, acc, cacc, aeb):
    _add(_m.LAW, replace=False)


def _default_pack(sec: Any, ctx: Any = None) -> np.ndarray:
    """The numeric fields of the law's section in declaration order ([0.0] without one)."""
    if sec is None:
        return np.zeros(1)
    vals = [float(getattr(sec, f.name)) for f in fields(sec) if f.metadata]
    return np.array(vals if vals else [0.0], dtype=float)


def register_law(
    name: str,
    kernel: Any,
    *,
    pack: Callable[[Any], Sequence[float] | np.ndarray] | None = None,
    params: type | None = None,
    acts_before_informed: bool = False,
    uses_trigger: bool = True,
    description: str = "",
    reference: str = "",
    replace: bool = False,
    linearization: Callable[..., Any] | str | None = None,
    spacing: Callable[[Any], Any] | None = None,
    warning_response: Callable[[Any], str | None] | None = None,
    events: Sequence[str] = (),
    event_times: Any = None,
) -> ControlLaw:
    """Register a control law so that ``controller.law = name`` selects it.

    Every argument but ``replace`` becomes the attribute of the same name of the returned
    :class:`ControlLaw`, whose docstring gives each one's contract in full.

    Parameters
    ----------
    name : str
        Name of the law (case-insensitive; letters, digits, ``_``).
    kernel : numba dispatcher
        ``kernel(i, obs, W, theta_i, row) -> float`` [m/s^2], ``numba.njit``-compiled
        (:mod:`v2xsafety.control.laws.base`).
    pack : callable, optional
        ``pack(params, ctx) -> row`` (SI) from the law's own section and the engine
        context; default the section's numeric fields in order (``[0.0]`` without one).
        A one-argument ``pack(scenario)`` (before issue 22) still runs, deprecated.
    params : Params subclass, optional
        The law's own section; its ``section`` attribute names the TOML table, which must
        not be a built-in section or another law's.
    acts_before_informed, uses_trigger : bool
        Runs at every step (sensor-based), and reads ``theta_i`` (the add-on).
    description, reference : str
        One line for ``scenario --describe``, and the law's published source.
    replace : bool
        Replace a law registered under the same name.
    linearization : callable or "numeric", optional
        ``f(params, ctx, controller, W, theta)`` for ``stability``, or ``"numeric"``;
        the four-argument ``f(scenario, n_vehicles, W, theta)`` still runs, deprecated.
    spacing, warning_response : callable, optional
        ``spacing(params[, controller]) -> SpacingPolicy``; ``warning_response(params)``.
    events : sequence of str, optional
        Names of the events the law publishes, in the order ``event_times`` writes them.
    event_times : numba dispatcher, optional
        ``event_times(obs, i, out)`` (needed with ``events``).

    Returns
    -------
    ControlLaw
        The registered law.
    """
    _check_kernel(name, kernel)
    _check_section(name, params)
    events = _check_hooks(name, linearization, events, event_times)
    legacy = _warn_old_interfaces(name, pack, linearization)
    law = ControlLaw(
        name=name,
        kernel=kernel,
        pack=pack or _default_pack,
        params=params,
        acts_before_informed=bool(acts_before_informed),
        uses_trigger=bool(uses_trigger),
        description=description,
        reference=reference,
        builtin_code=-1,
        linearization=linearization,
        spacing=spacing,
        warning_response=warning_response,
        events=events,
        event_times=event_times,
        legacy=legacy,
    )
    return _add(law, replace)


def _check_kernel(name: Any, kernel: Any) -> None:
    """InputError unless ``name`` is a valid law name and ``kernel`` an njit dispatcher."""
    if not isinstance(name, str) or not name.replace("_", "").isalnum():
        raise InputError(f"control law name {name!r} is not allowed: use letters, digits, _")
    if not hasattr(kernel, "py_func"):
        raise InputError(
            f"control law {name!r}: its kernel must be compiled with numba.njit "
            "(a plain Python function cannot run inside the engine's kernel)"
        )


def _check_section(name: str, params: type | None) -> None:
    """InputError unless the law's section is its own (not built in, not another law's)."""
    if params is None:
        return
    sec = getattr(params, "section", "")
    taken = {
        law.params.section for key, law in _LAWS.items()
        if law.params is not None and key != str(name).lower()
    }  # fmt: skip
    if not sec or sec in _BUILTIN_SECTIONS or sec in taken:
        raise InputError(
            f"control law {name!r}: its params class needs a section name of its own, "
            f"not {sec!r}"
        )


def _check_hooks(name: str, linearization: Any, events: Sequence[str], event_times: Any):
    """InputError for a bad ``linearization`` or events without ``event_times``; the
    event names as a tuple of str."""
    if linearization is not None and not callable(linearization) and linearization != "numeric":
        raise InputError(
            f"control law {name!r}: linearization = {linearization!r} is not allowed: "
            "a function or 'numeric'"
        )
    events = tuple(str(e) for e in events)
    if events and not hasattr(event_times, "py_func"):
        raise InputError(
            f"control law {name!r}: events {events} need an event_times(obs, i, out) "
            "compiled with numba.njit"
        )
    return events


#: the names a one-argument ``pack`` of the interface before issue 22 gave its parameter
_LEGACY_PACK_NAMES = ("scenario", "sc")


def _is_legacy_pack(name: str, pack: Any) -> bool:
    """Whether ``pack`` is the old ``pack(scenario)``: one positional parameter named
    ``scenario`` (or ``sc``, as the old examples spelled it).  Any other one-argument
    ``pack`` is an InputError: it would be handed a scenario it does not expect."""
    if pack is None or _positional_arity(pack) != 1:
        return False
    first = next(iter(inspect.signature(pack).parameters))
    if first not in _LEGACY_PACK_NAMES:
        raise InputError(f"control law {name!r}: pack takes (params, ctx)")
    return True


def _warn_old_interfaces(name: str, pack: Any, linearization: Any) -> bool:
    """A DeprecatedInterfaceWarning for each callable in the interface before issue 22;
    whether ``pack`` is the old ``pack(scenario)`` (the law is then *legacy*)."""
    legacy = _is_legacy_pack(name, pack)
    if legacy:
        warnings.warn(
            f"control law {name!r}: pack(scenario) is deprecated (issue 22): give "
            "pack(params, ctx), which receives the law's own section and the engine "
            "context; spacing and warning_response then receive the section (README, "
            "'The house as parts')",
            DeprecatedInterfaceWarning,
            stacklevel=3,
        )
    if callable(linearization) and _positional_arity(linearization) == 4:
        warnings.warn(
            f"control law {name!r}: linearization(scenario, n_vehicles, W, theta) is "
            "deprecated (issue 22): define linearization(params, ctx, controller, W, theta), "
            "which receives the law's own section, the engine context (n_vehicles, "
            "sample_time_s) and [controller] (README, 'The house as parts')",
            DeprecatedInterfaceWarning,
            stacklevel=3,
        )
    return legacy


_NO_RESPONSE = ("none", "ignore", "off")


def _law_of(law: ControlLaw | str) -> ControlLaw:
    return law if isinstance(law, ControlLaw) else get_law(law)


def _is_scenario(obj: Any) -> bool:
    """Whether ``obj`` is a whole scenario (the form before issue 22), not a part or name."""
    return not isinstance(obj, (ControlLaw, str)) and hasattr(obj, "section_params")


def _old_keyword(name: str, law: Any, old: dict, *allowed: str) -> Any:
    """The scenario given by keyword in the form before issue 22 (``scenario=sc``) in place
    of ``law``; TypeError on any other keyword (``allowed``: kept for the old form)."""
    if "scenario" in old and law is None:
        law = old.pop("scenario")
    extra = sorted(set(old) - set(allowed)) if _is_scenario(law) else sorted(old)
    if extra:
        raise TypeError(f"{name}() got unexpected keyword arguments {extra}")
    if law is None:
        raise TypeError(f"{name}() needs the law (a ControlLaw or its registered name)")
    return law


def _warn_scenario_form(name: str, new: str) -> None:
    warnings.warn(
        f"{name}(scenario) is deprecated (issue 22): pass the law and its own section, "
        f"{new} (or, holding a scenario, use v2xsafety.scenario.parts)",
        DeprecatedInterfaceWarning,
        stacklevel=3,
    )


def _no_legacy(law: ControlLaw, what: str) -> None:
    if law.legacy:
        raise InputError(
            f"control law {law.name!r} was registered with pack(scenario) (the interface "
            f"before issue 22): its {what} needs a scenario, use v2xsafety.scenario.parts"
        )


def warning_response_of(law: Any = None, /, params: Any = None, **old: Any) -> str | None:
    """What a received road-side warning does to ``law``, in one line.

    Read through one interface for every law: the law's ``warning_response`` callable
    (:class:`ControlLaw`) or, without one, the ``warning_response`` field of the law's own
    section (``[aeb] warning_response``: its value and the field's description; "none" or
    "ignore": no response); a law with neither that uses the trigger says so generically.

    Parameters
    ----------
    law : ControlLaw or str
        The law, or its registered name.
    params : Params or None
        The law's own section (None when it has none).  The form before issue 22,
        ``warning_response_of(scenario)`` (the scenario's ``controller.law``), still works
        and warns; :func:`v2xsafety.scenario.parts.law_warning_response` is its successor.

    Returns
    -------
    str or None
        The response, or None when the warning does not change the law (then NC, V2I and
        SV2I differ only in when a follower is informed).
    """
    law = _old_keyword("warning_response_of", law, old)
    if _is_scenario(law):
        _warn_scenario_form("warning_response_of", "warning_response_of(law, params)")
        return _response_in(law)
    law = _law_of(law)
    _no_legacy(law, "warning response")
    return _response(law, params, params)


def _response_in(scenario: Any, law: ControlLaw | None = None) -> str | None:
    """:func:`warning_response_of` for ``scenario`` (its law by default), a legacy law's
    callable given the whole scenario."""
    law = get_law(scenario.controller.law) if law is None else law
    own = law.own_params(scenario)
    return _response(law, scenario if law.legacy else own, own)


def _response(law: ControlLaw, arg: Any, sec: Any) -> str | None:
    """The response from the law's callable (given ``arg``) or its section ``sec``."""
    if law.warning_response is not None:
        return law.warning_response(arg)
    if law.params is not None and sec is not None:
        meta = {f.name: f.metadata for f in fields(sec)}.get("warning_response")
        if meta is not None:
            value = sec.warning_response
            if str(value).lower() in _NO_RESPONSE:
                return None
            return f"{law.params.section}.warning_response = {value!r} ({meta.get('doc', '')})"
    if law.uses_trigger:
        return f"law-defined (controller.law = {law.name!r} reads the trigger theta)"
    return None


def spacing_policy_of(law: Any = None, /, params: Any = None, controller: Any = None, **old: Any):
    """The spacing policy of ``law`` from its own section, or None when it has none (aeb).

    Parameters
    ----------
    law : ControlLaw or str
        The law, or its registered name.
    params : Params or None
        The law's own section.
    controller : ControllerParams, optional
        ``[controller]``, for a law whose policy is the engine's (consensus:
        ``spacing(params, controller)``).

    The form before issue 22, ``spacing_policy_of(scenario)``, still works and warns;
    :func:`v2xsafety.scenario.parts.law_spacing_policy` is its successor.
    """
    law = _old_keyword("spacing_policy_of", law, old)
    if _is_scenario(law):
        _warn_scenario_form("spacing_policy_of", "spacing_policy_of(law, params, controller)")
        return get_law(law.controller.law).spacing_policy(law)
    law = _law_of(law)
    if law.spacing is None:
        return None
    _no_legacy(law, "spacing policy")
    if _positional_arity(law.spacing) == 2:  # the law follows the engine's policy
        if controller is None:
            raise InputError(f"control law {law.name!r}: its spacing policy needs [controller]")
        return law.spacing(params, controller)
    return law.spacing(params)


def unregister_law(name: str) -> None:
    """Remove the user law registered as ``name`` (any letter case), and with it its
    section.

    Raises
    ------
    InputError
        ``name`` is a built-in law (replace it instead) or not registered.
    """
    law = get_law(name)  # InputError naming controller.law when unknown
    if law.builtin_code >= 0:
        raise InputError(
            f"controller.law = {name!r} is a built-in control law: it can be replaced "
            "(replace=True), not removed"
        )
    del _LAWS[law.name.lower()]


def get_law(name: str) -> ControlLaw:
    """The law registered as ``name``; InputError naming ``controller.law`` otherwise."""
    law = _LAWS.get(str(name).lower())
    if law is None:
        raise InputError(
            f"controller.law = {name!r} is not allowed: choose one of {', '.join(law_names())}"
        )
    return law


def law_names() -> tuple[str, ...]:
    """Names of the registered laws, built-ins first."""
    return tuple(law.name for law in _LAWS.values())


def law_sections() -> dict[str, type]:
    """Scenario sections owned by registered laws: section name -> Params class
    (``[consensus]``, ``[acc]``, ``[cacc]``, ``[aeb]``, a user's)."""
    return {
        law.params.section: law.params
        for law in _LAWS.values()
        if law.params is not None and law.params.section not in _BUILTIN_SECTIONS
    }


def pack_law_row(law: Any = None, /, params: Any = None, ctx: Any = None, **old: Any) -> np.ndarray:
    """The packed parameter row of ``law`` from its own section and the engine context.

    Parameters
    ----------
    law : ControlLaw or str
        The law (registered or not), or its registered name.
    params : Params or None
        The law's own section (None when it has none).
    ctx : EngineContext
        What the engine hands the law (sample time, vehicles, seed, ...).

    The form before issue 22, ``pack_law_row(scenario, law=None)`` (default the scenario's
    ``controller.law``), still works and warns; :func:`v2xsafety.scenario.parts.law_row`
    is its successor.
    """
    law = _old_keyword("pack_law_row", law, old, "law")
    if _is_scenario(law):
        warnings.warn(
            "pack_law_row(scenario, law) is deprecated (issue 22): pass the law, its own "
            "section and the engine context, pack_law_row(law, params, ctx) (or, holding a "
            "scenario, use v2xsafety.scenario.parts.law_row)",
            DeprecatedInterfaceWarning,
            stacklevel=2,
        )
        scenario, law = law, old.pop("law", params)
        if not isinstance(law, ControlLaw):
            law = get_law(scenario.controller.law if law is None else law)
        return _checked_row(law, law.row(scenario))
    law = _law_of(law)
    return _checked_row(law, law.row_of(params, ctx))


def _checked_row(law: ControlLaw, row: np.ndarray) -> np.ndarray:
    """``row`` when it is a non-empty row of finite numbers; else InputError naming the law."""
    if row.ndim != 1 or row.size < 1 or not np.all(np.isfinite(row)):
        raise InputError(
            f"controller.law = {law.name!r}: its pack() must give a non-empty row of finite "
            f"numbers, got shape {row.shape}"
        )
    return row
