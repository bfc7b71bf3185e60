"""``v2xsafety budget``: the critical warning delay of each follower, per scheme its odds."""

from __future__ import annotations

import argparse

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
_tol = bounded_float(0.0, 10.0, lo_open=True, unit="s")
_max_delay = bounded_float(0.0, 36000.0, lo_open=True, unit="s")

STEP_NOTE = (
    "the controller acts on a warning at step r = ceil(delay / T_s), so the outcome is a step "
    "function of the delay: each budget is r T_s, the largest delay of the last safe step"
)


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "budget",
        help="latency budget: the largest warning delay each follower survives, and how often "
        "each scheme exceeds it",
        description=_description(),
    )
    add_scenario_args(p)
    _add_options(p)
    add_json_arg(p)
    p.set_defaults(handler=run)


def _description() -> str:
    """The command's ``--help`` text (it names the schemes registered when it is built)."""
    return (
        "Find, for each follower of SCENARIO.toml, critical_delay_s: the largest warning "
        "delay (counted from the lead's detection) for which it still stops without "
        "collision, and with --max-slip K critical_delay_slip_s: the largest for which its "
        "peak slip (max of front and rear) also stays at or below K. The budget isolates "
        "the delay: every follower is warned at the same delay (the broadcast), set "
        "directly by a private probe model, with a base station in range, a perfect "
        "handover, no loss, full penetration and a fixed reaction time "
        "(comm.reaction_time_s) for the drivers' own fallback; found by batched bisection "
        "on the simulator to --tol-s. The outcome is a step function of the delay (the "
        "controller step T_s); monotonicity on the scanned delays is checked and reported. "
        "Then, per scheme (default: every registered scheme with a warning, and the "
        "scenario's comm.scheme; --scheme to "
        f"choose among {scheme_choices_text()}), p_exceed: the probability that its delay "
        "exceeds each follower's budget, in closed form for V2I (stationary M/M/1), SV2I "
        "(uniform slice) and NC (reaction time), else from --samples draws with a "
        "Clopper-Pearson 95 % interval; and p_fail: the probability that each follower "
        "fails under the scenario as given (its loss, penetration, range, handover), split "
        "by cause: the delay beyond the budget, a lost warning, an uninformed (unequipped "
        "or out-of-range) follower. The law, vehicles and delivery models analysed are the "
        "scenario's; a law that does not respond to the road-side warning is refused. "
        "With --figure DIR, write DIR/latency_budget.png/"
        ".pdf (minimum gap and peak slip against the delay, the budget marked) and .csv."
    )


def _add_options(p: argparse.ArgumentParser) -> None:
    """The options of ``budget`` beyond the scenario's and ``--json``."""
    p.add_argument(
        "--max-slip",
        type=_slip,
        metavar="K",
        help="peak slip limit in (0, 1), front and rear axles: adds critical_delay_slip_s",
    )
    p.add_argument(
        "--scheme",
        type=scheme_arg,
        action="append",
        dest="schemes",
        metavar="S",
        help=f"scheme whose delay is compared with the budget, one of {scheme_choices_text()} "
        "(repeatable; default: every one with a warning)",
    )
    p.add_argument(
        "--tol-s",
        type=_tol,
        default=1e-3,
        metavar="T",
        help="tolerance of the critical delay in (0, 10] s (default 0.001; below the "
        "controller step the budget is exact at step resolution)",
    )
    p.add_argument(
        "--max-delay-s",
        type=_max_delay,
        default=None,
        metavar="D",
        help="upper end of the scanned delays [s] (default: sim.horizon_s)",
    )
    p.add_argument(
        "--samples",
        type=bounded_int(1, 50_000_000),
        default=100_000,
        metavar="N",
        help="delay draws per scheme for the empirical tail (and the closed form's check), "
        "1 to 5e7 (default 100000)",
    )
    p.add_argument(
        "--runs",
        type=bounded_int(1, 100_000),
        default=2000,
        metavar="N",
        help="Monte Carlo runs per scheme and cause for p_fail, 1 to 1e5 (default 2000; one "
        "batch when the scenario drops no warning)",
    )
    p.add_argument("--figure", metavar="DIR", help="write the delay-outcome figure to DIR")


