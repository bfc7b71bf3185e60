"""``run --figure DIR`` (issue 24, item 8): every vehicle over time, the warning marked."""

from __future__ import annotations

import json

from tests.helpers import assert_input_error, run_cli, run_main

P5 = "scenarios/platoon5.toml"


def test_run_figure_writes_png_and_pdf_through_the_output_transaction(tmp_path):
    d = tmp_path / "fig"
    proc = run_cli("run", P5, "--scheme", "V2I", "--runs", "3", "--summary-only", "--figure",
                   str(d))  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    assert f"figure: {d / 'run.png'}, {d / 'run.pdf'}" in proc.stdout
    for name in ("run.png", "run.pdf"):
        assert (d / name).stat().st_size > 10_000
    assert (d / "manifest.json").exists() and not list(tmp_path.glob(".*"))
    first = (d / "run.png").read_bytes()
    js = run_main("run", P5, "--scheme", "V2I", "--runs", "3", "--json", "--figure", str(d))
    assert js.returncode == 0, js.stderr
    out = json.loads(js.stdout)
    assert out["figure"] == [str(d / "run.png"), str(d / "run.pdf")]
    assert (d / "run.png").read_bytes() == first  # the same run gives the same bytes


def test_an_unwritable_figure_directory_fails_before_the_work():
    assert_input_error(run_main("run", P5, "--figure", "/proc/v2xsafety-no/such"),
                       "--figure", "cannot be written")  # fmt: skip


def test_the_figure_marks_each_received_warning(tmp_path):
    """One marker per warned follower on each of the three panels, none for the others."""
    import matplotlib

    matplotlib.use("Agg")
    import v2xsafety.plots.run as pr
    from v2xsafety.experiments import simulate_platoon
    from v2xsafety.scenario import load_scenario

    sc = load_scenario(P5, ["comm.scheme=V2I", "comm.penetration=0.5"])
    res = simulate_platoon(sc, n_runs=1, n_trace=1, warn=False)
    warned = int(res.extras["warned"][0].sum())
    seen = []
    real_save = pr.save_figure

    def spy(fig, stem):
        marks = [ln for ax in fig.axes for ln in ax.get_lines()
                 if ln.get_marker() == "v" and len(ln.get_xdata()) == 1]  # fmt: skip
        seen.append(len(marks))
        return real_save(fig, stem)

    pr.save_figure = spy
    try:
        files = pr.run_figure(res, tmp_path)
    finally:
        pr.save_figure = real_save
    assert seen == [3 * warned] and [f.name for f in files] == ["run.png", "run.pdf"]
