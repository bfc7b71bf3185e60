"""``v2xsafety reproduce``: the paper's two cases under NC, V2I and SV2I, end to end."""

from __future__ import annotations

import argparse
import math

from v2xsafety.cli.common import add_json_arg, emit, nonneg_int, positive_int


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "reproduce",
        help="reproduce the paper's Case 1 and Case 2 under NC, V2I and SV2I",
        description=(
            "Run both cases of the paper (Sec. 5: lead 80 / follower 95 km/h and 85 / 110 km/h) "
            "under NC, V2I and SV2I. Writes DIR/metrics.csv and DIR/metrics.parquet (one row per "
            "case and scheme: the representative run 0 of the seed), DIR/montecarlo.csv/.parquet "
            "(statistics over --runs random draws of the warning delay, P(collision) with its "
            "Clopper-Pearson 95 % interval), the paper's figures as "
            "PNG and PDF under DIR/figures/, the traces as Parquet under DIR/traces/ and the "
            "resolved scenarios under DIR/scenarios/, then prints a summary table."
        ),
    )
    p.add_argument(
        "--out",
        default="results/paper",
        metavar="DIR",
        help="output directory (default: results/paper)",
    )
    p.add_argument(
        "--seed",
        type=nonneg_int,
        default=None,
        help="seed of every random draw (default: sim.seed of the cases, 0)",
    )
    p.add_argument(
        "--runs",
        type=positive_int,
        default=200,
        help="Monte Carlo runs per case and scheme (default: 200)",
    )
    p.add_argument(
        "--set", dest="overrides", action="append", default=[], metavar="SECTION.KEY=VALUE",
        help="override a value in both cases (repeatable), e.g. --set tyre.surface=wet",
    )  # fmt: skip
    p.add_argument("--no-figures", action="store_true", help="skip the figures")
    add_json_arg(p)
    p.set_defaults(handler=run)


def _table(res) -> str:
    head = (
        f"{'case':<6} {'scheme':<5} {'delay':>7} {'coll':>5} {'t_coll':>6} {'t_cross':>7} "
        f"{'min_gap':>8} "
        f"{'slip_f':>7} {'slip_r':>7} {'lat':>5} {'decel':>6} {'req':>6} {'abs_s':>6} | "
        f"{'P(coll) [95 % CI]':>21} {'slip_f':>7} {'slip_r':>7} {'lat':>5}"
    )
    lines = [
        f"{'representative run (run 0)':<{head.index('|')}}| Monte Carlo means",
        head,
        "-" * len(head),
    ]
    for k in range(len(res.rows["case"])):
        r = {c: v[k] for c, v in res.rows.items()}
        m = {c: v[k] for c, v in res.mc_rows.items()}
        tc = f"{r['collision_time_s']:.2f}" if r["collision"] else "-"
        tx = f"{r['crossing_time_s']:.2f}" if math.isfinite(r["crossing_time_s"]) else "-"
        coll = "yes" if r["collision"] else "no"
        lat = min(r["lateral_reserve_front"], r["lateral_reserve_rear"])
        lat_mc = min(m["lateral_reserve_front_mean"], m["lateral_reserve_rear_mean"])
        lines.append(
            f"{r['case']:<6} {r['scheme']:<5} {r['warning_delay_s']:7.3f} {coll:>5} "
            f"{tc:>6} {tx:>7} {r['min_gap_m']:8.2f} {100 * r['max_slip_front']:6.1f}% "
            f"{100 * r['max_slip_rear']:6.1f}% {100 * lat:4.0f}% {r['max_decel_mps2']:6.2f} "
            f"{r['max_requested_decel_mps2']:6.2f} {r['abs_active_s']:6.2f} | "
            f"{m['collision_probability']:5.3f} [{m['collision_probability_ci95_low']:5.3f}, "
            f"{m['collision_probability_ci95_high']:5.3f}] {100 * m['max_slip_front_mean']:6.1f}% "
            f"{100 * m['max_slip_rear_mean']:6.1f}% {100 * lat_mc:4.0f}%"
        )
    lines.append(
        "delay [s]; t_coll: bumpers touch, t_cross: the CG position trajectories cross [s]; "
        "min_gap [m] bumper to bumper; lat: lateral grip left on the weaker axle at its peak "
        "slip (docs/model.md eq. 1.13; Monte Carlo: the smaller of the two axles' means); "
        "decel and req(uested) [m/s^2]; P(coll) of the first follower with its "
        "Clopper-Pearson (exact) 95 % interval"
    )
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:
    from v2xsafety.cost import check_reproduce
    from v2xsafety.experiments.paper import CASES, case_scenario, reproduce
    from v2xsafety.outdir import open_output
    from v2xsafety.scenario import load_scenario

    draw = None  # the figures' drawer is wired here, at the top (docs/model.md, layers)
    if not args.no_figures:
        from v2xsafety.plots.figures import paper_figures as draw

    load_scenario(None, args.overrides)  # validate the overrides before any work
    check_reproduce([case_scenario(c, args.overrides) for c in CASES], args.runs)
    txn = open_output(args.out, "--out", seed=args.seed)  # checked and locked before any work
    with txn as stage:  # written into the staging directory, swapped in at the end
        res = reproduce(
            stage,
            seed=args.seed,
            n_mc=args.runs,
            overrides=args.overrides,
            figures=draw,
            show_progress=False if args.json else None,
        )
        txn.seed = res.results[("case1", "NC")].scenario.sim.seed
    if args.json:
        rows = [{c: v[k] for c, v in res.rows.items()} for k in range(len(res.rows["case"]))]
        mc = [{c: v[k] for c, v in res.mc_rows.items()} for k in range(len(res.mc_rows["case"]))]
        emit(
            args,
            {
                "out": str(args.out),
                "seed": res.results[("case1", "NC")].scenario.sim.seed,
                "runs": args.runs,
                "metrics": rows,
                "montecarlo": mc,
            },
        )
    else:
        print(_table(res))
        print(
            f"outputs in {args.out}/ (metrics.csv, montecarlo.csv, figures/, traces/, scenarios/)"
        )
    return 0
