"""``v2xsafety sweep``: safety maps over a grid of scenario values, per scheme."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from v2xsafety.cli.common import (
    add_json_arg,
    add_scenario_args,
    emit,
    load_from_args,
    positive_int,
    scheme_arg,
    scheme_choices_text,
)


class _Tie(str):
    """A ``--tie`` value (kept in order among the ``--param`` values)."""


def _axes(specs: list[str]):
    """The sweep axes of ``--param`` and ``--tie`` values in command-line order."""
    from v2xsafety.errors import InputError
    from v2xsafety.experiments.sweep import parse_axis, parse_tie

    axes = []
    for text in specs:
        if isinstance(text, _Tie):
            if not axes:
                raise InputError(
                    f"--tie {str(text)!r} comes before any --param: it ties a key to the "
                    "--param before it"
                )
            axes[-1] = parse_tie(str(text), axes[-1])
        else:
            axes.append(parse_axis(text))
    return axes


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "sweep",
        help="collision probability and slip maps over a grid of scenario values",
        description=(
            "Sweep one or more scenario keys over a grid (--param section.key=start:stop:num, "
            "or section.key=v1,v2,...) and run --runs Monte Carlo runs per point and scheme. "
            "Writes DIR/sweep.csv and DIR/sweep.parquet (one row per point and scheme: "
            "collision probability, minimum gap, peak slip, ...), the base scenario "
            "DIR/scenario.toml and maps under DIR/figures/. Each point is written as soon as "
            "it is done to DIR/parts/<hash>.parquet; rerunning the same command after an "
            "interruption reads the finished points and runs only the rest. Rows are of the "
            "worst follower (a collision anywhere, the least minimum gap, with 95 % "
            "intervals); DIR/sweep_followers.csv and .parquet have one row per follower. "
            "--tie KEY=A:B:N moves a key with the --param before it (one grid dimension). "
            "Points that start far from the control law's equilibrium are reported in one "
            "line (sweep platoon.gap_factor with --set platoon.start=equilibrium instead). "
            "Example: v2xsafety sweep scenarios/case2.toml --param platoon.initial_gaps_m=10:40:7 "
            "--param danger.lead_decel_mps2=2:8:7 --out results/sweep"
        ),
    )
    add_scenario_args(p)
    p.add_argument(
        "--param",
        action="append",
        default=[],
        metavar="SECTION.KEY=A:B:N",
        help="swept key and its values (repeatable; the grid is the product)",
    )
    p.add_argument(
        "--tie",
        action="append",
        dest="param",
        type=_Tie,
        metavar="SECTION.KEY[=A:B:N]",
        help="a key that moves with the --param before it, value for value (same number of "
        "values; without =... the same values), e.g. --param acc.time_gap_s=0.8:2:5 --tie "
        "cacc.time_gap_s",
    )
    p.add_argument(
        "--scheme",
        type=scheme_arg,
        action="append",
        dest="schemes",
        help=f"scheme to run, one of {scheme_choices_text()} (repeatable; default: NC, V2I "
        "and SV2I)",
    )
    p.add_argument(
        "--runs", type=positive_int, default=50, help="Monte Carlo runs per point (default: 50)"
    )
    p.add_argument("--out", metavar="DIR", help="write the table, scenario and figures to DIR")
    p.add_argument(
        "--dask",
        metavar="ADDRESS",
        help="spread the points over a Dask scheduler at ADDRESS ('local' starts one)",
    )
    add_json_arg(p)
    p.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    """``v2xsafety sweep``: check the request, run the grid, write and print it."""
    base = load_from_args(args)
    txn, axes, schemes = _request(args, base)
    parts = txn.persistent_dir("parts") if txn is not None else None
    res = _run(args, base, axes, schemes, parts)
    _notes(res, parts)
    if txn is not None:
        _write(txn, base, res)
    if args.json:
        _print_json(args, res)
    else:
        _print_text(res)
    return 0


def _request(args: argparse.Namespace, base):
    """The checked request, before any work: the output directory (locked; its parts/
    kept across kills), the axes and the schemes; the sweep's cost noted."""
    from v2xsafety.comm.params import PAPER_SCHEMES
    from v2xsafety.errors import InputError
    from v2xsafety.experiments.sweep import check_dask_address

    txn = None
    if args.out is not None:  # checked and locked before any work; parts/ kept across kills
        from v2xsafety.outdir import open_output

        txn = open_output(args.out, "--out", seed=base.sim.seed, persistent=("parts",))
    if not args.param:
        raise InputError("--param is missing: give at least one section.key=start:stop:num")
    axes = _axes(args.param)
    schemes = tuple(dict.fromkeys(args.schemes or PAPER_SCHEMES))
    if args.dask is not None:
        check_dask_address(args.dask)  # malformed: refused before any work
    from v2xsafety.cost import check_sweep_jobs, note_time, run_seconds

    n_jobs = check_sweep_jobs([len(a.values) for a in axes], len(schemes), args.runs, base)
    note_time(f"the sweep ({n_jobs} jobs of --runs {args.runs})",
              n_jobs * run_seconds(base, args.runs))  # fmt: skip
    return txn, axes, schemes