def _ms(x) -> str:
    return "-" if x is None else f"{1e3 * x:.0f} ms"


def _p(x: float) -> str:
    return "0" if x == 0.0 else f"{x:.2g}"


def _summary(out) -> str:
    """One sentence: the tightest follower's budget and each scheme's odds of missing it."""
    rows = out["followers"]
    name = out["scenario"]
    crit = [(r["critical_delay_s"], r["vehicle"]) for r in rows if r["critical_delay_s"]]
    if any(r["first_unsafe_s"] == 0.0 for r in rows):
        v = next(r["vehicle"] for r in rows if r["first_unsafe_s"] == 0.0)
        return (
            f"{name}: follower {v} collides even with a warning at the detection (delay 0): "
            "no warning delay is safe"
        )
    if not crit:
        return (
            f"{name}: no collision at any scanned delay up to {_ms(out['max_delay_s'])}: the "
            "warning's delay does not decide the outcome here"
        )
    b, v = min(crit)
    which = f" (follower {v})" if len(rows) > 1 else ""
    parts = [
        f"{s} exceeds it with probability {_p(r['p_exceed'][v - 1])} ({r['method']})"
        for s, r in out["schemes"].items()
    ]
    text = f"{name} needs the warning within {_ms(b)}{which}; " + "; ".join(parts)
    causes = [
        f"{s} {_p(r['p_fail'][v - 1])} (delay {_p(r['p_fail_delay'][v - 1])}, lost "
        f"{_p(r['p_fail_lost'][v - 1])}, uninformed {_p(r['p_fail_uninformed'][v - 1])})"
        for s, r in out["schemes"].items()
        if any(r["p_fail_lost"]) or any(r["p_fail_uninformed"])
    ]
    if causes:
        text += "; with the scenario's loss, penetration and coverage it fails with probability "
        text += ", ".join(causes)
    crit_k = [
        (r["critical_delay_slip_s"], r["vehicle"]) for r in rows if r.get("critical_delay_slip_s")
    ]
    zero = [r["vehicle"] for r in rows if r.get("first_unsafe_slip_s") == 0.0]
    if out["max_slip_limit"] is not None and zero:
        text += (
            f"; follower {zero[0]} exceeds the peak slip of {100 * out['max_slip_limit']:g} % "
            "even with a warning at the detection"
        )
    elif out["max_slip_limit"] is not None and crit_k:
        bk, vk = min(crit_k)
        odds = ", ".join(f"{s} {_p(r['p_exceed_slip'][vk - 1])}" for s, r in out["schemes"].items())
        which = f" (follower {vk})" if len(rows) > 1 else ""
        text += (
            f"; to keep the peak slip at or below {100 * out['max_slip_limit']:g} % within "
            f"{_ms(bk)}{which}, exceeded with probability {odds}"
        )
    return text


def _crit_text(crit, first_unsafe, safe_up_to) -> str:
    if crit is None and first_unsafe is None:
        return f">= {_ms(safe_up_to)}"  # safe at every scanned delay
    return "none" if crit is None else _ms(crit)  # none: unsafe even at delay 0


def _step(r) -> str:
    return "-" if r is None else str(r)


def _budget_lines(out, slip: bool) -> list[str]:
    """One line per follower: its budget (and the slip-limited one), step, monotonicity."""
    head = f"{'vehicle':>7} {'critical delay':>15} {'step r':>7} {'monotone':>9}"
    if slip:
        head += f" {'slip-limited':>13} {'step r':>7} {'monotone':>9}"
    lines = [head]
    for r in out["followers"]:
        crit = _crit_text(r["critical_delay_s"], r["first_unsafe_s"], r["safe_up_to_s"])
        line = f"{r['vehicle']:>7} {crit:>15} {_step(r['critical_step']):>7} "
        line += f"{str(r['monotone']).lower():>9}"
        if slip:
            crit = _crit_text(
                r["critical_delay_slip_s"], r["first_unsafe_slip_s"], r["safe_up_to_slip_s"]
            )
            line += f" {crit:>13} {_step(r['critical_step_slip']):>7} "
            line += f"{str(r['monotone_slip']).lower():>9}"
        lines.append(line)
    if any("none" in ln for ln in lines[1:]):
        lines.append("none: unsafe even when warned at the detection (delay 0)")
    return lines


