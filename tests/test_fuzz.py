"""Fuzz suite (issue 16): bad input is refused with one line naming it, good input gives
finite, physical answers.

(a) Bad scenario values, generated from the scenario schema itself (the fields, units and
    ranges ``v2xsafety scenario --describe`` lists), for every field: out of range below
    and above, NaN and infinities, wrong types, empty lists, per-vehicle lists of the
    wrong length, unknown choices.  ``scenario FILE --set section.key=value`` validates
    every field (the delivery trace and the lead's table are read there too), so each bad
    value must end in exit status 2 with exactly one ``error:`` line naming
    ``section.key``.  A field added to the schema later gets its generators from its
    declaration; a field whose type has no generator fails
    :func:`test_every_described_field_has_a_generator`.
(b) Bad values for the numeric options of every command: exit status 2, one line.
(c) Valid random scenarios (speeds, gaps, gains, decelerations, surfaces, dt, horizon, a
    few vehicles) simulate to finite, physical metrics, or are refused as unstable naming
    the gain fields.

Everything runs in-process through :func:`v2xsafety.cli.main` (one numba compilation,
shared by every example).
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import math
import warnings
from dataclasses import fields

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from tests.helpers import examples
from v2xsafety.cli import build_parser, main
from v2xsafety.params import choices_of
from v2xsafety.scenario import section_types

CASE1 = "scenarios/case1.toml"
TRACE_CSV = "tests/data/trace_small.csv"
LEAD_CSV = "tests/data/lead_accel_small.csv"
N_CASE1 = 2  # vehicles of case1
FUZZ = settings(max_examples=25, deadline=None, suppress_health_check=list(HealthCheck))


@pytest.fixture(autouse=True)
def _memory_pinned(monkeypatch):
    """The cost checks see a fixed 8 GB, not MemAvailable: other jobs on a shared machine
    move that, and with it whether a valid value is run or refused (issue 24)."""
    from v2xsafety import cost

    monkeypatch.setenv(cost.MEMORY_ENV, str(8 * 10**9))


@pytest.fixture(autouse=True)
def _warn_once_registry_restored():
    """simulate_platoon warns once per process and situation: what these runs warned about
    must not silence another test's warning."""
    from v2xsafety.experiments import platoon

    before = set(platoon._WARNED)
    yield
    platoon._WARNED.clear()
    platoon._WARNED.update(before)



# ---------------------------------------------------------------------------- helpers
def cli(*argv: str) -> tuple[int, str, str]:
    """``v2xsafety ARGV`` in-process: (exit status, stdout, stderr)."""
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        with warnings.catch_warnings():
            warnings.simplefilter("default")
            try:
                rc = main(list(argv))
            except SystemExit as exc:  # argparse's --help/--version paths
                rc = exc.code if isinstance(exc.code, int) else 2
    return rc, out.getvalue(), err.getvalue()


def assert_one_line_error(rc: int, err: str, *needles: str) -> None:
    """Exit status 2, exactly one stderr line, starting ``error:``, naming every needle."""
    lines = err.strip().splitlines()
    assert rc == 2, (rc, err)
    assert len(lines) == 1, err
    assert lines[0].startswith("error: "), err
    assert "Traceback" not in err
    for n in needles:
        assert n in lines[0], (n, lines[0])


