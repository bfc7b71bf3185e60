"""Issue 24 item 4: a trace's unit that cannot be mistaken (``comm.trace_unit``)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from tests.helpers import run_cli, run_main
from v2xsafety.comm.models.trace import load_trace
from v2xsafety.comm.params import CommParams, trace_unit_of


def _csv(path, column, values):
    path.write_text(f"{column}\n" + "".join(f"{float(v)!r}\n" for v in values))
    return path


@pytest.mark.parametrize(
    ("column", "unit"),
    [("delay_ms", "ms"), ("RTT_MS", "ms"), ("delay_s", "s"), ("latency", "s"), ("ms", "s")],
)
def test_the_default_unit_follows_the_column_suffix(column, unit):
    assert trace_unit_of(column) == unit
    c = CommParams(trace_column=column)
    assert c.trace_unit == unit  # resolved: the scenario states it
    assert c.to_dict()["trace_unit"] == unit


def test_an_explicit_unit_wins_and_a_derived_one_follows_the_column():
    assert CommParams(trace_column="delay_ms", trace_unit="s").trace_unit == "s"
    auto = CommParams(trace_column="delay_s")
    assert auto.replace(trace_column="owd_ms").trace_unit == "ms"
    # derived through any number of copies
    assert auto.replace(loss_prob=0.2).replace(trace_column="owd_ms").trace_unit == "ms"
    given = CommParams(trace_column="delay_s", trace_unit="s")
    assert given.replace(trace_column="owd_ms").trace_unit == "s"
    assert CommParams(trace_column="x", trace_unit="ms").replace(loss_prob=0.1).trace_unit == "ms"


def test_milliseconds_are_read_as_milliseconds(tmp_path):
    ms = np.array([12.0, 20.0, 31.5, 55.0])
    f = _csv(tmp_path / "t.csv", "delay_ms", ms)
    assert np.array_equal(load_trace(f, "delay_ms"), np.sort(ms) * 1e-3)
    assert np.array_equal(load_trace(f, "delay_ms", "ms"), np.sort(ms) * 1e-3)


def test_an_implausible_median_warns_once_naming_file_and_column(tmp_path, recwarn):
    f = _csv(tmp_path / "m.csv", "delay", [40.0, 58.0, 70.0])  # ms in a unit-less column
    x = load_trace(f, "delay")
    assert np.median(x) == 58.0
    msgs = [str(w.message) for w in recwarn.list]
    assert len(msgs) == 1 and "\n" not in msgs[0]
    assert str(f) in msgs[0] and "'delay'" in msgs[0] and "comm.trace_unit" in msgs[0]
    g = _csv(tmp_path / "us.csv", "owd_s", [2e-5, 3e-5, 5e-5])  # microseconds as seconds
    load_trace(g, "owd_s")
    assert len(recwarn.list) == 2 and "median" in str(recwarn.list[-1].message)
    h = _csv(tmp_path / "ok.csv", "owd_ms", [0.5, 3.0, 9000.0])  # median 3 ms: quiet
    load_trace(h, "owd_ms")
    assert len(recwarn.list) == 2


def test_cli_states_the_unit_and_warns_in_one_line(tmp_path):
    f = _csv(tmp_path / "trace.csv", "delay_ms", [15.0, 20.0, 25.0, 40.0])
    base = ["--set", "comm.scheme=TRACE", "--set", f"comm.trace_file={f}",
            "--set", "comm.trace_column=delay_ms"]  # fmt: skip
    proc = run_cli("scenario", "scenarios/case2.toml", *base, "--json")
    assert proc.returncode == 0, proc.stderr
    assert json.loads(proc.stdout)["comm"]["trace_unit"] == "ms" and proc.stderr == ""
    lat = run_main("latency", "--scenario", "scenarios/case2.toml", *base, "--scheme", "TRACE",
                  "--json", "--samples", "2000")  # fmt: skip
    assert lat.returncode == 0, lat.stderr
    assert lat.stderr == ""
    # the case: a millisecond column read in seconds is loud, in one line
    bad = run_cli("scenario", "scenarios/case2.toml", *base, "--set", "comm.trace_unit=s")
    assert bad.returncode == 0
    lines = bad.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("warning: ")
    assert str(f) in lines[0] and "'delay_ms'" in lines[0] and "22.5 s" in lines[0]
    assert 'trace_unit = "s"' in bad.stdout
