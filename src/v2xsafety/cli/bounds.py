"""``v2xsafety bounds``: Sec. 4 bounds per scheme; the bound-vs-simulation figure."""

from __future__ import annotations

import argparse

from v2xsafety.cli.common import (
    add_json_arg,
    add_scenario_args,
    bounded_int,
    emit,
    load_from_args,
    nonneg_int,
    scheme_arg,
    scheme_choices_text,
)

KEYS = ("r_steps", "max_decel_mps2", "max_slip", "tyre_limited_decel_mps2",
        "final_distance_bound_m", "required_decel_mps2")  # fmt: skip


def road_warnings(schemes: dict) -> list[str]:
    """One line per scheme whose eq. (max_decel) deceleration the road cannot give.

    Sec. 4 takes the tyre as linear (C kappa); where the consistent deceleration a* is
    above what the scenario's tyre curve gives at the slip limit kappa_bar
    (``tyre_limited_decel_mps2``) the linear slip and the final-distance estimate are not
    this road's (on ice a* = 9.4 m/s^2 against 0.65 m/s^2, a "slip" of 1.2): say so.
    """
    out = []
    for s, b in schemes.items():
        if b["max_decel_mps2"] > b["tyre_limited_decel_mps2"]:
            out.append(
                f"{s}: max_decel_mps2 = {b['max_decel_mps2']:.4g} m/s^2 is more than the "
                f"tyres give at kappa_bar on this road ({b['tyre_limited_decel_mps2']:.4g} "
                "m/s^2): Sec. 4's linear tyre does not hold here, so max_slip and "
                "final_distance_bound_m are not this road's (simulate it: run, budget)"
            )
    return out


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "bounds",
        help=f"Sec. 4 bounds per scheme ({scheme_choices_text()}); --figure: bound against "
        "simulation",
        description=(
            "Evaluate the paper's Sec. 4 formulas for the first follower of SCENARIO.toml under "
            "every registered scheme (NC, V2I, SV2I and any a plugin adds; --scheme to choose): "
            "r_steps, max_decel_mps2 and max_slip (eq. max_decel, kappa_max), "
            "final_distance_bound_m (corrected eq. final_relative_distance, bumper to bumper, "
            "under analysis.max_slip; an estimate of the standstill gap, not a guaranteed "
            "bound: see docs/model.md section 5) and required_decel_mps2 (corrected eq. "
            "max_accel for analysis.final_gap_m); the literal forms are reported as "
            "*_literal. r comes from the scheme's closed-form delay (NC: RT; V2I: tau_ul + "
            "E[tau_q] + tau_dl; SV2I: tau_ul + E[tau_f] + tau_dl) or, for a model without one, "
            "the median of 20000 sampled first-follower delays (delay_statistic; their p99 as "
            "delay_p99_s). With --figure DIR, also simulate SCENARIO (once under NC, with 16 "
            "delay draws under the others) and --random random scenarios around it (among NC, "
            "V2I, SV2I), and write DIR/bound_vs_simulation.png/.pdf and "
            "DIR/bound_vs_simulation.csv."
        ),
    )
    add_scenario_args(p)
    p.add_argument(
        "--scheme",
        type=scheme_arg,
        action="append",
        dest="schemes",
        help=f"scheme to evaluate, one of {scheme_choices_text()} (repeatable; default: all)",
    )
    p.add_argument("--figure", metavar="DIR", help="write the bound-vs-simulation figure to DIR")
    p.add_argument(
        "--random",
        type=bounded_int(0, 10_000),
        default=60,
        help="random scenarios in the figure (default: 60)",
    )
    p.add_argument("--seed", type=nonneg_int, default=0, help="seed of the random scenarios")
    add_json_arg(p)
    p.set_defaults(handler=run)


def _text(res) -> str:
    lines = [f"{'scheme':<6} " + " ".join(f"{k:>24}" for k in KEYS)]
    for s, b in res["schemes"].items():
        lines.append(f"{s:<6} " + " ".join(f"{b[k]:>24.4g}" for k in KEYS))
    for s, b in res["schemes"].items():
        if b["delay_p99_s"] is not None:
            lines.append(
                f"{s}: delay_s = {b['delay_s']:.4g} s is the {b['delay_statistic']} "
                f"(p99 {b['delay_p99_s']:.4g} s)"
            )
    lines += [f"warning: {w}" for w in res.get("warnings", [])]
    lines.append(
        f"kappa_bar = {res['max_slip_limit']:g}, p_f = {res['final_gap_m']:g} m (bumper to "
        "bumper); corrected forms (docs/model.md section 5); the final distance is an "
        "estimate, not a guaranteed bound; literal forms with --json"
    )
    if "figure" in res:
        lines.append("figure: " + ", ".join(res["figure"]["files"]))
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:
    from v2xsafety.analysis.bounds import scenario_bounds

    sc = load_from_args(args)
    if args.figure is not None:  # checked and locked before any work; written at the end
        from v2xsafety.outdir import open_output

        txn = open_output(args.figure, "--figure", seed=args.seed)
    b = scenario_bounds(sc, args.schemes)
    out = {
        "scenario": sc.name,
        "max_slip_limit": sc.analysis.max_slip,
        "final_gap_m": sc.analysis.final_gap_m,
        "schemes": b,
    }
    out["warnings"] = road_warnings(b)
    out.update(b)  # keys NC, V2I, SV2I (and any other scheme's) at the top level as well
    if args.figure is not None:
        from v2xsafety.analysis.validation import bound_vs_simulation
        from v2xsafety.io import write_table
        from v2xsafety.plots.validation import bound_figure

        res = bound_vs_simulation(
            {sc.name: sc}, n_random=args.random, seed=args.seed, schemes=tuple(b)
        )
        with txn as fig_dir:
            files = bound_figure(res, fig_dir)
            files.append(write_table(fig_dir / "bound_vs_simulation.csv", res["rows"]))
        out["figure"] = {"files": [str(txn.final(f)) for f in files], "summary": res["summary"]}
    emit(args, out, _text)
    return 0