def toml(v) -> str:
    """A Python value as a TOML literal (the ``--set`` value syntax)."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        return ("inf" if v > 0 else "-inf") if math.isinf(v) else repr(v)
    if isinstance(v, int):
        return str(v)
    if isinstance(v, str):
        return json.dumps(v)  # JSON string escapes are TOML basic-string escapes
    if isinstance(v, list | tuple):
        return "[" + ", ".join(toml(x) for x in v) + "]"
    raise TypeError(type(v))


# ------------------------------------------------------------- the schema's fields
def _annotation(f) -> str:
    tp = f.type if isinstance(f.type, str) else getattr(f.type, "__name__", repr(f.type))
    return tp.replace(" ", "")


def schema_fields() -> dict[str, tuple[type, object]]:
    """``section.key`` -> (section class, dataclass field), from the same source as
    ``scenario --describe`` (:func:`v2xsafety.scenario.section_types`, fields with metadata)."""
    return {
        f"{sec}.{f.name}": (cls, f)
        for sec, cls in section_types().items()
        for f in fields(cls)
        if f.metadata
    }


def _bounds(meta) -> tuple[float, bool, float, bool]:
    """(lo, lo_closed, hi, hi_closed); infinite where unbounded."""
    lo, lo_c = (meta["gt"], False) if meta["gt"] is not None else (meta["ge"], True)
    hi, hi_c = (meta["lt"], False) if meta["lt"] is not None else (meta["le"], True)
    return (-math.inf if lo is None else lo, lo_c, math.inf if hi is None else hi, hi_c)


def _out_of_range(meta, integer: bool) -> list[st.SearchStrategy]:
    """Numbers outside the field's range, below and above (nothing where unbounded)."""
    lo, lo_c, hi, hi_c = _bounds(meta)
    out = []
    if integer:
        if lo > -math.inf:
            first_bad = math.ceil(lo) - 1 if lo_c else math.floor(lo)
            out.append(st.integers(max_value=first_bad, min_value=first_bad - 2**70))
        if hi < math.inf:
            first_bad = math.floor(hi) + 1 if hi_c else math.ceil(hi)
            out.append(st.integers(min_value=first_bad, max_value=first_bad + 2**70))
        return out
    if lo > -math.inf:
        out.append(st.floats(max_value=lo, exclude_max=lo_c, allow_nan=False, allow_infinity=False))
    if hi < math.inf:
        out.append(st.floats(min_value=hi, exclude_min=hi_c, allow_nan=False, allow_infinity=False))
    return out


def _in_range(meta, integer: bool) -> st.SearchStrategy:
    lo, lo_c, hi, hi_c = _bounds(meta)
    if integer:
        return st.integers(
            min_value=int(lo if lo_c else math.floor(lo) + 1),
            max_value=int(min(hi if hi_c else math.ceil(hi) - 1, 2**63 - 1)),
        )
    return st.floats(
        min_value=lo, max_value=min(hi, 1e300), exclude_min=not lo_c,
        exclude_max=not hi_c and hi < 1e300, allow_nan=False,
    )  # fmt: skip


HUGE_INT = "1" + "0" * 400  # beyond any float: no OverflowError, an input error
NON_FINITE = st.sampled_from([math.nan, math.inf, -math.inf])
TEXT = st.text(st.characters(codec="utf-8", exclude_categories=("Cs", "Cc")), max_size=12)


def _choice_violations(meta) -> st.SearchStrategy:
    allowed = {c.lower() for c in choices_of(dict(meta))}
    return TEXT.filter(lambda s: s.lower() not in allowed)


def bad_values(cls: type, f) -> st.SearchStrategy | None:
    """Values the field must refuse, as ``--set`` literals; None when its type is unknown
    here (then :func:`test_every_described_field_has_a_generator` fails)."""
    meta = f.metadata
    tp = _annotation(f)
    per_vehicle = cls.per_vehicle
    scalar_tp = tp[6:].split(",")[0] if tp.startswith("tuple[") else tp
    if scalar_tp in ("float", "int"):
        integer = scalar_tp == "int"
        bad = _out_of_range(meta, integer) + [NON_FINITE]
        if integer:
            bad.append(st.floats(allow_nan=False, allow_infinity=False).filter(
                lambda x: not x.is_integer()))  # fmt: skip
        wrong = st.sampled_from(['"1"', "true", '"nan"', '"inf"', "{ a = 1 }", HUGE_INT,
                                 "-" + HUGE_INT, "1" + "0" * 5000])  # fmt: skip
        scalars = st.one_of(*bad).map(toml)
        ok = _in_range(meta, integer)
        if tp.startswith("tuple["):  # a list field: every element validated
            lists = st.tuples(st.lists(ok, max_size=2), st.one_of(*bad), st.lists(ok, max_size=2))
            return st.one_of(
                lists.map(lambda t: toml([*t[0], t[1], *t[2]])),
                scalars,  # a number where a list is needed: wrong type
                wrong,
            )
        if per_vehicle:  # the list rule: one value, or one per vehicle
            # the default repeated: no cross-field check of the section trips first
            wrong_len = st.integers(N_CASE1 + 1, N_CASE1 + 3).map(lambda k: toml([f.default] * k))
            one_bad = st.tuples(ok, st.one_of(*bad)).map(lambda t: toml(list(t)))
            return st.one_of(scalars, wrong, wrong_len, one_bad, st.just("[]"))
        return st.one_of(scalars, wrong, st.just("[]"), ok.map(lambda x: toml([x])))
    # a per-vehicle list of the wrong length: the default repeated
    wrong_len = st.integers(N_CASE1 + 1, N_CASE1 + 3).map(lambda k: toml([f.default] * k))
    if tp == "bool":
        bad = st.one_of(
            st.sampled_from(["1", "0", '"true"', '"yes"', "nan", "[]", "{ a = 1 }"]),
            st.floats().map(toml),
        )
        return st.one_of(bad, wrong_len) if per_vehicle else bad
    if tp == "str":
        wrong = st.one_of(
            st.integers().map(toml), st.floats().map(toml),
            st.sampled_from(["true", "[]", '["a"]', "{ a = 1 }"]),
        )  # fmt: skip
        if meta["choices"]:
            wrong = st.one_of(wrong, _choice_violations(meta).map(toml))
        if per_vehicle and f.default:
            wrong = st.one_of(wrong, wrong_len)
        return wrong
    return None


