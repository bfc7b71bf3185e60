"""``v2xsafety tune``: add-on gains under a slip limit, analytic and by simulation."""

from __future__ import annotations

import argparse
import sys

from v2xsafety.cli.common import (
    add_json_arg,
    add_scenario_args,
    bounded_float,
    bounded_int,
    emit,
    load_from_args,
    scheme_arg,
    scheme_choices_text,
)

_slip = bounded_float(0.0, 1.0, lo_open=True, hi_open=True)
_gap = bounded_float(0.0, 1000.0, unit="m")
_gain = bounded_float(0.0, 100.0, lo_open=True)


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "tune",
        help="tune Delta c^p, Delta c^v for a slip limit (analytic and simulated)",
        description=(
            "Find the add-on gains Delta c^p, Delta c^v (in consensus.gain_unit) that maximise "
            "the first follower's minimum bumper gap subject to simulated peak slip <= "
            "--max-slip (front and rear axles), no collision and, with --final-gap, a standstill "
            "gap >= P: a grid over [0, --max-gain]^2 in one batched simulation, each point on "
            "several warning-delay draws, zoomed once, verified on 16 runs. Also prints the "
            "analytic answer of the Sec. 4 model and the difference. Instead of a slip limit, "
            "--min-lateral-reserve R asks that each axle keep at least the share R of its "
            "cornering force (docs/model.md eq. 1.13 at tyre.reserve_slip_angle_deg of the "
            "first follower, vehicle 1), "
            "converted to the slip limit it implies. Exit status 0: feasible; "
            "1: no gains meet the limits (the best-effort gains are still printed, the reason "
            "on stderr); 2: bad input."
        ),
    )
    add_scenario_args(p)
    limit = p.add_mutually_exclusive_group(required=True)
    limit.add_argument("--max-slip", type=_slip, metavar="K", help="slip limit in (0, 1)")
    limit.add_argument(
        "--min-lateral-reserve",
        type=_slip,
        metavar="R",
        help="least share of the cornering force each axle keeps, in (0, 1); sets the slip limit",
    )
    p.add_argument("--final-gap", type=_gap, metavar="P", help="required standstill gap [m]")
    p.add_argument(
        "--scheme",
        type=scheme_arg,
        default="SV2I",
        help=f"{scheme_choices_text()} (any case; default: SV2I)",
    )
    p.add_argument(
        "--grid", type=bounded_int(2, 101), default=15, help="grid points per axis, 2 to 101"
    )
    p.add_argument("--max-gain", type=_gain, default=1.5, help="upper end of the gain grid")
    add_json_arg(p)
    p.set_defaults(handler=run)


def _text(d) -> str:
    a = d["analytic"]
    why = ""
    if "lateral_reserve_limit" in d:
        why = f" (lateral reserve >= {d['lateral_reserve_limit']:g})"
    lines = [
        f"{d['scheme']}: {'feasible' if d['feasible'] else 'INFEASIBLE'} for peak slip <= "
        f"{d['max_slip_limit']:.4g}{why}",
        f"simulated: delta_cp = {d['delta_cp']:.4g}, delta_cv = {d['delta_cv']:.4g} -> "
        f"max_slip {d['max_slip']:.4f}, collision {d['collision']}, min_gap {d['min_gap_m']:.3f} m"
        f" (worst of {d['verify_worst']['runs']} runs: slip {d['verify_worst']['max_slip']:.4f}, "
        f"min_gap {d['verify_worst']['min_gap_m']:.3f} m)",
        f"analytic:  delta_cp = {a['delta_cp']:.4g}, delta_cv = {a['delta_cv']:.4g} "
        f"(decel limit {a['decel_limit_mps2']:.3f} m/s^2, predicted gap "
        f"{a['predicted_final_gap_m']:.3f} m)",
        f"difference simulated - analytic: delta_cp {d['difference']['delta_cp']:+.4g}, "
        f"delta_cv {d['difference']['delta_cv']:+.4g}; {d['n_simulated']} runs in "
        f"{d['elapsed_s']:.1f} s",
    ]
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:
    from v2xsafety.analysis.tuning import simulate_tune
    from v2xsafety.errors import InputError

    if args.grid < 2:
        raise InputError(f"--grid = {args.grid} is out of range: allowed an integer >= 2")
    sc = load_from_args(args)
    max_slip = args.max_slip
    if args.min_lateral_reserve is not None:
        from v2xsafety.vehicle.combined_slip import slip_for_reserve

        try:
            max_slip = slip_for_reserve(args.min_lateral_reserve, sc.vehicle_sections(1).tyre)
        except InputError as exc:
            raise InputError(f"--min-lateral-reserve: {exc}") from None
    res = simulate_tune(
        sc, args.scheme, max_slip, args.final_gap, n_grid=args.grid, max_gain=args.max_gain
    )
    d = res.to_dict()
    if args.min_lateral_reserve is not None:
        d["lateral_reserve_limit"] = args.min_lateral_reserve
    emit(args, d, _text)
    if not res.feasible:
        print(res.message, file=sys.stderr)
        return 1
    return 0
