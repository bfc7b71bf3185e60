"""Scenario files: strict validation, overrides, round trip of the resolved scenario."""

from __future__ import annotations

import math
from dataclasses import fields

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from v2xsafety.errors import InputError
from v2xsafety.scenario import (
    SECTION_TYPES,
    Scenario,
    dump_scenario,
    load_scenario,
    parse_override,
    scenario_from_dict,
)


def test_defaults_are_valid_and_round_trip(tmp_path):
    sc = Scenario()
    p = tmp_path / "s.toml"
    p.write_text(dump_scenario(sc))
    assert load_scenario(p) == sc


def test_every_field_has_unit_doc_and_range():
    """Every field is a key declared with param(), but the ones a section names as not
    keys (``[controller]``'s ``legacy_gains``: the gains given by their deprecated names,
    which the scenario moves to ``[consensus]``; not settable from a file)."""
    for sec, cls in SECTION_TYPES.items():
        for f in fields(cls):
            if f.name in getattr(cls, "NOT_KEYS", ()):
                assert not f.metadata and not f.repr, f"{sec}.{f.name}"
                continue
            assert f.metadata, f"{sec}.{f.name} is not declared with param()"
            assert f.metadata["doc"], f"{sec}.{f.name} has no description"


def test_unknown_key_suggests():
    with pytest.raises(
        InputError, match=r"unknown key 'vehicle\.mas_kg' \(did you mean 'mass_kg'\?\)"
    ):
        scenario_from_dict({"vehicle": {"mas_kg": 1.0}})


def test_unknown_section_suggests():
    with pytest.raises(InputError, match=r"unknown section 'vehicel' \(did you mean 'vehicle'\?\)"):
        scenario_from_dict({"vehicel": {}})


@pytest.mark.parametrize(
    ("override", "needle"),
    [
        ("vehicle.mass_kg=0", "vehicle.mass_kg = 0.0 is out of range: allowed [100, 60000] kg"),
        ("vehicle.mass_kg=-5", "vehicle.mass_kg"),
        (
            'vehicle.mass_kg="heavy"',
            "vehicle.mass_kg = 'heavy' has the wrong type: expected a number",
        ),
        ("tyre.friction_scale=1.6", "tyre.friction_scale = 1.6 is out of range"),
        ("tyre.friction_scale=0", "tyre.friction_scale"),
        ("tyre.surface=gravel", "tyre.surface = 'gravel' is not allowed: choose one of dry"),
        ("sim.dt_s=0", "sim.dt_s = 0.0 is out of range"),
        ("sim.dt_s=0.09", "sim.dt_s = 0.09 is out of range: allowed [1e-05, 0.05] s"),
        ("comm.arrival_rate_hz=100", "comm.arrival_rate_hz = 100.0 makes the queue unstable"),
        ("comm.arrival_rate_hz=150", "service_rate_hz"),
        ("comm.tau_ul_s=-0.001", "comm.tau_ul_s = -0.001 is out of range: allowed [0, 1] s"),
        ("comm.scheme=5G", "comm.scheme = '5G' is not allowed"),
        ("abs.enabled=1", "abs.enabled = 1 has the wrong type: expected true or false"),
        ("sim.seed=1.5", "sim.seed = 1.5 has the wrong type: expected an integer"),
        ("sim.seed=-1", "sim.seed = -1 is out of range"),
        ("platoon.initial_gaps_m=[10, 20]", "platoon.initial_gaps_m has 2 entries: exactly 1"),
        (
            "platoon.initial_speeds_kph=[80, -5]",
            "platoon.initial_speeds_kph[1] = -5.0 is out of range",
        ),
        ("controller.sample_time_s=0.0015", "controller.sample_time_s = 0.0015 is out of range"),
    ],
)
def test_bad_values_name_field_and_range(override, needle):
    with pytest.raises(InputError) as exc:
        load_scenario(None, [override])
    assert needle in str(exc.value)
    assert "\n" not in str(exc.value)


