"""The test catalogue: the protocols' cells, read from ``v2xsafety/data/catalogue/*.toml``.

One file per protocol, every block of cells naming its source.  A cell's speeds are in
km/h and its distances bumper to bumper in metres; a CCRs/CCRm cell starts at the
protocol's ``start_ttc_s`` (4 s), a CCRb cell at its headway.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

from v2xsafety.constants import KPH
from v2xsafety.errors import InputError

__all__ = [
    "PROTOCOLS",
    "TESTS",
    "KINDS",
    "FUNCTIONS",
    "TestCell",
    "load_catalogue",
    "catalogue_cells",
    "r152_limit",
    "check_catalogue",
]

PROTOCOLS = ("euroncap2023", "euroncap2026", "r152")
TESTS = ("CCRs", "CCRm", "CCRb")
KINDS = ("stationary", "moving", "braking")
FUNCTIONS = ("AEB", "FCW")


@dataclass(frozen=True)
class TestCell:
    """One cell of a test matrix (speeds [km/h], distances bumper to bumper [m])."""

    __test__ = False  # not a pytest test class
    protocol: str
    test: str
    kind: str  #: stationary, moving or braking
    vut_speed_kph: float
    target_speed_kph: float
    headway_m: float  #: initial bumper-to-bumper gap [m]
    target_decel_mps2: float  #: 0 unless braking
    r152_limit_kph: float | None = None  #: largest allowed relative impact speed, if any
    function: str = "AEB"  #: the protocol's role of the cell: AEB or FCW
    test_range: str | None = None  #: 2026: standard or extended
    load: str | None = None  #: R152: laden or unladen
    added_mass_kg: float = 0.0  #: added to the VUT's vehicle.mass_kg (R152 laden)
    graded_speed: str = "relative"  #: the impact speed the protocol grades: vut or relative
    robot_reaction_s: float = 1.2  #: FCW cells: the brake robot's reaction [s]
    robot_decel_mps2: float = 4.0  #: FCW cells: the brake robot's deceleration [m/s^2]
    fcw_hmi_ttc_s: float | None = None  #: 2023: the FCW (HMI) point's TTC [s]
    warning_lead_s: float | None = None  #: R152: least FCW-to-braking lead [s]
    source: str = ""  #: the catalogue block's source


def _catalogue_path(protocol: str) -> Path:
    return Path(str(resources.files("v2xsafety") / "data" / "catalogue" / f"{protocol}.toml"))


def load_catalogue(protocol: str, path: str | Path | None = None) -> dict[str, Any]:
    """The catalogue of ``protocol`` as a dict (the package's file, or ``path``).

    Raises
    ------
    InputError
        Unknown protocol, or a file that does not exist or is not TOML.
    """
    if path is None:
        if protocol not in PROTOCOLS:
            raise InputError(
                f"--protocol = {protocol!r} is not allowed: choose one of {', '.join(PROTOCOLS)}"
            )
        path = _catalogue_path(protocol)
    p = Path(path)
    try:
        data = tomllib.loads(p.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise InputError(f"catalogue {str(p)!r} does not exist") from None
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as exc:
        raise InputError(f"catalogue {str(p)!r} cannot be read: {exc}") from None
    if "tests" not in data or not isinstance(data["tests"], dict):
        raise InputError(f"catalogue {str(p)!r} has no [tests.*] tables")
    return data


def _floats(t: dict, key: str, where: str) -> list[float]:
    v = t.get(key, [])
    if not isinstance(v, list) or not all(_is_num(x) for x in v):
        raise InputError(f"{where} {key} = {v!r} is not allowed: a list of numbers")
    return [float(x) for x in v]


def _is_num(x: Any) -> bool:
    """A TOML number (not a bool, not NaN or infinite)."""
    return isinstance(x, int | float) and not isinstance(x, bool) and math.isfinite(x)


#: the scalar fields a catalogue may hold: (low, high, low open, unit) of a number; a
#: tuple of strings: the allowed words; str: any text.  "vut" in a target speed: the VUT's
_NUM_PROTOCOL = {
    "start_ttc_s": (0.0, 30.0, True, "s"),
    "fcw_hmi_ttc_s": (0.0, 10.0, False, "s"),
    "warning_lead_s": (0.0, 10.0, False, "s"),
}
_NUM_ROBOT = {"reaction_s": (0.0, 10.0, False, "s"), "decel_mps2": (0.0, 15.0, True, "m/s^2")}
_NUM_LOAD = {"added_mass_kg": (0.0, 1.0e5, False, "kg")}
_NUM_TEST = {
    "target_speed_kph": (0.0, 400.0, False, "km/h"),
    "max_impact_relative_up_to_kph": (0.0, 400.0, False, "km/h"),
    "decel_rise_s": (0.0, 10.0, True, "s"),
    "profile_end_kph": (0.0, 400.0, False, "km/h"),
}
_TEXT = ("name", "title", "source", "impact_location_term", "description")
#: round_to: the R152 table's rule (r152_limit), the only one implemented
_WORDS = {
    "graded_speed": ("vut", "relative"),
    "range": ("standard", "extended"),
    "round_to": ("next higher",),
}
_LISTS = {
    "vut_speeds_kph": (0.0, 400.0, True, "km/h"),
    "target_speeds_kph": (0.0, 400.0, False, "km/h"),
    "headways_m": (0.0, 1.0e4, False, "m"),
    "time_headways_s": (0.0, 100.0, False, "s"),
    "target_decels_mps2": (0.0, 15.0, True, "m/s^2"),
}


#: the fields each kind of table may hold (a typo would otherwise be ignored silently)
_BLOCK_KEYS = frozenset(
    {"function", "load", "range", "source", "target_speed_kph", *_LISTS}
)  # fmt: skip
_KEYS = {
    "protocol": frozenset({"name", "title", "source", "start_ttc_s", "impact_location_term",
                           "fcw_hmi_ttc_s", "warning_lead_s", "fcw_robot", "load"}),
    "fcw_robot": frozenset({"reaction_s", "decel_mps2", "source"}),
    "load": frozenset({"added_mass_kg", "source"}),
    # a test table holds a block's fields too (the flat layout: one block, no cells)
    "test": frozenset({"description", "target", "target_speed_kph", "graded_speed", "cells",
                       "max_impact_kph", "max_impact_relative_up_to_kph", "round_to",
                       "decel_rise_s", "profile_end_kph"}) | _BLOCK_KEYS,
    "block": _BLOCK_KEYS,
}  # fmt: skip


def _check_keys(t: dict, where: str, kind: str) -> None:
    unknown = sorted(set(t) - _KEYS[kind])
    if unknown:
        raise InputError(f"{where} {unknown[0]} is not a catalogue field: allowed "
                         f"{', '.join(sorted(_KEYS[kind]))}")  # fmt: skip


def _interval(lo: float, hi: float, lo_open: bool, unit: str) -> str:
    return f"{'(' if lo_open else '['}{lo:g}, {hi:g}] {unit}"


def _check_number(v: Any, where: str, key: str, spec: tuple) -> None:
    lo, hi, lo_open, unit = spec
    if not _is_num(v) or v < lo or v > hi or (lo_open and v <= lo):
        raise InputError(f"{where} {key} = {v!r} is not allowed: a number in "
                         f"{_interval(lo, hi, lo_open, unit)}")  # fmt: skip


def _check_table(t: Any, where: str, numbers: dict, kind: str, vut_word: bool = False) -> None:
    """The fields of one catalogue table (``where``: its header as written, ``kind`` its
    entry of :data:`_KEYS`): known names, and scalars of the right type and range."""
    if not isinstance(t, dict):
        raise InputError(f"{where} is not allowed: it must be a table, got {t!r}")
    _check_keys(t, where, kind)
    for key, v in t.items():
        if key in numbers and not (vut_word and key == "target_speed_kph" and v == "vut"):
            _check_number(v, where, key, numbers[key])
        elif key in _TEXT and not isinstance(v, str):
            raise InputError(f"{where} {key} = {v!r} is not allowed: a string")
        elif key in _WORDS and v not in _WORDS[key]:
            raise InputError(f"{where} {key} = {v!r} is not allowed: choose "
                             f"{' or '.join(_WORDS[key])}")  # fmt: skip
        elif key in _LISTS:
            for x in _floats(t, key, where):
                _check_number(x, where, key, _LISTS[key])


def _check_r152_table(table: Any, where: str) -> None:
    """``[tests.<T>.max_impact_kph]``: relative speed [km/h] -> [laden, unladen] limits."""
    where = f"{where[:-1]}.max_impact_kph]"
    if not isinstance(table, dict):
        raise InputError(f"{where} is not allowed: a table of speed = [laden, unladen]")
    for k, v in table.items():
        try:
            ok = math.isfinite(float(k)) and float(k) > 0.0
        except ValueError:
            ok = False
        if (
            not ok
            or not isinstance(v, list)
            or len(v) != 2
            or not all(_is_num(x) and 0.0 <= x <= 400.0 for x in v)
        ):
            raise InputError(f"{where} {k!r} = {v!r} is not allowed: a speed [km/h] > 0 "
                             "= [laden, unladen] limits in [0, 400] km/h")  # fmt: skip


def check_catalogue(data: dict[str, Any]) -> None:
    """Check the type and range of every scalar field of a catalogue before any run.

    Raises
    ------
    InputError
        A field of the wrong type or out of range, named as written in the file (e.g.
        ``[protocol.fcw_robot] reaction_s``) with its allowed range.
    """
    proto = data.get("protocol", {})
    _check_table(proto, "[protocol]", _NUM_PROTOCOL, "protocol")
    if "fcw_robot" in proto:
        _check_table(proto["fcw_robot"], "[protocol.fcw_robot]", _NUM_ROBOT, "fcw_robot")
    loads = proto.get("load", {})
    if not isinstance(loads, dict):
        raise InputError("[protocol.load] is not allowed: it must hold [protocol.load.<name>]")
    for name, ld in loads.items():
        _check_table(ld, f"[protocol.load.{name}]", _NUM_LOAD, "load")
    for tname, t in data["tests"].items():
        where = f"[tests.{tname}]"
        _check_table(t, where, _NUM_TEST, "test", vut_word=True)
        if "max_impact_kph" in t:
            _check_r152_table(t["max_impact_kph"], where)
        blocks = t.get("cells", [])
        if not isinstance(blocks, list):
            raise InputError(f"{where} cells is not allowed: [[tests.{tname}.cells]] blocks")
        for bi, blk in enumerate(blocks):
            bw = f"[[tests.{tname}.cells]] #{bi + 1}"
            _check_table(blk, bw, _NUM_TEST, "block", vut_word=True)


def r152_limit(table: dict, speed_kph: float, load: str) -> float | None:
    """Largest allowed impact speed [km/h] of the R152 table at a relative speed.

    The table's rounding rule: a speed not in the table takes the value of the next
    higher speed that is; above the last row, None (no value is invented).
    """
    rows = sorted((float(k), v) for k, v in table.items())
    for s, entry in rows:
        if s >= speed_kph - 1e-9:
            return float(entry[0 if load == "laden" else 1])
    return None


def _limit(t: dict, v_vut: float, v_tgt: float, load: str) -> float | None:
    table = t.get("max_impact_kph")
    if isinstance(table, dict):
        return r152_limit(table, v_vut - v_tgt, load)
    up_to = t.get("max_impact_relative_up_to_kph")
    if up_to is not None and v_vut - v_tgt <= float(up_to):
        return 0.0
    return None


def _canonical_test(test: str | None, tests: dict, name: str) -> str | None:
    """``--test`` in the catalogue's spelling (None: all tests)."""
    if test is None:
        return None
    canon = {k.lower(): k for k in TESTS}
    if test.lower() not in canon:
        raise InputError(f"--test = {test!r} is not allowed: choose one of {', '.join(TESTS)}")
    test = canon[test.lower()]
    if test not in tests:
        raise InputError(
            f"--test = {test!r} is not in protocol {name!r}: it has {', '.join(tests)}"
        )
    return test


def _protocol_common(proto: dict) -> dict[str, Any]:
    """The fields every cell of the protocol shares (the brake robot, the FCW checks)."""
    robot = proto.get("fcw_robot", {})
    return {
        "robot_reaction_s": float(robot.get("reaction_s", 1.2)),
        "robot_decel_mps2": float(robot.get("decel_mps2", 4.0)),
        "fcw_hmi_ttc_s": proto.get("fcw_hmi_ttc_s"),
        "warning_lead_s": proto.get("warning_lead_s"),
    }


def _block_fields(proto: dict, common: dict, blk: dict, bw: str, graded: str) -> dict[str, Any]:
    """The fields of one block's cells besides their speeds and distances."""
    function = str(blk.get("function", "AEB"))
    if function not in FUNCTIONS:
        raise InputError(f"{bw}.function = {function!r} is not allowed: AEB or FCW")
    loads = proto.get("load", {})
    load = blk.get("load")
    added = 0.0
    if load is not None:
        if load not in loads:
            raise InputError(
                f"{bw}.load = {load!r} is not allowed: choose one of "
                f"{', '.join(loads) or '(none: add [protocol.load.<name>])'}"
            )
        added = float(loads[load].get("added_mass_kg", 0.0))
    return dict(common, function=function, test_range=blk.get("range"), load=load,
                added_mass_kg=added, graded_speed=graded,
                source=str(blk.get("source", proto.get("source", ""))))  # fmt: skip


def _target_speeds(t: dict, blk: dict, vuts: list[float], bw: str) -> list[float]:
    """The target's speed of each VUT speed of a block [km/h]."""
    if "target_speeds_kph" in blk:
        tgts = _floats(blk, "target_speeds_kph", bw)
        if len(tgts) != len(vuts):
            raise InputError(
                f"{bw}.target_speeds_kph has {len(tgts)} entries: exactly {len(vuts)} "
                "needed (one per vut_speeds_kph)"
            )
        return tgts
    if t.get("target_speed_kph", blk.get("target_speed_kph")) == "vut":
        return list(vuts)
    return [float(blk.get("target_speed_kph", t.get("target_speed_kph", 0.0)))] * len(vuts)


def _block_cells(
    name: str, tname: str, t: dict, blk: dict, bw: str, fields: dict, start_ttc: float
) -> list[TestCell]:
    """The cells of one catalogue block, in its order (speeds, then headways, decelerations)."""
    kind = t["target"]
    vuts = _floats(blk, "vut_speeds_kph", bw)
    cells: list[TestCell] = []
    for v, vt in zip(vuts, _target_speeds(t, blk, vuts, bw), strict=True):
        if kind == "braking":
            heads = _floats(blk, "headways_m", bw) + [
                th * v * KPH for th in _floats(blk, "time_headways_s", bw)
            ]
            decels = _floats(blk, "target_decels_mps2", bw)
            if not heads or not decels:
                raise InputError(f"{bw} needs headways and target_decels_mps2")
            for h in heads:
                for a in decels:
                    cells.append(TestCell(name, tname, kind, v, vt, h, a, None, **fields))
            continue
        closing = (v - vt) * KPH
        if closing <= 0:
            raise InputError(f"{bw}: VUT {v:g} km/h does not close on the target {vt:g}")
        lim = _limit(t, v, vt, fields["load"] or "unladen") if name == "r152" else None
        cells.append(TestCell(name, tname, kind, v, vt, start_ttc * closing, 0.0, lim, **fields))
    return cells


def catalogue_cells(
    protocol: str, test: str | None = None, path: str | Path | None = None
) -> list[TestCell]:
    """The cells of one protocol (all its tests, or ``test``), in catalogue order.

    Raises
    ------
    InputError
        Unknown protocol or test, a test the protocol lacks (names ``--test``), or a
        malformed block (names the block and the field).
    """
    data = load_catalogue(protocol, path)
    check_catalogue(data)
    proto = data.get("protocol", {})
    name = str(proto.get("name", protocol))
    tests = data["tests"]
    test = _canonical_test(test, tests, name)
    start_ttc = float(proto.get("start_ttc_s", 4.0))
    common = _protocol_common(proto)
    cells: list[TestCell] = []
    for tname, t in tests.items():
        if test is not None and tname != test:
            continue
        where = f"[tests.{tname}]"
        kind = t.get("target")
        if kind not in KINDS:
            raise InputError(f"{where}.target = {kind!r} is not allowed: choose {', '.join(KINDS)}")
        graded = str(t.get("graded_speed", "relative"))
        for bi, blk in enumerate(t.get("cells", [t])):  # one block: the old flat layout
            bw = f"{where}.cells[{bi}]" if "cells" in t else where
            fields = _block_fields(proto, common, blk, bw, graded)
            cells += _block_cells(name, tname, t, blk, bw, fields, start_ttc)
    return cells
