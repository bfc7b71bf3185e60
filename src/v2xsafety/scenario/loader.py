"""Reading, overriding, validating and writing scenario files (TOML).

Validation happens before any computation: an unknown key (with a
did-you-mean suggestion), a wrong type or a value out of its physical range
raises :class:`~v2xsafety.errors.InputError` whose message names the key path
(``section.key``), the value and the allowed range.
"""

from __future__ import annotations

import difflib
import math
import os
import tomllib
import warnings
from dataclasses import fields
from pathlib import Path
from typing import Any

from v2xsafety.control.params import DEPRECATED_KEYS, DeprecatedKeyWarning, deprecated_key_note
from v2xsafety.errors import InputError
from v2xsafety.io import atomic_write_text
from v2xsafety.scenario.schema import Scenario, section_types

__all__ = [
    "canonical_key",
    "load_scenario",
    "scenario_from_dict",
    "parse_override",
    "dump_scenario",
    "write_scenario",
]

_TOP_KEYS = ("name", "description")
MAX_SCENARIO_BYTES = 10 * 2**20  #: [B] larger files are refused before they are parsed


def _suggest(word: str, options: list[str]) -> str:
    close = difflib.get_close_matches(word, options, n=1, cutoff=0.6)
    return f" (did you mean {close[0]!r}?)" if close else ""


def _unknown(kind: str, key: str, options: list[str]) -> InputError:
    return InputError(f"unknown {kind} {key!r}{_suggest(key.split('.')[-1], options)}")


def parse_override(text: str) -> tuple[str, str, Any]:
    """Split ``section.key=value`` into its parts; the value is read as TOML.

    A value that is not valid TOML (``surface=wet``) is taken as a string.
    """
    if "=" not in text:
        raise InputError(f"override {text!r} is malformed: expected section.key=value")
    path, raw = text.split("=", 1)
    path = path.strip()
    parts = path.split(".")
    if len(parts) != 2 or not all(parts):
        raise InputError(f"override {text!r} is malformed: expected section.key=value")
    try:
        value = tomllib.loads(f"v = {raw.strip()}")["v"]
    except ValueError:  # not TOML (TOMLDecodeError), or an integer of > 4300 digits
        value = raw.strip()
    return parts[0], parts[1], value


def canonical_key(path: str) -> str:
    """``section.key`` with a deprecated alias replaced by its key now
    (``controller.delta_cp`` -> ``consensus.delta_cp``); other keys as given."""
    return DEPRECATED_KEYS.get(path, path)


def _deprecated(old: str) -> None:
    """The one-line deprecation note of the alias ``old`` (a DeprecatedKeyWarning,
    printed by the command line as ``warning: ...``)."""
    warnings.warn(deprecated_key_note(old), DeprecatedKeyWarning, stacklevel=4)


def _move_deprecated_keys(data: dict[str, Any]) -> None:
    """Move the deprecated keys of a scenario's tables to their sections now.

    ``[controller] cp = 0.1`` becomes ``[consensus] cp = 0.1`` (with a deprecation note);
    a key given both ways with different values is an InputError naming both.
    """
    for old, new in DEPRECATED_KEYS.items():
        osec, key = old.split(".")
        nsec, nkey = new.split(".")
        table = data.get(osec)
        if not isinstance(table, dict) or key not in table:
            continue
        value = table.pop(key)
        target = data.setdefault(nsec, {})
        if not isinstance(target, dict):
            raise InputError(f"{nsec} has the wrong type: expected a table [{nsec}]")
        if nkey in target and target[nkey] != value:
            raise InputError(
                f"{old} = {value!r} and {new} = {target[nkey]!r} disagree: give it once, "
                f"as {new} ({old} is its deprecated alias)"
            )
        _deprecated(old)
        target[nkey] = value


