"""`v2xsafety latency`: output keys, files, reproducibility and one-line errors (issue 4)."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pyarrow.csv as pcsv
import pyarrow.parquet as pq
import pytest

from tests.helpers import run_main
from v2xsafety.cli import main
from v2xsafety.comm import CommParams, sample_first_delays
from v2xsafety.scenario import load_scenario

#: A guard against a hang only (a cold numba cache compiles for minutes on a busy machine).
HANG_GUARD_S = 900

KEYS = ["scheme", "samples", "mean_s", "std_s", "p50_s", "p95_s", "p99_s", "min_s", "max_s"]


def _run(*argv: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "v2xsafety.cli", *argv], capture_output=True, text=True,
        timeout=HANG_GUARD_S,
    )  # fmt: skip


def _json(capsys, *argv: str) -> dict:
    assert main(list(argv)) == 0
    return json.loads(capsys.readouterr().out)


@pytest.mark.parametrize("spelling, scheme", [("nc", "NC"), ("V2i", "V2I"), ("sv2I", "SV2I")])
def test_json_keys_and_scheme_case(capsys, spelling, scheme):
    r = _json(capsys, "latency", "--scheme", spelling, "--samples", "5000", "--json")
    assert list(r)[: len(KEYS)] == KEYS  # then the components (test_network.py)
    assert r["scheme"] == scheme and r["samples"] == 5000
    assert r["min_s"] <= r["p50_s"] <= r["p95_s"] <= r["p99_s"] <= r["max_s"]
    d = sample_first_delays(CommParams(scheme=scheme), 0, 5000)
    assert r["mean_s"] == pytest.approx(d.mean(), rel=1e-12)


def test_paper_values_without_set(capsys):
    nc = _json(capsys, "latency", "--scheme", "NC", "--samples", "1000", "--json")
    assert nc["min_s"] == nc["max_s"] == 0.7
    sv = _json(capsys, "latency", "--scheme", "SV2I", "--samples", "20000", "--json")
    assert 0.020 <= sv["min_s"] and sv["max_s"] <= 0.030
    v = _json(capsys, "latency", "--scheme", "V2I", "--samples", "20000", "--json")
    assert v["mean_s"] == pytest.approx(0.015 + 0.05, rel=0.03)  # 4 standard errors


def test_seed_and_set(capsys):
    a = _json(capsys, "latency", "--scheme", "V2I", "--samples", "2000", "--seed", "5", "--json")
    b = _json(capsys, "latency", "--scheme", "V2I", "--samples", "2000", "--seed", "5", "--json")
    c = _json(capsys, "latency", "--scheme", "V2I", "--samples", "2000", "--seed", "6", "--json")
    assert a == b and a != c
    hi = _json(
        capsys, "latency", "--scheme", "v2i", "--samples", "2000", "--json",
        "--set", "comm.arrival_rate_hz=95", "--set", "comm.queue_model=SLOTTED",
    )  # fmt: skip
    assert hi["mean_s"] > a["mean_s"]


@pytest.mark.parametrize("ext", ["parquet", "csv"])
def test_out_writes_samples_and_resolved_scenario(tmp_path, capsys, ext):
    out = tmp_path / f"d.{ext}"
    r = _json(
        capsys, "latency", "--scheme", "V2I", "--samples", "3000", "--seed", "3", "--json",
        "--out", str(out), "--set", "comm.arrival_rate_hz=50",
    )  # fmt: skip
    tab = pq.read_table(out) if ext == "parquet" else pcsv.read_csv(out)
    assert tab.column_names == ["delay_s"]
    d = tab.column("delay_s").to_numpy()
    assert d.size == 3000 and d.mean() == pytest.approx(r["mean_s"], rel=1e-12)
    sc = load_scenario(tmp_path / f"d.{ext}.scenario.toml")
    assert sc.comm.scheme == "V2I" and sc.comm.arrival_rate_hz == 50.0 and sc.sim.seed == 3
    assert np.allclose(d, sample_first_delays(sc.comm, sc.sim.seed, 3000), rtol=1e-15)
    assert [p.name for p in tmp_path.iterdir() if p.name.startswith(".")] == []  # atomic


@pytest.mark.parametrize(
    "argv, needle",
    [
        (["--scheme", "LTE"], "--scheme: 'LTE' is not a scheme: choose one of NC, V2I, SV2I"),
        (["--scheme", "V2I", "--set", "comm.arrival_rate_hz=100"], "comm.arrival_rate_hz"),
        (["--scheme", "V2I", "--set", "comm.service_rate_hz=-1"], "comm.service_rate_hz"),
        (["--scheme", "V2I", "--samples", "0"], "--samples"),
        (["--scheme", "V2I", "--set", "comm.bogus=1"], "comm.bogus"),
        (["--scheme", "V2I", "--out", "x.txt"], "unknown extension"),
        (
            ["--scheme", "V2I", "--set", "comm.queue_model=slotted", "--set", "comm.slot_s=0.05"],
            "slot_s",
        ),
    ],
)
def test_bad_input_exits_2_with_one_line(tmp_path, argv, needle):
    p = run_main("latency", *argv, cwd=tmp_path)
    assert p.returncode == 2
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ") and needle in lines[0]
    assert "Traceback" not in p.stderr and p.stdout == ""
    assert list(tmp_path.iterdir()) == []


def test_subprocess_json():
    p = _run("latency", "--scheme", "sv2i", "--samples", "100", "--json")
    assert p.returncode == 0 and list(json.loads(p.stdout))[: len(KEYS)] == KEYS