FIELDS = schema_fields()


def _described() -> list[str]:
    rc, out, err = cli("scenario", "--describe", "--json")
    assert rc == 0, err
    return list(json.loads(out))


# ------------------------------------------------------------ (a) scenario values
def test_every_described_field_has_a_generator():
    """Every field ``scenario --describe`` lists has bad-value generators (a new field's
    type without one fails here), and the generators cover no field it does not list."""
    described = _described()
    assert described, "scenario --describe lists no field"
    missing = [k for k in described if k not in FIELDS or bad_values(*FIELDS[k]) is None]
    assert not missing, f"no bad-value generator for {missing}"
    assert set(FIELDS) == set(described)


@pytest.mark.parametrize("key", sorted(FIELDS))
@settings(max_examples=examples(12, 4), deadline=None, suppress_health_check=list(HealthCheck))
@given(data=st.data())
def test_bad_scenario_value_is_one_line_naming_the_field(key, data):
    value = data.draw(bad_values(*FIELDS[key]), label=key)
    rc, _, err = cli("scenario", CASE1, "--set", f"{key}={value}")
    assert_one_line_error(rc, err, key)


#: fields whose bad values show only with another setting that makes them used
CONTEXT_CASES = [
    ("lead.table_file", ["lead.behaviour=accel_table", "lead.table_file=missing.csv"]),
    ("lead.table_file", ["lead.behaviour=speed_table", "lead.table_file=tests"]),
    ("lead.value_column", ["lead.behaviour=accel_table", f"lead.table_file={LEAD_CSV}",
                           "lead.value_column=nope"]),  # fmt: skip
    ("lead.time_column", ["lead.behaviour=accel_table", f"lead.table_file={LEAD_CSV}",
                          "lead.time_column=nope"]),  # fmt: skip
    ("comm.trace_file", ["comm.scheme=TRACE", "comm.trace_file=missing.csv"]),
    ("comm.trace_column", ["comm.scheme=TRACE", "comm.trace_file=tests/data/trace_small.csv",
                           "comm.trace_column=nope"]),  # fmt: skip
    ("tyre.tir_file", ["tyre.tir_file=missing.tir"]),
    ("lead.phase_durations_s", ["lead.behaviour=phases", "lead.phase_durations_s=[]"]),
    ("lead.phase_accels_mps2", ["lead.behaviour=phases", "lead.phase_durations_s=[1, 2]",
                                "lead.phase_accels_mps2=[-3]"]),  # fmt: skip
    ("danger.time_s", ["danger.time_s=1e17"]),  # a time that overflows the step counter
    ("danger.time_s", ["danger.time_s=12.0"]),  # at the horizon (case1: 12 s)
    ("danger.time_s", ["sim.horizon_s=5", "danger.time_s=7"]),  # after it
    ("platoon.initial_gaps_m", ["platoon.initial_gaps_m=[1.0]"]),  # overlapping at t = 0
    ("platoon.initial_gaps_m", ["platoon.initial_gap_reference=bumper",
                                "platoon.initial_gaps_m=[0.0]"]),  # fmt: skip
    ("platoon.initial_speeds_kph", ["platoon.initial_speeds_kph=[80, 90, 100]"]),
    ("sim.dt_s", ["sim.dt_s=0.1"]),  # coarser than the actuators
    ("controller.sample_time_s", ["controller.sample_time_s=0.0015"]),  # not a multiple of dt
    ("vehicle.preset", ["vehicle.preset=0"]),
]