def _run(args: argparse.Namespace, base, axes, schemes, parts):
    """The sweep itself (:func:`~v2xsafety.experiments.sweep.run_sweep`), with a progress
    bar; a local Dask cluster's workers get ``--plugin`` through the environment."""
    from v2xsafety.experiments.sweep import run_sweep
    from v2xsafety.progress import progress

    def bar(it, total, initial):
        return progress(it, total=total + initial, initial=initial, label="sweep",
                        unit="point", json=args.json)  # fmt: skip

    if args.dask == "local" and getattr(args, "plugin", None):
        # the local cluster's workers inherit the environment: hand them --plugin too
        import os

        from v2xsafety.plugins import ENV_VAR

        specs = [str(Path(p).resolve()) if p.endswith(".py") else p for p in args.plugin]
        os.environ[ENV_VAR] = ",".join(filter(None, [os.environ.get(ENV_VAR, ""), *specs]))
    from v2xsafety.plugins import load_plugins  # each worker loads the user's parts

    return run_sweep(base, axes, schemes=schemes, n_runs=args.runs, dask_address=args.dask,
                     progress=bar, parts_dir=parts, worker_setup=load_plugins)  # fmt: skip


def _notes(res, parts) -> None:
    """On stderr: parts left alone or reused, and the sweep's one equilibrium warning."""
    if res.stale_parts:
        print(
            f"note: {len(res.stale_parts)} part(s) in {parts} belong to other configurations "
            "(another grid, scheme, run count, seed or version); left alone and not read",
            file=sys.stderr,
        )
    if res.reused:
        print(f"note: {res.reused} of {res.reused + res.computed} point(s) read from finished "
              f"parts in {parts}", file=sys.stderr)  # fmt: skip
    if res.equilibrium_warning is not None:  # once per sweep, in its summary
        print(f"warning: {res.equilibrium_warning}", file=sys.stderr)


def _write(txn, base, res) -> None:
    """The tables (CSV and Parquet), the scenario and the figures, in one transaction."""
    from v2xsafety.io import write_table
    from v2xsafety.plots.sweep import sweep_figures
    from v2xsafety.scenario import dump_scenario, write_scenario

    with txn as out:
        write_table(out / "sweep.csv", res.columns)
        write_table(out / "sweep.parquet", res.columns, {"scenario": dump_scenario(base)})
        write_table(out / "sweep_followers.csv", res.followers)
        write_table(out / "sweep_followers.parquet", res.followers,
                    {"scenario": dump_scenario(base)})  # fmt: skip
        write_scenario(base, out / "scenario.toml")
        sweep_figures(res, out / "figures")


def _print_json(args: argparse.Namespace, res) -> None:
    n = len(res.columns["scheme"])
    nf = len(res.followers["scheme"])
    emit(args, {
        "points": [{k: v[i] for k, v in res.columns.items()} for i in range(n)],
        "followers": [{k: v[i] for k, v in res.followers.items()} for i in range(nf)],
        "warnings": [res.equilibrium_warning] if res.equilibrium_warning else [],
    })  # fmt: skip


def _print_text(res) -> None:
    """The worst follower of each point, one line per point and scheme."""
    keys = [k for a in res.axes for k in a.keys]
    widths = [max(12, len(k)) for k in keys]
    print("worst follower per point: P(collision anywhere) and the least minimum gap "
          "[m], 95 % intervals in brackets (per follower: --json or --out)")  # fmt: skip
    print(
        "  ".join(f"{k:>{w}}" for k, w in zip(keys, widths, strict=True))
        + f"  {'scheme':<5} {'P(coll) [95 %]':>20} {'min_gap [95 %]':>24} {'slip':>6} "
        f"{'lateral':>7}"
    )
    for i in range(len(res.columns["scheme"])):
        c = res.columns
        p_ci = _ci(c["collision_probability_ci95_low"][i],
                   c["collision_probability_ci95_high"][i], 3)  # fmt: skip
        g_ci = _ci(c["min_gap_m_ci95_low"][i], c["min_gap_m_ci95_high"][i], 2)
        print(
            "  ".join(f"{c[k][i]:{w}.4g}" for k, w in zip(keys, widths, strict=True))
            + f"  {c['scheme'][i]:<5} {c['collision_probability'][i]:6.3f} {p_ci:>13} "
            f"{_num(c['min_gap_m_mean'][i], 2):>8} {g_ci:>15} "
            f"{_num(c['max_slip_mean'][i], 3):>6} {_num(c['lateral_reserve_mean'][i], 3):>7}"
        )


def _num(v, digits: int) -> str:
    """A statistic for the text table (``-`` where none)."""
    return "-" if v is None else f"{v:.{digits}f}"


def _ci(lo, hi, digits: int) -> str:
    """An interval ``[lo, hi]`` for the text table (``-`` where none)."""
    if lo is None or hi is None:
        return "-"
    return f"[{lo:.{digits}f}, {hi:.{digits}f}]"
