"""Parameter sweeps: grid layout, common random numbers, CLI outputs and errors."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest

from tests.helpers import assert_input_error, run_cli, run_main
from v2xsafety.errors import InputError
from v2xsafety.experiments.paper import case_scenario
from v2xsafety.experiments.platoon import simulate_platoon
from v2xsafety.experiments.sweep import parse_axis, run_sweep


def test_parse_axis():
    a = parse_axis("danger.lead_decel_mps2=2:8:4")
    assert a.key == "danger.lead_decel_mps2" and a.values == (2.0, 4.0, 6.0, 8.0)
    assert parse_axis("tyre.friction_scale=0.5,1").values == (0.5, 1.0)
    for bad in ("nokey", "a=1:2", "a.b=x,y", "a.b=1:2:0"):
        with pytest.raises(InputError):
            parse_axis(bad)


def test_sweep_grid_matches_direct_runs():
    base = case_scenario("case2")
    axes = [parse_axis("platoon.initial_gaps_m=15,25"), parse_axis("danger.lead_decel_mps2=3,5")]
    res = run_sweep(base, axes, schemes=("NC", "SV2I"), n_runs=4)
    grid = res.grid("collision_probability", "NC")
    assert grid.shape == (2, 2)
    # the point (gap 25, decel 3) run directly gives the same statistics
    sc = base.replace(
        platoon=base.platoon.replace(initial_gaps_m=(25.0,)),
        danger=base.danger.replace(lead_decel_mps2=3.0),
    )
    direct = simulate_platoon(sc, scheme="SV2I", n_runs=4, n_trace=0)
    assert res.grid("min_gap_m_mean", "SV2I")[1, 0] == pytest.approx(
        float(np.mean(direct.metrics["min_gap_m"][:, 1])), rel=1e-12
    )
    # a longer gap and a milder lead never make NC's collision probability worse here
    assert grid[1, 0] <= grid[0, 0]


def test_sweep_rejects_invalid_points_before_work():
    with pytest.raises(InputError, match="tyre.friction_scale"):
        run_sweep(case_scenario("case1"), [parse_axis("tyre.friction_scale=0.5,2.0")], n_runs=1)


def test_sweep_cli_outputs(tmp_path):
    proc = run_cli(
        "sweep", "scenarios/case1.toml", "--param", "danger.lead_decel_mps2=3,5",
        "--scheme", "sv2i", "--runs", "3", "--out", str(tmp_path), "--json",
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    pts = json.loads(proc.stdout)["points"]
    assert [p["scheme"] for p in pts] == ["SV2I", "SV2I"]
    df = pd.read_parquet(tmp_path / "sweep.parquet")
    assert len(df) == 2 and "collision_probability" in df.columns
    assert (tmp_path / "scenario.toml").exists()
    assert (tmp_path / "figures" / "sweep_collision_probability.png").exists()
    assert (tmp_path / "figures" / "sweep_lateral_reserve_mean.png").exists()
    # a harder lead brake never leaves the SV2I follower more lateral grip
    assert 0.0 < df["lateral_reserve_mean"].iloc[1] <= df["lateral_reserve_mean"].iloc[0] <= 1.0
    assert_input_error(run_main("sweep", "scenarios/case1.toml"), "--param")
    assert_input_error(
        run_main("sweep", "scenarios/case1.toml", "--param", "tyre.surfac=1,2"), "tyre.surfac"
    )
    assert_input_error(
        run_main("sweep", "scenarios/case1.toml", "--param", "danger.lead_decel_mps2=0,3"),
        "danger.lead_decel_mps2",
    )


@pytest.mark.slow
def test_sweep_on_dask_equals_serial():
    pytest.importorskip("dask.distributed")
    base = case_scenario("case1")
    axes = [parse_axis("danger.lead_decel_mps2=3,5")]
    serial = run_sweep(base, axes, schemes=("V2I",), n_runs=3)
    dist = run_sweep(base, axes, schemes=("V2I",), n_runs=3, dask_address="local")
    assert serial.columns == dist.columns


def test_worker_setup_runs_before_every_point():
    """The layer above hands the setup down (the CLI: load_plugins); the sweep calls it
    once per point and scheme, before the point runs, and it changes no statistic."""
    base = case_scenario("case1")
    axes = [parse_axis("danger.lead_decel_mps2=3,5")]
    calls = []
    with_setup = run_sweep(base, axes, schemes=("NC", "V2I"), n_runs=2,
                           worker_setup=lambda: calls.append(1))  # fmt: skip
    assert len(calls) == 4
    assert with_setup.columns == run_sweep(base, axes, schemes=("NC", "V2I"), n_runs=2).columns


def test_dask_workers_load_the_plugin_the_command_hands_down(tmp_path):
    """``--plugin`` reaches a local cluster's worker processes through the setup the
    command hands to ``run_sweep`` (the experiments never import ``plugins``)."""
    pytest.importorskip("dask.distributed")
    plugin = tmp_path / "fixed_delivery.py"
    plugin.write_text(
        "import numpy as np\n"
        "from v2xsafety.comm.models import DeliveryModel, register_delivery_model\n"
        "class Fixed(DeliveryModel):\n"
        "    def draw_warned(self, comm, seed, runs, n_followers, **load):\n"
        "        return np.full((runs.size, n_followers), 0.05)\n"
        "register_delivery_model(Fixed('FIXED50'), replace=True)\n"
    )
    proc = run_cli(
        "--plugin", str(plugin), "sweep", "scenarios/case1.toml", "--scheme", "FIXED50",
        "--param", "danger.lead_decel_mps2=3,5", "--runs", "2", "--dask", "local", "--json",
        cwd=None,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    rows = json.loads(proc.stdout)["points"]
    assert {r["scheme"] for r in rows} == {"FIXED50"} and len(rows) == 2
    assert all(r["warning_delay_s_mean"] == pytest.approx(0.05) for r in rows)