@pytest.mark.parametrize(("key", "sets"), CONTEXT_CASES, ids=[c[0] for c in CONTEXT_CASES])
def test_bad_value_in_context_is_one_line_naming_the_field(key, sets):
    argv = [a for s in sets for a in ("--set", s)]
    rc, _, err = cli("scenario", CASE1, *argv)
    assert_one_line_error(rc, err, key)


# ------------------------------------------------------------ (b) command options
def _command_actions():
    """(command, takes a scenario file, action) of every option of every command."""
    parser = build_parser()
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    for name, sp in sub.choices.items():
        positional = any(
            a.dest == "scenario" and not a.option_strings and a.nargs is None
            for a in sp._actions
        )
        for a in sp._actions:
            yield name, positional, a


def _numeric_options() -> list[tuple[str, str, object, bool]]:
    """(command, option, argparse type, takes a scenario file) of every numeric option."""
    out = []
    for name, positional, a in _command_actions():
        if not a.option_strings or a.type is None or a.choices:
            continue
        for probe in ("1", "2", "10", "0.5"):
            try:
                v = a.type(probe)
            except (argparse.ArgumentTypeError, ValueError, TypeError):
                continue
            if isinstance(v, int | float):  # not a name, a surface or a scheme
                out.append((name, a.option_strings[0], a.type, positional))
            break
    return out


OPTIONS = _numeric_options()
REQUIRED = {"tune": ("--max-slip", "0.1")}  # options a command cannot parse without
BAD_NUMBER_TEXT = st.one_of(
    st.sampled_from(["abc", "nan", "NaN", "inf", "-inf", "1e400", "-1e400", "", " ", "1,5",
                     "0x10", "1e", "--", "true", "١٢"]),  # fmt: skip
    st.integers(min_value=-(2**80), max_value=-1).map(str),
    st.integers(min_value=2**63, max_value=2**80).map(str),
    st.floats(allow_nan=False).map(repr),
    TEXT,
)


def _text_options() -> list[tuple[str, str, object, bool]]:
    """(command, option, argparse type, takes a scenario file) of the options typed as a
    name (a scheme, a surface): any other text is refused."""
    numeric = {(c, o) for c, o, *_ in OPTIONS}
    return [
        (name, a.option_strings[0], a.type, positional)
        for name, positional, a in _command_actions()
        if a.option_strings and a.type is not None
        and (name, a.option_strings[0]) not in numeric
        # a str subclass takes any text at parse time (sweep --tie: its SECTION.KEY=... is
        # checked after parsing, with the --param values; test_bad_tie_is_one_line)
        and not (isinstance(a.type, type) and issubclass(a.type, str))
    ]


TEXT_OPTIONS = _text_options()


@pytest.mark.parametrize(("command", "option", "tp", "positional"), TEXT_OPTIONS,
                         ids=[f"{c}{o}" for c, o, *_ in TEXT_OPTIONS])  # fmt: skip
@settings(max_examples=8, deadline=None, suppress_health_check=list(HealthCheck))
@given(text=st.one_of(TEXT, st.sampled_from(["--", "", "nan", "1"])))
def test_bad_name_option_is_one_line(command, option, tp, positional, text):
    from hypothesis import assume

    assume(not _accepted(tp, text))
    argv = [command, *([CASE1] if positional else []), f"{option}={text}",
            *REQUIRED.get(command, ())]  # fmt: skip
    assert_one_line_error(*cli(*argv)[::2], option)