def _canonical_overrides(overrides: list[str] | tuple[str, ...]) -> list[tuple[str, str, Any]]:
    """The ``--set`` overrides parsed, deprecated keys spelled as they are now.

    ``controller.cp=0.2`` becomes ``consensus.cp=0.2`` (with a deprecation note); the old
    and the new key both given with different values is an InputError.  Overrides are
    applied after the file, so they may change what it gives under either name.
    """
    out: list[tuple[str, str, Any]] = []
    spelled: dict[str, tuple[str, Any]] = {}  # key now -> (as given, value) of the last
    aliases: list[str] = []
    for text in overrides:
        sec, key, value = parse_override(text)
        path = f"{sec}.{key}"
        new = canonical_key(path)
        if new != path:
            aliases.append(path)
        prev = spelled.get(new)
        if prev is not None and prev[0] != path and prev[1] != value:
            old = path if new != path else prev[0]
            raise InputError(
                f"override {prev[0]}={prev[1]!r} and {path}={value!r} disagree: give it "
                f"once, as {new} ({old} is its deprecated alias)"
            )
        spelled[new] = (path, value)
        nsec, nkey = new.split(".")
        out.append((nsec, nkey, value))
    for path in dict.fromkeys(aliases):  # after the checks: an error stays one line
        _deprecated(path)
    return out


def _fill_presets(data: dict[str, Any]) -> None:
    """Give the [vehicle] and [brakes] fields not set the values of ``vehicle.preset``."""
    from v2xsafety.vehicle.params import preset_fields
    from v2xsafety.vehicle.presets import PRESET_SECTIONS

    veh = data.get("vehicle")
    if not isinstance(veh, dict) or "preset" not in veh:
        return  # the default preset, "car", is the fields' defaults
    for sec in PRESET_SECTIONS:
        given = data.get(sec, {})
        if isinstance(given, dict):  # a non-table is reported below
            data[sec] = preset_fields(section_types()[sec], veh["preset"], given)


def _expand_scalar(data: dict[str, Any], cls: type, sec: str, key: str, old: Any) -> None:
    """A list field set to one number by an override: that number for every element.

    As ``sweep --param`` does: ``platoon.initial_gaps_m=12`` sets every gap (one per
    follower of ``platoon.initial_speeds_kph``), another list field gets as many elements as
    it had (in the file, else its default; one when that is empty).  Fields that accept one
    value for all vehicles (the per-vehicle sections) are left as given.
    """
    f = {f.name: f for f in fields(cls) if f.metadata}.get(key)
    if f is None or not isinstance(f.default, tuple):
        return
    if (sec, key) == ("platoon", "initial_gaps_m"):
        speeds = data.get("platoon", {}).get("initial_speeds_kph")
        if not isinstance(speeds, list | tuple):
            speeds = _field_default(cls, "initial_speeds_kph")
        n = max(len(speeds) - 1, 1)
    else:
        n = len(old) if isinstance(old, list | tuple) and old else max(len(f.default), 1)
    data[sec][key] = [data[sec][key]] * n


def _field_default(cls: type, name: str) -> Any:
    """The default of field ``name`` of the section class ``cls``."""
    return {f.name: f.default for f in fields(cls)}[name]


