"""Sweeps that say why (issue 24, items 2 and 9): tied axes, a derived axis (the gap as
a multiple of the law's equilibrium gap), one warning per sweep for points that start far
from equilibrium, per-follower rows and an interval on the minimum gap."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest

from tests.helpers import assert_input_error, run_cli, run_main
from v2xsafety.errors import InputError
from v2xsafety.experiments.paper import case_scenario
from v2xsafety.experiments.platoon import simulate_platoon
from v2xsafety.experiments.summary import clopper_pearson, t_interval
from v2xsafety.experiments.sweep import (
    FOLLOWER_STATS,
    SWEEP_STATS,
    parse_axis,
    parse_tie,
    run_sweep,
    start_gap_error,
)
from v2xsafety.scenario import load_scenario

THREE = ["platoon.initial_speeds_kph=[80, 80, 80]", "platoon.start=equilibrium"]


def test_tied_axes_move_together_and_match_direct_runs():
    base = case_scenario("case2", ["controller.law=acc"])
    axis = parse_tie("cacc.time_gap_s=0.6,0.9", parse_axis("acc.time_gap_s=1.0,2.0"))
    assert axis.keys == ("acc.time_gap_s", "cacc.time_gap_s")
    res = run_sweep(base, [axis], schemes=("NC",), n_runs=3)
    assert res.columns["acc.time_gap_s"] == [1.0, 2.0]
    assert res.columns["cacc.time_gap_s"] == [0.6, 0.9]
    assert res.grid("min_gap_m_mean", "NC").shape == (2,)
    sc = base.replace(acc=base.section_params("acc").replace(time_gap_s=2.0),
                      cacc=base.section_params("cacc").replace(time_gap_s=0.9))
    direct = simulate_platoon(sc, scheme="NC", n_runs=3, n_trace=0)
    assert res.columns["min_gap_m_mean"][1] == pytest.approx(
        float(np.mean(direct.metrics["min_gap_m"][:, 1])), rel=1e-12)
    bare = parse_tie("cacc.time_gap_s", parse_axis("acc.time_gap_s=1,2"))
    assert bare.tied[0].values == (1.0, 2.0)
    with pytest.raises(InputError, match=r"has 3 values: tied to 'acc.time_gap_s' it needs 2"):
        parse_tie("cacc.time_gap_s=1:2:3", parse_axis("acc.time_gap_s=1,2"))
    eq = case_scenario("case2", THREE)
    with pytest.raises(InputError, match=r"initial_gaps_m has no effect .*platoon\.gap_factor"):
        run_sweep(eq, [parse_axis("platoon.initial_gaps_m=10,20")], n_runs=1)
    with pytest.raises(InputError, match="same key"):
        run_sweep(base, [axis, parse_axis("cacc.time_gap_s=1,2")], n_runs=1)


def test_far_from_equilibrium_is_said_once_per_sweep():
    """The paper's gaps (20 m CG, the slot is 10 m) are far from equilibrium, 12 m is not
    (20 % off, below the 50 % of FAR_GAP_FRACTION, and the law asks less than the ceiling);
    with ACC (a softer law than the paper's, which asks +4.3 m/s^2 from 2 m off its slot)
    the gap factor axis at 0.8-1.2 is not far, at 3 it is."""
    base = case_scenario("case2")
    far = run_sweep(base, [parse_axis("platoon.initial_gaps_m=12,20,40")], schemes=("NC",),
                    n_runs=1)  # fmt: skip
    assert far.equilibrium_warning is not None
    assert far.equilibrium_warning.startswith("2 of 3 sweep points start far")
    assert "platoon.start=equilibrium" in far.equilibrium_warning
    eq = case_scenario("case2", ["platoon.initial_speeds_kph=[80, 80]",
                                 "platoon.start=equilibrium", "controller.law=acc"])
    near = run_sweep(eq, [parse_axis("platoon.gap_factor=0.8,1,1.2")], schemes=("NC",), n_runs=1)
    assert near.equilibrium_warning is None
    one = run_sweep(eq, [parse_axis("platoon.gap_factor=1,3")], schemes=("NC",), n_runs=1)
    assert one.equilibrium_warning.startswith("1 of 2 sweep points")
    assert "200 % off" in one.equilibrium_warning
    # CACC: its sampled law asks little at t = 0, the gap criterion still sees the start
    cacc = load_scenario(None, ["controller.law=cacc", "platoon.initial_gaps_m=40"])
    assert start_gap_error(cacc)[1] > 0.5


def test_follower_rows_and_the_minimum_gap_interval():
    """Per follower: P(collision) with its Clopper-Pearson interval and the mean least gap
    with a Student-t interval, equal to what the runs give; the point's row is the worst
    follower's (a collision anywhere; the least gap of any follower)."""
    base = case_scenario("case2", [*THREE, "platoon.gap_factor=0.6"])
    res = run_sweep(base, [parse_axis("danger.lead_decel_mps2=4,8")], schemes=("NC",), n_runs=6)
    f = pd.DataFrame(res.followers)
    assert list(f.columns) == ["danger.lead_decel_mps2", "scheme", "vehicle", *FOLLOWER_STATS]
    assert len(f) == 2 * 2 and f["vehicle"].tolist() == [1, 2, 1, 2]
    sc = base.replace(danger=base.danger.replace(lead_decel_mps2=8.0))
    m = simulate_platoon(sc, scheme="NC", n_runs=6, n_trace=0).metrics
    for veh in (1, 2):
        row = f[(f["danger.lead_decel_mps2"] == 8.0) & (f["vehicle"] == veh)].iloc[0]
        k = int(m["collision"][:, veh].sum())
        assert row["collision_probability"] == k / 6
        assert (row["collision_probability_ci95_low"],
                row["collision_probability_ci95_high"]) == pytest.approx(clopper_pearson(k, 6))
        lo, hi = t_interval(m["min_gap_m"][:, veh])
        assert row["min_gap_m_ci95_low"] == pytest.approx(lo)
        assert row["min_gap_m_ci95_high"] == pytest.approx(hi)
        assert lo <= row["min_gap_m_mean"] <= hi
    worst = np.min(m["min_gap_m"][:, 1:], axis=1)
    c = res.columns
    assert c["min_gap_m_mean"][1] == pytest.approx(float(np.mean(worst)))
    assert (c["min_gap_m_ci95_low"][1], c["min_gap_m_ci95_high"][1]) == pytest.approx(
        t_interval(worst))
    assert c["collision_probability"][1] >= max(f["collision_probability"][2:])
    assert {"min_gap_m_ci95_low", "min_gap_m_ci95_high"} <= set(SWEEP_STATS)


def test_follower_rows_survive_a_resume(tmp_path):
    base = case_scenario("case2", THREE)
    axes = [parse_axis("platoon.gap_factor=0.8,1.2")]
    first = run_sweep(base, axes, schemes=("NC",), n_runs=2, parts_dir=tmp_path)
    again = run_sweep(base, axes, schemes=("NC",), n_runs=2, parts_dir=tmp_path)
    assert again.reused == 2 and again.computed == 0
    assert again.followers == first.followers and again.columns == first.columns


def test_sweep_cli_ties_warns_once_and_writes_the_follower_table(tmp_path):
    proc = run_cli(
        "sweep", "scenarios/case2.toml", "--param", "platoon.initial_gaps_m=30,40",
        "--param", "danger.lead_decel_mps2=4,6", "--tie", "comm.reaction_time_s=0.7,1.0",
        "--scheme", "NC", "--runs", "2", "--out", str(tmp_path),
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    warn = [line for line in proc.stderr.splitlines() if line.startswith("warning:")]
    assert len(warn) == 1 and "4 of 4 sweep points start far" in warn[0], proc.stderr
    assert "worst follower" in proc.stdout and "[" in proc.stdout
    df = pd.read_parquet(tmp_path / "sweep.parquet")
    assert df["comm.reaction_time_s"].tolist() == [0.7, 1.0, 0.7, 1.0]
    fol = pd.read_csv(tmp_path / "sweep_followers.csv")
    assert len(fol) == 4 and set(fol["vehicle"]) == {1}
    js = run_main("sweep", "scenarios/case2.toml", "--set", "platoon.initial_speeds_kph=[80,80]",
                 "--set", "platoon.start=equilibrium", "--set", "controller.law=acc",
                 "--param", "platoon.gap_factor=1,1.2",
                 "--scheme", "NC", "--runs", "2", "--json")  # fmt: skip
    out = json.loads(js.stdout)
    assert out["warnings"] == [] and len(out["followers"]) == 2
    assert "warning:" not in js.stderr
    early = run_main("sweep", "scenarios/case2.toml", "--tie", "comm.reaction_time_s=1,2")
    assert_input_error(early, "--tie", "before any --param")
    bad = run_main("sweep", "scenarios/case2.toml", "--param", "platoon.gap_factor=1,2")
    assert_input_error(bad, "platoon.gap_factor", "start")


def test_heat_map_marks_unresolved_cells_by_hatching_not_by_a_cross(monkeypatch, tmp_path):
    """A 0-of-20 cell (95 % interval [0, 0.168], straddling 0.01) is hatched and labelled
    "0/20"; a 20-of-20 cell ([0.832, 1]) is not hatched; no "x" marker is drawn (it read as a
    collision where none was seen)."""
    import matplotlib.pyplot as plt

    from v2xsafety.experiments.sweep import SweepResult
    from v2xsafety.plots import sweep as ps

    axes = (parse_axis("platoon.initial_gaps_m=10,20"), parse_axis("danger.lead_decel_mps2=3,5"))
    p = [0.0, 0.0, 1.0, 0.0]
    cols = {"platoon.initial_gaps_m": [10.0, 10.0, 20.0, 20.0],
            "danger.lead_decel_mps2": [3.0, 5.0, 3.0, 5.0], "scheme": ["NC"] * 4,
            "n_runs": [20] * 4, "collision_probability": p}  # fmt: skip
    lo_hi = [clopper_pearson(int(20 * q), 20) for q in p]
    cols["collision_probability_ci95_low"] = [lo for lo, _ in lo_hi]
    cols["collision_probability_ci95_high"] = [hi for _, hi in lo_hi]
    for st in ("max_slip_mean", "lateral_reserve_mean", "min_gap_m_mean"):
        cols[st] = [0.5] * 4
    figs = []
    monkeypatch.setattr(ps, "save_figure", lambda fig, path: figs.append(fig) or [])
    ps.sweep_figures(SweepResult(axes=axes, columns=cols), tmp_path)
    ax = figs[0].axes[0]
    hatched = [r for r in ax.patches if r.get_hatch()]
    assert len(hatched) == 3  # the three 0/20 cells
    assert sorted(t.get_text() for t in ax.texts) == ["0/20", "0/20", "0/20", "20/20"]
    assert not ax.collections[1:] or all(
        len(c.get_offsets()) == 0 for c in ax.collections[1:] if hasattr(c, "get_offsets"))
    for f in figs:
        plt.close(f)