@settings(max_examples=8, deadline=None, suppress_health_check=list(HealthCheck))
@given(text=st.one_of(TEXT, st.sampled_from(["--", "", "nan", "1", "no.such=1,2", "=1"])))
def test_bad_tie_is_one_line(text):
    """``sweep --tie`` with a text that is no SECTION.KEY[=values] of the scenario: one line
    naming --tie or the key, exit 2 (the values of --tie are checked after parsing)."""
    from hypothesis import assume

    assume(text.split("=", 1)[0].strip() not in _described())  # a real key would run
    argv = ["sweep", CASE1, "--param", "danger.lead_decel_mps2=4,6", f"--tie={text}",
            "--runs", "1"]  # fmt: skip
    rc, _, err = cli(*argv)
    assert_one_line_error(rc, err)


def _accepted(tp, text: str) -> bool:
    try:
        tp(text)
    except (argparse.ArgumentTypeError, ValueError, TypeError, OverflowError):
        return False
    return True


def test_every_command_has_numeric_options_listed():
    assert {c for c, *_ in OPTIONS} >= {"brake", "latency", "run", "sweep", "bounds", "budget",
                                         "tune", "stability", "traffic", "ncap", "reproduce"}


@pytest.mark.parametrize(("command", "option", "tp", "positional"), OPTIONS,
                         ids=[f"{c}{o}" for c, o, *_ in OPTIONS])  # fmt: skip
@settings(max_examples=examples(15, 5), deadline=None, suppress_health_check=list(HealthCheck))
@given(text=BAD_NUMBER_TEXT)
def test_bad_numeric_option_is_one_line(command, option, tp, positional, text):
    from hypothesis import assume

    assume(not _accepted(tp, text))  # values the option's type takes would run the command
    argv = [command, *([CASE1] if positional else []), f"{option}={text}",
            *REQUIRED.get(command, ())]  # fmt: skip
    rc, _, err = cli(*argv)
    assert_one_line_error(rc, err, option)


#: numbers the option's type takes but the command refuses before any work
HANDLER_CASES = [
    ("brake", "--speed-kph", v) for v in ("0", "-5", "300.5", "1e300")
] + [("brake", "--decel-request", v) for v in ("0", "-1", "50.1")] + [
    ("brake", "--dt", v) for v in ("0", "1e-6", "0.2", "0.05")
] + [("brake", "--vehicle", v) for v in ("-1", "2", "99999999999999999999")] + [
    ("tune", "--grid", "1"),
]


@pytest.mark.parametrize(("command", "option", "text"), HANDLER_CASES)
def test_out_of_range_option_is_one_line(command, option, text):
    rc, _, err = cli(command, CASE1, f"{option}={text}", *REQUIRED.get(command, ()))
    assert_one_line_error(rc, err, option)


# ------------------------------------------------------ (c) valid random scenarios
@st.composite
def valid_scenarios(draw) -> list[str]:
    """--set overrides of case1 within every range: speeds, gaps, gains, decelerations,
    surfaces, dt, horizon, 2 to 4 vehicles, the law and the delivery scheme."""
    n = draw(st.integers(2, 4))
    speeds = draw(st.lists(st.floats(0.0, 200.0), min_size=n, max_size=n))
    gaps = draw(st.lists(st.floats(6.0, 120.0), min_size=n - 1, max_size=n - 1))
    gain = st.floats(0.0, 1.0)
    horizon = draw(st.floats(1.0, 10.0))
    sets = [
        f"platoon.initial_speeds_kph={toml(speeds)}",
        f"platoon.initial_gaps_m={toml(gaps)}",
        *(f"consensus.{g}={draw(gain)!r}" for g in ("cp", "cv", "cp0", "cv0", "delta_cp",
                                                      "delta_cv")),  # fmt: skip
        f"controller.law={draw(st.sampled_from(['consensus', 'acc', 'cacc', 'aeb']))}",
        f"danger.lead_decel_mps2={draw(st.floats(0.5, 12.0))!r}",
        f"tyre.surface={draw(st.sampled_from(['dry', 'wet', 'snow', 'ice']))}",
        f"tyre.friction_scale={draw(st.floats(0.3, 1.5))!r}",
        f"sim.dt_s={draw(st.sampled_from([0.001, 0.002, 0.005, 0.01]))!r}",
        f"sim.horizon_s={horizon!r}",
        f"danger.time_s={draw(st.floats(0.0, 0.5 * horizon))!r}",
        f"comm.scheme={draw(st.sampled_from(['NC', 'V2I', 'SV2I']))}",
        f"sim.seed={draw(st.integers(0, 2**63 - 1))}",
    ]
    return sets