def scenario_from_dict(
    data: dict[str, Any], overrides: list[str] | tuple[str, ...] = (), *, parts: Any = ()
) -> Scenario:
    """Validate a nested dict (as read from TOML) and overrides into a :class:`Scenario`.

    ``vehicle.preset`` fills the [vehicle] and [brakes] fields the data does not give
    (:func:`v2xsafety.vehicle.params.preset_fields`); given values win.

    ``parts``: unregistered parts (ControlLaw, DeliveryModel objects) handed in: their
    names are values ``controller.law`` and ``comm.scheme`` may take, and their sections
    tables the data may have (``Scenario.handed_in``).  Without them such a table is an
    unknown section.
    """
    data = {k: (dict(v) if isinstance(v, dict) else v) for k, v in data.items()}
    _move_deprecated_keys(data)  # [controller] cp -> [consensus] cp (issue 22)
    parts = tuple(parts)
    SECTION_TYPES = section_types()  # noqa: N806 - fixed sections and registered parts'
    for part in parts:  # a handed-in part's section (checked by Scenario)
        cls = getattr(part, "params", None)
        if cls is not None and getattr(cls, "section", "") not in SECTION_TYPES:
            SECTION_TYPES[cls.section] = cls
    scalars: dict[tuple[str, str], Any] = {}  # list fields set to one number: key -> old value
    for sec, key, value in _canonical_overrides(overrides):
        if sec not in SECTION_TYPES:
            raise _unknown("section", sec, list(SECTION_TYPES))
        table = data.setdefault(sec, {})
        if not isinstance(table, dict):
            raise InputError(f"{sec} has the wrong type: expected a table [{sec}]")
        if isinstance(value, int | float) and not isinstance(value, bool):
            scalars.setdefault((sec, key), table.get(key))
        else:
            scalars.pop((sec, key), None)
        table[key] = value
    for (sec, key), old in scalars.items():
        _expand_scalar(data, SECTION_TYPES[sec], sec, key, old)
    _fill_presets(data)
    if isinstance(data.get("tyre"), dict):  # tyre.b/c/d/e all or nothing (docs/assumptions.md)
        from v2xsafety.vehicle.params import fill_tyre_curve

        data["tyre"] = fill_tyre_curve(data["tyre"])
    kwargs: dict[str, Any] = {"handed_in": parts}
    own: dict[str, Any] = {}
    for key, value in data.items():
        if key in _TOP_KEYS:
            if not isinstance(value, str):
                raise InputError(f"{key} = {value!r} has the wrong type: expected a string")
            kwargs[key] = value
            continue
        if key not in SECTION_TYPES:
            raise _unknown("section", key, list(SECTION_TYPES) + list(_TOP_KEYS))
        if not isinstance(value, dict):
            raise InputError(f"{key} has the wrong type: expected a table [{key}]")
        cls = SECTION_TYPES[key]
        names = [f.name for f in fields(cls) if f.metadata]
        for k in value:
            if k not in names:
                raise _unknown("key", f"{key}.{k}", names)
        try:
            section = cls(**value)
        except InputError as exc:
            raise exc.with_prefix(f"{key}.") from None
        if key in Scenario.SECTIONS:
            kwargs[key] = section
        else:
            own[key] = section
    return Scenario(**kwargs, parts=tuple(own.items()))


def _read_bounded(fh, limit: int, block: int = 1 << 16) -> bytes:
    """At most ``limit`` bytes of ``fh``, in blocks (``fh.read(limit)`` would allocate
    ``limit`` bytes up front, 10 MB for every scenario file)."""
    parts, n = [], 0
    while n < limit:
        data = fh.read(min(block, limit - n))
        if not data:
            break
        parts.append(data)
        n += len(data)
    return b"".join(parts)


def load_scenario(
    path: str | Path | None, overrides: list[str] | tuple[str, ...] = (), *, parts: Any = ()
) -> Scenario:
    """Read a scenario file (or the defaults when ``path`` is None) and apply ``--set`` overrides.

    Parameters
    ----------
    path : str or Path or None
        TOML scenario file.
    overrides : sequence of str
        ``section.key=value`` strings, applied after the file.
    parts : sequence of ControlLaw or DeliveryModel, optional
        Unregistered parts handed in: the file may name them (``controller.law``,
        ``comm.scheme``) and hold their sections (:func:`scenario_from_dict`), as a
        file written from a run with such a part does.

    A relative ``comm.trace_file`` in the file is resolved against the file's directory,
    one given by an override (or with no file) against the current directory; the resolved
    scenario stores the absolute path.  Under ``comm.scheme = "TRACE"`` the trace is read
    and validated here.

    Raises
    ------
    InputError
        The file is missing, unreadable or malformed, or a value is invalid.
    """
    data: dict[str, Any] = {}
    if path is not None:
        p = Path(path)
        try:
            with p.open("rb") as fh:  # bounded: a device or a huge file is refused, not read
                raw = _read_bounded(fh, MAX_SCENARIO_BYTES + 1)
            if len(raw) > MAX_SCENARIO_BYTES:
                raise InputError(
                    f"scenario file {str(p)!r} is larger than {MAX_SCENARIO_BYTES} bytes: "
                    "not a scenario file"
                )
        except FileNotFoundError:
            raise InputError(f"scenario file {str(p)!r} does not exist") from None
        except IsADirectoryError:
            raise InputError(f"scenario file {str(p)!r} is a directory") from None
        except OSError as exc:
            raise InputError(f"scenario file {str(p)!r} cannot be read: {exc.strerror}") from None
        try:
            data = tomllib.loads(raw.decode("utf-8"))
        except UnicodeDecodeError:
            raise InputError(f"scenario file {str(p)!r} is not UTF-8 text") from None
        except tomllib.TOMLDecodeError as exc:
            raise InputError(f"scenario file {str(p)!r} is not valid TOML: {exc}") from None
        except ValueError as exc:  # e.g. an integer of more than 4300 digits
            raise InputError(f"scenario file {str(p)!r} cannot be read: {exc}") from None
        except RecursionError:
            raise InputError(
                f"scenario file {str(p)!r} is nested too deeply: a scenario has one level of "
                "tables"
            ) from None
        _resolve_paths(data, p.parent)
    return _checked_trace(scenario_from_dict(data, overrides, parts=parts))