def _exceed_lines(out, slip: bool) -> list[str]:
    """Per scheme: the probability that its delay exceeds each follower's budget."""
    lines = [f"{'scheme':<8} {'method':<12} p_exceed per follower [95 % interval of draws]"]
    for s, r in out["schemes"].items():
        pairs = zip(r["p_exceed"], r["ci95"], strict=True)
        vals = ", ".join(f"{_p(p)} [{_p(lo)}, {_p(hi)}]" for p, (lo, hi) in pairs)
        line = f"{s:<8} {r['method']:<12} {vals}"
        if slip:
            line += "; slip-limited: " + ", ".join(_p(p) for p in r["p_exceed_slip"])
        lines.append(line)
    return lines


def _causes(total, delay, lost, uninformed) -> str:
    return ", ".join(
        f"{_p(t)} = {_p(d)} + {_p(lo)} + {_p(u)}"
        for t, d, lo, u in zip(total, delay, lost, uninformed, strict=True)
    )


def _failure_lines(out, slip: bool) -> list[str]:
    """Per scheme: P(failure) per follower, split by cause."""
    lines = [
        f"P(failure) per follower under the scenario as given, from {out['runs']} runs: "
        "total = delay beyond the budget + lost warnings + uninformed followers"
    ]
    for s, r in out["schemes"].items():
        lines.append(f"{s:<8} " + _causes(r["p_fail"], r["p_fail_delay"], r["p_fail_lost"],
                                          r["p_fail_uninformed"]))  # fmt: skip
        if slip:
            vals = _causes(r["p_fail_slip"], r["p_fail_delay_slip"], r["p_fail_lost_slip"],
                           r["p_fail_uninformed_slip"])  # fmt: skip
            lines.append(f"{'':<8} slip-limited: {vals}")
    return lines


def _text(out) -> str:
    slip = out["max_slip_limit"] is not None
    lines = [*_budget_lines(out, slip), "", *_exceed_lines(out, slip), "",
             *_failure_lines(out, slip), "", out["summary"]]  # fmt: skip
    lines.append(
        f"tolerance {1e3 * out['tolerance_s']:g} ms, controller step T_s = "
        f"{1e3 * out['sample_time_s']:g} ms: {STEP_NOTE}; {out['scanned_delays']} delays in "
        f"{out['batches']} batch{'es' if out['batches'] != 1 else ''}; p_exceed from "
        f"{out['n_samples']} draws where empirical"
    )
    for n in out["notes"]:
        lines.append(f"note: {n}")
    if "figure" in out:
        lines.append("figure: " + ", ".join(out["figure"]))
    return "\n".join(lines)


def _schemes(args: argparse.Namespace, sc) -> list[str]:
    """``--scheme`` (in order, once each), else every scheme with a warning and the
    scenario's own."""
    from v2xsafety.analysis.exceedance import warning_schemes

    schemes = list(dict.fromkeys(args.schemes)) if args.schemes else list(warning_schemes(sc.comm))
    if not args.schemes and sc.comm.scheme not in schemes:
        schemes.append(sc.comm.scheme)  # the scenario's own delivery model, always analysed
    return schemes