def _check_physical(res, max_decel_mps2: float | None = 40.0) -> None:
    """Finite where defined, NaN exactly where not, within physical bounds; decelerations
    at most ``max_decel_mps2`` (about 4 g: tyres, drag and rolling of a road vehicle)."""
    sc = res.scenario
    horizon = sc.sim.horizon_s
    m = res.metrics
    f = m["collision"][:, 1:] > 0.5
    within = {"collision_time_s", "stop_time_s", "braking_start_s", "crossing_time_s"}
    for name in within:  # NaN (did not happen) or a time of the run
        v = m[name]
        ok = np.isnan(v) | ((v >= 0.0) & (v <= horizon + 1e-9))
        assert ok.all(), (name, v)
    assert np.isfinite(m["collision_time_s"][:, 1:][f]).all()
    assert np.isnan(m["collision_time_s"][:, 1:][~f]).all()
    assert np.isnan(m["impact_speed_mps"][:, 1:][~f]).all()
    assert (m["impact_speed_mps"][:, 1:][f] >= -1e-9).all()
    for name in ("min_gap_m", "final_gap_m"):
        assert np.isfinite(m[name][:, 1:]).all(), (name, m[name])
        assert np.isnan(m[name][:, 0]).all()
    for name in ("max_slip_front", "max_slip_rear", "lateral_reserve_front",
                 "lateral_reserve_rear"):  # fmt: skip
        v = m[name]
        assert np.isfinite(v).all() and (v >= 0.0).all() and (v <= 1.0 + 1e-12).all(), (name, v)
    assert np.isfinite(m["max_decel_mps2"]).all()
    assert (m["max_decel_mps2"] >= 0.0).all()
    if max_decel_mps2 is not None:
        assert (m["max_decel_mps2"] <= max_decel_mps2).all(), m["max_decel_mps2"]
    assert ((m["abs_active_s"] >= 0.0) & (m["abs_active_s"] <= horizon + 1e-9)).all()
    d = m["stopping_distance_m"]
    assert (np.isnan(d) == np.isnan(m["stop_time_s"])).all()
    assert (np.isnan(d) | (d >= -1e-6)).all(), d
    delay = m["warning_delay_s"]
    assert (delay >= 0.0).all(), delay  # inf: never informed
    assert np.isfinite(m["impacts"]).all() and (m["impacts"] >= 0).all()
    tr = res.trace_table(0)
    for name in ("position_m", "speed_mps", "accel_mps2", "slip_front", "slip_rear"):
        assert np.isfinite(tr[name]).all(), name
    assert (tr["speed_mps"] >= -1e-9).all(), tr["speed_mps"].min()
    req = tr["requested_accel_mps2"]
    assert (np.isnan(req) == tr["full_braking"]).all()
    assert np.isfinite(req[~tr["full_braking"]]).all()


@FUZZ
@given(sets=valid_scenarios())
def test_valid_random_scenario_gives_finite_physical_results(sets):
    from v2xsafety.errors import InputError
    from v2xsafety.experiments import simulate_platoon
    from v2xsafety.scenario import load_scenario

    sc = load_scenario(CASE1, sets)  # within every range: valid
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        try:
            res = simulate_platoon(sc, n_runs=2, n_trace=1)
        except InputError as exc:  # refused gains: the error names them
            assert "unstable" in str(exc) and "consensus." in str(exc), str(exc)
            return
    _check_physical(res)


#: vehicle, brake, ABS, contact and comm fields drawn anywhere in their ranges
PHYSICAL_FIELDS = (
    "vehicle.mass_kg", "vehicle.wheelbase_m", "vehicle.cg_to_front_axle_m",
    "vehicle.cg_height_m", "vehicle.wheel_radius_m", "vehicle.wheel_inertia_front_kgm2",
    "vehicle.wheel_inertia_rear_kgm2", "vehicle.drag_coefficient", "vehicle.frontal_area_m2",
    "vehicle.rolling_resistance", "vehicle.max_drive_accel_mps2", "vehicle.max_power_w",
    "brakes.max_torque_front_nm", "brakes.max_torque_rear_nm", "brakes.max_torque_rate_nmps",
    "brakes.front_share", "abs.release_slip_factor", "abs.reapply_slip_factor",
    "abs.reapply_rate_nmps", "abs.cutoff_speed_mps", "tyre.friction_scale",
    "abs.release_rate_nmps", "brakes.ebd_margin", "vehicle.max_wheel_speed_mps",
    "contact.restitution", "contact.count_speed_mps", "controller.time_headway_s",
    "controller.standstill_spacing_m", "controller.noise_variance_m2ps4", "comm.penetration",
    "comm.loss_prob",
)  # fmt: skip