def test_scheme_any_case_and_override_strings():
    sc = load_scenario(None, ["comm.scheme=sv2i", "tyre.surface=Wet"])
    assert sc.comm.scheme == "SV2I"
    assert sc.tyre.surface == "wet"


@pytest.mark.parametrize("bad", ["novalue", "vehicle=3", ".mass=3", "a.b.c=3"])
def test_malformed_override(bad):
    with pytest.raises(InputError, match="malformed"):
        parse_override(bad)


def test_file_errors(tmp_path):
    with pytest.raises(InputError, match="does not exist"):
        load_scenario(tmp_path / "missing.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text("[vehicle\nmass_kg = 3")
    with pytest.raises(InputError, match="is not valid TOML"):
        load_scenario(bad)
    with pytest.raises(InputError, match="is a directory"):
        load_scenario(tmp_path)
    binf = tmp_path / "bin.toml"
    binf.write_bytes(b"\xff\xfe\x00")
    with pytest.raises(InputError, match="not UTF-8"):
        load_scenario(binf)


def _numeric_fields():
    out = []
    for sec, cls in SECTION_TYPES.items():
        for f in fields(cls):
            m = f.metadata
            ftype = f.type if isinstance(f.type, str) else f.type.__name__
            if ftype in ("float", "int") and any(
                m[k] is not None for k in ("gt", "ge", "lt", "le")
            ):
                out.append((sec, f.name, ftype, dict(m)))
    return out


NUMERIC = _numeric_fields()


def _outside(m):
    """Strategy of values outside the field's declared range (or non-finite)."""
    opts = [st.just(math.nan), st.just(math.inf), st.just(-math.inf)]
    if m["gt"] is not None:
        opts.append(
            st.floats(max_value=float(m["gt"]), allow_nan=False, allow_infinity=False, width=64)
        )
    if m["ge"] is not None:
        opts.append(
            st.floats(
                max_value=float(m["ge"]), exclude_max=True, allow_nan=False, allow_infinity=False
            )
        )
    if m["lt"] is not None:
        opts.append(st.floats(min_value=float(m["lt"]), allow_nan=False, allow_infinity=False))
    if m["le"] is not None:
        opts.append(
            st.floats(
                min_value=float(m["le"]), exclude_min=True, allow_nan=False, allow_infinity=False
            )
        )
    return st.one_of(opts)


@settings(max_examples=300, deadline=None)
@given(data=st.data())
def test_hypothesis_out_of_range_values_are_rejected_with_field_name(data):
    sec, name, ftype, m = data.draw(st.sampled_from(NUMERIC))
    value = data.draw(_outside(m))
    if ftype == "int":
        if not math.isfinite(value):
            return
        value = (
            int(math.floor(value))
            if m["gt"] is not None or m["ge"] is not None
            else int(math.ceil(value))
        )
        lo_ok = (m["gt"] is None or value > m["gt"]) and (m["ge"] is None or value >= m["ge"])
        hi_ok = (m["lt"] is None or value < m["lt"]) and (m["le"] is None or value <= m["le"])
        if lo_ok and hi_ok:
            return
    with pytest.raises(InputError) as exc:
        scenario_from_dict({sec: {name: value}})
    msg = str(exc.value)
    assert msg.startswith(f"{sec}.{name}"), msg
    assert "out of range" in msg
    assert "\n" not in msg


@settings(max_examples=100, deadline=None)
@given(data=st.data())
def test_hypothesis_wrong_types_are_rejected(data):
    sec, name, ftype, _ = data.draw(st.sampled_from(NUMERIC))
    # a list is valid in a per-vehicle section (the list rule, tests/test_heterogeneous.py)
    # unless an element has the wrong type
    lists = (
        st.lists(st.text(max_size=3), min_size=1, max_size=2)
        if SECTION_TYPES[sec].per_vehicle
        else st.lists(st.integers(), max_size=2)
    )
    value = data.draw(st.one_of(st.text(max_size=5), st.booleans(), lists))
    with pytest.raises(InputError) as exc:
        scenario_from_dict({sec: {name: value}})
    assert "wrong type" in str(exc.value) and str(exc.value).startswith(f"{sec}.{name}")