def _follower_rows(b) -> list[dict]:
    """One row per follower: its budget and, with a slip limit, the slip-limited one."""
    followers = []
    for j, r in enumerate(b.followers):
        row = {
            "vehicle": r.vehicle,
            "critical_delay_s": r.critical_delay_s,
            "critical_step": r.critical_step,
            "unsafe_from_s": r.unsafe_from_s,
            "first_unsafe_s": r.first_unsafe_s,
            "safe_up_to_s": r.safe_up_to_s,
            "monotone": r.monotone,
            "first_violation_s": r.first_violation_s,
        }
        if b.slip is not None:
            s = b.slip[j]
            row.update(
                critical_delay_slip_s=s.critical_delay_s,
                critical_step_slip=s.critical_step,
                unsafe_from_slip_s=s.unsafe_from_s,
                first_unsafe_slip_s=s.first_unsafe_s,
                safe_up_to_slip_s=s.safe_up_to_s,
                monotone_slip=s.monotone,
                first_violation_slip_s=s.first_violation_s,
            )
        followers.append(row)
    return followers


def _per_scheme(args: argparse.Namespace, sc, b, schemes: list[str]) -> dict[str, dict]:
    """Per scheme: P(exceed) of each budget and the failures by cause."""
    from v2xsafety.analysis.causes import failure_by_cause
    from v2xsafety.analysis.exceedance import exceed_probability
    from v2xsafety.progress import progress

    per_scheme = {}
    for s in progress(schemes, label="budget: P(exceed)", unit="scheme", json=args.json):
        res = exceed_probability(sc, s, b.exceed_budgets_s(), n_samples=args.samples)
        res.update(failure_by_cause(sc, s, n_runs=args.runs, max_slip=b.max_slip))
        if b.slip is not None:
            rs = exceed_probability(sc, s, b.exceed_budgets_s("slip"), n_samples=args.samples)
            res.update(
                p_exceed_slip=rs["p_exceed"],
                empirical_slip=rs["empirical"],
                ci95_slip=rs["ci95"],
                closed_form_agrees_slip=rs["closed_form_agrees"],
                budget_slip_s=rs["budget_s"],
            )
        per_scheme[s] = res
    return per_scheme


def run(args: argparse.Namespace) -> int:
    """``v2xsafety budget``: check, find the budgets, compare the schemes, draw, report."""
    from v2xsafety.analysis.budget import latency_budget
    from v2xsafety.analysis.probe import check_budget_parts
    from v2xsafety.cost import check_memory, run_memory
    from v2xsafety.progress import progress_bar

    sc = load_from_args(args)
    check_budget_parts(sc)  # a law the budget cannot analyse: refused before any work
    # the cause batches keep every run's metrics at once (one batch, no trace)
    check_memory(
        f"--runs {args.runs} with {sc.platoon.n_vehicles} vehicles",
        run_memory(args.runs, sc.platoon.n_vehicles, streamed=False),
        "lower --runs",
    )
    if args.figure is not None:  # checked and locked before any work; written at the end
        from v2xsafety.outdir import open_output

        txn = open_output(args.figure, "--figure", seed=sc.sim.seed)
    schemes = _schemes(args, sc)
    with progress_bar(None, "budget: simulated delays", unit="delay", json=args.json) as bar:
        b = latency_budget(sc, max_slip=args.max_slip, tol_s=args.tol_s,
                           max_delay_s=args.max_delay_s, on_batch=bar.update)  # fmt: skip
    out = {
        "scenario": sc.name,
        "tolerance_s": b.tolerance_s,
        "sample_time_s": b.sample_time_s,
        "max_delay_s": b.max_delay_s,
        "max_slip_limit": b.max_slip,
        "step_function": STEP_NOTE,
        "followers": _follower_rows(b),
        "schemes": _per_scheme(args, sc, b, schemes),
        "n_samples": args.samples,
        "runs": args.runs,
        "scanned_delays": int(b.delays_s.size),
        "batches": b.batches,
        "notes": b.notes,
    }
    out["summary"] = _summary(out)
    if args.figure is not None:
        from v2xsafety.plots.budget import budget_figure

        with txn as fig_dir:
            out["figure"] = [str(txn.final(f)) for f in budget_figure(b, fig_dir)]
    emit(args, out, _text)
    return 0