@st.composite
def physical_overrides(draw) -> list[str]:
    keys = draw(st.lists(st.sampled_from(PHYSICAL_FIELDS), min_size=1, max_size=6, unique=True))
    out = [f"{k}={toml(draw(_in_range(FIELDS[k][1].metadata, False)))}" for k in keys]
    out.append(f"contact.enabled={toml(draw(st.booleans()))}")
    out.append(f"comm.loss_model={draw(st.sampled_from(['none', 'bernoulli']))}")
    out.append(f"brakes.distribution={draw(st.sampled_from(['fixed', 'ebd']))}")
    return [*out, "sim.horizon_s=6"]


@settings(max_examples=examples(40, 12), deadline=None, suppress_health_check=list(HealthCheck))
@given(sets=physical_overrides())
def test_any_valid_vehicle_simulates_to_finite_results(sets):
    """Vehicle parameters anywhere in their ranges (a 0.1 m wheel, a 5 kg body): refused in
    one line, or simulated to finite metrics (no division by zero: wheel_radius_m >= 0.1 m).
    A feather-light body brakes harder than 4 g on drag alone: no deceleration bound."""
    from v2xsafety.errors import InputError
    from v2xsafety.experiments import simulate_platoon
    from v2xsafety.scenario import load_scenario

    try:
        sc = load_scenario(CASE1, sets)
    except InputError:
        return  # a rule across fields (e.g. cg_to_front_axle_m < wheelbase_m)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        try:
            res = simulate_platoon(sc, n_runs=2, n_trace=1)
        except InputError as exc:
            assert any(s in str(exc) for s in ("consensus.", "controller.", "comm.")), str(exc)
            return
    _check_physical(res, max_decel_mps2=None)


def test_valid_scenario_through_the_cli_json():
    rc, out, err = cli("run", CASE1, "--runs", "2", "--json", "--scheme", "V2I")
    assert rc == 0, err
    rows = json.loads(out)["followers"]
    assert len(rows) == 2
    for r in rows:
        assert r["collision"] is False or r["collision_time_s"] is not None
        assert r["min_gap_m"] is not None and math.isfinite(r["min_gap_m"])


# ------------------------------------------------------------- regressions (issue 16)
def test_an_integer_bound_is_exact():
    """sim.seed = 2^63 - 1 is allowed (it was compared as a float, rounded up to 2^63)."""
    rc, _, err = cli("scenario", CASE1, "--set", f"sim.seed={2**63 - 1}")
    assert rc == 0, err
    assert_one_line_error(*cli("scenario", CASE1, "--set", f"sim.seed={2**63}")[::2], "sim.seed")


def test_describe_of_a_missing_file():
    assert_one_line_error(*cli("scenario", "--describe", "missing.toml")[::2], "missing.toml")


def test_a_scheme_flag_does_not_hide_a_bad_set_value():
    rc, _, err = cli("latency", "--scheme", "V2I", "--set", "comm.scheme=1")
    assert_one_line_error(rc, err, "comm.scheme")


def test_deep_toml_is_one_line(tmp_path):
    deep = tmp_path / "deep.toml"
    deep.write_text("a = " + "[" * 5000 + "]" * 5000 + "\n")
    for cmd in ("scenario", "run", "bounds"):
        rc, _, err = cli(cmd, str(deep))
        assert_one_line_error(rc, err, "deep.toml", "nested too deeply")


def test_zero_gains_in_bounds_name_the_scenario_fields():
    zero = [a for g in ("cp", "cv", "cp0", "cv0") for a in ("--set", f"consensus.{g}=0")]
    rc, _, err = cli("bounds", CASE1, *zero)
    assert_one_line_error(rc, err, "consensus.")
    assert " K " not in err and "K =" not in err and "k_p" not in err, err