def _checked_trace(sc: Scenario) -> Scenario:
    """``comm.trace_file`` and ``lead.table_file`` absolute (an override's relative path:
    from the current directory) and, where the scenario uses them (``comm.scheme =
    "TRACE"``, a lead table), read and validated now, before any work."""
    tf = sc.comm.trace_file
    if tf and not os.path.isabs(tf):
        sc = sc.replace(comm=sc.comm.replace(trace_file=os.path.abspath(tf)))
    lf = sc.lead.table_file
    if lf and not os.path.isabs(lf):
        sc = sc.replace(lead=sc.lead.replace(table_file=os.path.abspath(lf)))
    if sc.comm.scheme == "TRACE":
        from v2xsafety.comm.models.trace import load_trace

        load_trace(sc.comm.trace_file, sc.comm.trace_column, sc.comm.trace_unit)
    if sc.lead.behaviour in ("accel_table", "speed_table"):
        from v2xsafety.scenario.lead import lead_program

        lead_program(sc)  # reads and checks the table (bounded in size)
    return sc


#: (section, key) of every field that names a file: relative paths in a scenario file
#: are relative to that file (those given with --set, to the working directory)
PATH_FIELDS = (("lead", "table_file"), ("comm", "trace_file"), ("tyre", "tir_file"))


def _resolve_paths(data: dict[str, Any], base: Path) -> None:
    for sec, key in PATH_FIELDS:
        table = data.get(sec)
        if isinstance(table, dict) and isinstance(table.get(key), str) and table[key]:
            path = Path(table[key])
            if not path.is_absolute():
                table[key] = str((base / path).resolve())


def _toml_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"').replace("\n", "\\n") + '"'
    if isinstance(v, list | tuple):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    raise TypeError(f"cannot write {type(v).__name__} to TOML")


def dump_scenario(scenario: Scenario) -> str:
    """The resolved scenario as TOML text; loading it back gives an equal scenario.

    A scenario with unregistered parts handed in (``Scenario.handed_in``) says so in a
    comment: the file loads back with the same parts handed in,
    ``load_scenario(path, parts=[...])``.
    """
    d = scenario.to_dict()
    lines = ["# Resolved v2xsafety scenario: every value used, defaults included."]
    for part in scenario.handed_in:
        kind = "control law" if hasattr(part, "kernel") else "delivery model"
        lines.append(
            f"# {kind} {part.name!r} was handed in, not registered: load this file with "
            "load_scenario(path, parts=[...]) holding it"
        )
    lines.append("")
    for k in _TOP_KEYS:
        lines.append(f"{k} = {_toml_value(d[k])}")
    for sec in scenario.section_names:
        lines += ["", f"[{sec}]"]
        lines += [f"{k} = {_toml_value(v)}" for k, v in d[sec].items()]
    return "\n".join(lines) + "\n"


def write_scenario(scenario: Scenario, path: str | Path) -> Path:
    """Write the resolved scenario atomically to ``path``."""
    return atomic_write_text(path, dump_scenario(scenario))
