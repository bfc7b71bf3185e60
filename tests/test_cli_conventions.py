"""CLI conventions, run as a subprocess the way a user runs them."""

from __future__ import annotations

import json

import pytest

from tests.helpers import assert_input_error, run_cli
from v2xsafety.scenario import Scenario, load_scenario


def test_help_explains():
    proc = run_cli("--help")
    assert proc.returncode == 0
    assert "scenario" in proc.stdout and "COMMAND" in proc.stdout


def test_scenario_json_is_one_object():
    proc = run_cli("scenario", "--json", "--set", "tyre.surface=wet")
    assert proc.returncode == 0, proc.stderr
    obj = json.loads(proc.stdout)
    assert obj["tyre"]["surface"] == "wet"


def test_scenario_out_round_trips(tmp_path):
    out = tmp_path / "resolved.toml"
    proc = run_cli("scenario", "--set", "vehicle.mass_kg=1700", "--out", str(out))
    assert proc.returncode == 0, proc.stderr
    sc = load_scenario(out)
    assert sc.vehicle.mass_kg == 1700.0
    assert sc.replace(vehicle=Scenario().vehicle) == Scenario()
    assert not list(tmp_path.glob(".*.tmp"))


@pytest.mark.parametrize(
    ("args", "needles"),
    [
        (("scenario", "--set", "vehicle.mass_kg=0"), ("vehicle.mass_kg", "allowed (0, 60000] kg")),
        (("scenario", "--set", "vehicle.mas_kg=0"), ("did you mean 'mass_kg'",)),
        (("scenario", "--set", "tyre.friction_scale=2"), ("tyre.friction_scale", "(0, 1.5]")),
        (("scenario", "--set", "sim.dt_s=0.2"), ("sim.dt_s",)),
        (("scenario", "--set", "comm.arrival_rate_hz=120"), ("comm.arrival_rate_hz", "unstable")),
        (("scenario", "--set", "comm.tau_dl_s=-1"), ("comm.tau_dl_s",)),
        (("scenario", "--set", "garbage"), ("malformed",)),
        (("scenario", "missing.toml"), ("missing.toml", "does not exist")),
        (("scenario", "--no-such-option"), ("unrecognized arguments",)),
        (("no-such-command",), ("invalid choice",)),
    ],
)
def test_bad_input_exits_2_with_one_line(args, needles):
    assert_input_error(run_cli(*args), *needles)


def test_malformed_and_unreadable_files(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("[vehicle]\nmass_kg = = 3\n")
    assert_input_error(run_cli("scenario", str(bad)), "not valid TOML")
    unknown = tmp_path / "unknown.toml"
    unknown.write_text("[tyre]\nsurfce = 'wet'\n")
    assert_input_error(run_cli("scenario", str(unknown)), "tyre.surfce", "did you mean 'surface'")
    assert_input_error(run_cli("scenario", str(tmp_path)), "is a directory")