# ------------------------------------------------ any text, any document: never a traceback
def _ok_or_one_line(rc: int, err: str) -> None:
    assert "Traceback" not in err, err
    if rc != 0:
        assert_one_line_error(rc, err)
    else:  # warnings are allowed, each one line
        assert all(ln.startswith("warning: ") for ln in err.strip().splitlines()), err


@pytest.mark.parametrize("key", sorted(FIELDS))
@settings(max_examples=examples(6, 2), deadline=None, suppress_health_check=list(HealthCheck))
@given(data=st.data())
def test_in_range_value_is_taken_or_refused_in_one_line(key, data):
    """A value within the field's own range may still break a rule across fields (then one
    line); it never ends in a traceback (an overflow, a division by zero)."""
    cls, f = FIELDS[key]
    tp = _annotation(f)
    scalar_tp = tp[6:].split(",")[0] if tp.startswith("tuple[") else tp
    if scalar_tp in ("float", "int"):
        ok = _in_range(f.metadata, scalar_tp == "int")
        value = data.draw(st.lists(ok, min_size=1, max_size=3) if tp.startswith("tuple[") else ok)
    elif tp == "bool":
        value = data.draw(st.booleans())
    elif f.metadata["choices"]:
        value = data.draw(st.sampled_from(choices_of(dict(f.metadata))))
    else:
        value = data.draw(TEXT)
    _ok_or_one_line(*cli("scenario", CASE1, "--set", f"{key}={toml(value)}")[::2])


SECTION_NAMES = sorted({k.split(".")[0] for k in FIELDS})
KEY_NAMES = sorted({k.split(".")[1] for k in FIELDS})
SCALARS = st.one_of(
    st.integers(min_value=-(2**63), max_value=2**63 - 1), st.floats(), st.booleans(), TEXT,
)
TOML_VALUES = st.recursive(
    SCALARS,
    lambda inner: st.one_of(st.lists(inner, max_size=3),
                            st.dictionaries(st.sampled_from(KEY_NAMES), inner, max_size=2)),
    max_leaves=6,
)  # fmt: skip


def _toml_value(v) -> str:
    if isinstance(v, dict):
        return "{ " + ", ".join(f"{json.dumps(k)} = {_toml_value(x)}" for k, x in v.items()) + " }"
    if isinstance(v, list):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    return toml(v)


@FUZZ
@given(
    doc=st.dictionaries(
        st.one_of(st.sampled_from(SECTION_NAMES), TEXT.filter(bool)),
        st.one_of(st.dictionaries(st.one_of(st.sampled_from(KEY_NAMES), TEXT.filter(bool)),
                                  TOML_VALUES, max_size=4), SCALARS),
        max_size=4,
    ),
    literal=st.sampled_from(["", "when = 1979-05-27T07:32:00Z\n", "name = 3\n", "x.y.z = 1\n"]),
)  # fmt: skip
def test_any_scenario_document_is_taken_or_refused_in_one_line(tmp_path_factory, doc, literal):
    lines = [literal]
    tables = []
    for sec, body in doc.items():
        if isinstance(body, dict):
            tables.append(f"[{json.dumps(sec)}]")
            tables += [f"{json.dumps(k)} = {_toml_value(v)}" for k, v in body.items()]
        else:
            lines.append(f"{json.dumps(sec)} = {_toml_value(body)}")
    path = tmp_path_factory.mktemp("doc") / "s.toml"
    path.write_text("\n".join(lines + tables) + "\n", encoding="utf-8")
    _ok_or_one_line(*cli("scenario", str(path))[::2])


@FUZZ
@given(text=st.one_of(
    TEXT,
    st.tuples(st.sampled_from(sorted(FIELDS)), TEXT).map(lambda t: f"{t[0]}={t[1]}"),
    st.tuples(st.sampled_from(sorted(FIELDS)), TOML_VALUES).map(
        lambda t: f"{t[0]}={_toml_value(t[1])}"),
))  # fmt: skip
def test_any_override_is_taken_or_refused_in_one_line(text):
    _ok_or_one_line(*cli("scenario", CASE1, "--set", text)[::2])
