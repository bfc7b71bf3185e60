"""``v2xsafety ncap``: the standard AEB test matrices (Euro NCAP, UN R152) per system."""

from __future__ import annotations

import argparse

from v2xsafety.cli.common import add_json_arg, bounded_float, emit, nonneg_int, positive_int


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "ncap",
        help="standard AEB tests (Euro NCAP AEB C2C, UN R152) with AEB and the V2X warning",
        description=(
            "Run the car-to-car rear test matrix of a protocol (cells from the catalogue files "
            "in v2xsafety/data/catalogue/) as the protocol runs it: AEB cells with the AEB "
            "function alone (no driver), FCW cells with the protocol's brake robot. Systems: "
            "NC, AEB, DRIVER (a human driver: the driver-assisted variant) and a delivery "
            "model (the V2X warning), joined by '+', e.g. AEB+V2I. The warning is sent when "
            "the road side's danger rule is met (CCRb: the target's brake onset; CCRs/CCRm: "
            "--v2x-ttc or --v2x-gap-m) plus --v2x-latency-s; --v2x-sweep runs several TTC "
            "thresholds (the on-board FCW threshold always among them) and prints the V2X "
            "benefit against the threshold, with the baseline AEB@FCW (the AEB without V2X, "
            "partial braking from its own FCW threshold). A DRIVER system's points are not a "
            "protocol result (marked so). Every cell runs at --phases sensor sampling "
            "phases and reports the worst. Prints the matrix of graded impact speeds and the "
            "protocol's score per test group; --json gives every row; --out DIR writes "
            "ncap.csv, ncap_totals.csv and the figures; --export-xosc DIR writes each cell as "
            "OpenSCENARIO (byte-identical across reruns)."
        ),
    )
    _matrix_args(p)
    _rule_args(p)
    _input_output_args(p)
    add_json_arg(p)
    p.set_defaults(handler=run)


def _matrix_args(p: argparse.ArgumentParser) -> None:
    """The base scenario, protocol, test, systems, runs and phases."""
    p.add_argument("scenario", nargs="?", metavar="SCENARIO.toml",
                   help="take the vehicles, [aeb] and [comm] from this scenario file")  # fmt: skip
    p.add_argument(
        "--scenario",
        dest="scenario_opt",
        metavar="SCENARIO.toml",
        help="the same as the positional file (kept as an alias)",
    )
    p.add_argument(
        "--protocol",
        default="euroncap2023",
        metavar="NAME",
        help="euroncap2023 (default), euroncap2026 or r152",
    )
    p.add_argument("--test", metavar="TEST", help="CCRs, CCRm or CCRb (default: all of them)")
    p.add_argument(
        "--systems",
        default="NC,AEB,AEB+V2I,AEB+SV2I",
        metavar="LIST",
        help="comma-separated systems (default: NC,AEB,AEB+V2I,AEB+SV2I; the driver-assisted "
        "variant is AEB+DRIVER)",
    )
    p.add_argument(
        "--runs",
        type=positive_int,
        default=20,
        help="Monte Carlo runs per cell and phase where the warning's delay is random (20)",
    )
    p.add_argument(
        "--phases",
        type=positive_int,
        default=3,
        help="sensor sampling phases per cell (offsets k/N of aeb.sensor_period_s); rows "
        "give the worst (default: 3)",
    )


def _rule_args(p: argparse.ArgumentParser) -> None:
    """The seed and the road side's danger rule."""
    p.add_argument("--seed", type=nonneg_int, help="seed of the delivery draws (default: 0)")
    rule = p.add_mutually_exclusive_group()
    rule.add_argument(
        "--v2x-ttc",
        type=bounded_float(0.0, 30.0, lo_open=True, unit="s"),
        metavar="S",
        help="danger rule for CCRs/CCRm: the true TTC falls to S seconds (default: "
        "aeb.fcw_ttc_s, the on-board FCW threshold)",
    )
    rule.add_argument(
        "--v2x-gap-m",
        type=bounded_float(0.0, 1000.0, lo_open=True, unit="m"),
        metavar="M",
        help="danger rule for CCRs/CCRm: the bumper gap falls to M metres",
    )
    rule.add_argument(
        "--v2x-sweep",
        metavar="LIST",
        help="TTC thresholds [s] to sweep, e.g. 1.0,1.6,2.0,3.0,4.0 (aeb.fcw_ttc_s is added)",
    )
    p.add_argument(
        "--v2x-latency-s",
        type=bounded_float(0.0, 5.0, unit="s"),
        default=None,
        metavar="S",
        help="the road side's detection latency from the rule being met to the send (0.1)",
    )


def _input_output_args(p: argparse.ArgumentParser) -> None:
    """Overrides, an edited catalogue and the outputs."""
    p.add_argument(
        "--set",
        dest="overrides",
        action="append",
        default=[],
        metavar="SECTION.KEY=VALUE",
        help="override one base value (repeatable), e.g. --set aeb.fcw_ttc_s=2.0",
    )
    p.add_argument("--catalogue", metavar="FILE", help="an edited catalogue file (TOML)")
    p.add_argument("--out", metavar="DIR", help="write DIR/ncap.csv, totals and figures to DIR")
    p.add_argument("--export-xosc", metavar="DIR", help="write every cell as DIR/*.xosc")


def _rules(args, base):
    """The danger rules of ``--v2x-gap-m``, ``--v2x-sweep`` or ``--v2x-ttc``."""
    from v2xsafety.experiments.ncap.criterion import (
        DETECTION_LATENCY_S,
        DangerRule,
        parse_thresholds,
    )

    lat = DETECTION_LATENCY_S if args.v2x_latency_s is None else args.v2x_latency_s
    fcw = base.section_params("aeb").fcw_ttc_s
    if args.v2x_gap_m is not None:
        return [DangerRule("gap", args.v2x_gap_m, lat)]
    if args.v2x_sweep is not None:
        thr = parse_thresholds(args.v2x_sweep)
        if not thr:
            from v2xsafety.errors import InputError

            raise InputError("--v2x-sweep is empty: give e.g. 1.0,1.6,2.6,4.0")
        if fcw > 0:
            thr = sorted(set(thr) | {fcw})
        return [DangerRule("ttc", t, lat) for t in thr]
    t = args.v2x_ttc if args.v2x_ttc is not None else (fcw if fcw > 0 else 2.6)
    return [DangerRule("ttc", t, lat)]


def _table(rows: list[dict]) -> dict[str, list]:
    """Rows as columns; list cells (the CI) joined by ';'."""
    keys = list(dict.fromkeys(k for r in rows for k in r))
    return {
        k: [(";".join(f"{x:.6g}" for x in r[k]) if isinstance(r.get(k), list)
             else r.get(k)) for r in rows]
        for k in keys
    }  # fmt: skip


def _export(args: argparse.Namespace, cells, base) -> list[str]:
    """``--export-xosc``: every cell as OpenSCENARIO (no runs needed)."""
    from v2xsafety.experiments.ncap.export import export_xosc, xosc_name
    from v2xsafety.outdir import open_output

    if args.export_xosc is None:
        return []
    xosc = open_output(args.export_xosc, "--export-xosc", seed=args.seed)
    with xosc as out:
        files = [export_xosc(c, out / xosc_name(c), base) for c in cells]
    return [str(xosc.final(f)) for f in files]


def _write(txn, res, sweep: list[dict]) -> list[str]:
    """``--out``: the rows, the totals, the sweep and the figures."""
    from v2xsafety.io import write_table
    from v2xsafety.plots.ncap import ncap_figures, sweep_figure

    with txn as out:
        files = [write_table(out / "ncap.csv", _table(res.rows)), *ncap_figures(res, out)]
        if res.totals:
            files.append(write_table(out / "ncap_totals.csv", _table(res.totals)))
        if sweep:
            files.append(write_table(out / "ncap_v2x_sweep.csv", _table(sweep)))
            files += sweep_figure(res, sweep, out)
    return [str(txn.final(p)) for p in files]


def _result(res, sweep: list[dict], written: list[str], exported: list[str]) -> dict:
    return {
        "protocol": res.protocol,
        "systems": res.systems,
        "runs": res.n_runs,
        "phases": res.n_phases,
        "danger_rules": res.rules,
        "scoring": res.scoring,
        "rows": res.rows,
        "totals": res.totals,
        "v2x_sweep": sweep,
        "notes": res.notes,
        "written": written,
        "xosc": exported,
    }


def _own_fcw(args, path, res, rules, systems) -> list[dict]:
    """The sweep's baseline: ``AEB`` without V2X, partial braking from its FCW threshold.

    Run only when the sweep has plain ``AEB`` to compare with and an FCW (``aeb.fcw_ttc_s
    > 0``); its entries are :func:`v2xsafety.experiments.ncap.result.own_fcw_entries`.
    """
    from v2xsafety.experiments.ncap.result import own_fcw_entries
    from v2xsafety.experiments.ncap.run import run_matrix
    from v2xsafety.experiments.ncap.system import parse_systems
    from v2xsafety.scenario import load_scenario

    if "AEB" not in [s.name for s in systems]:
        return []
    base = load_scenario(path, args.overrides)
    fcw = base.section_params("aeb").fcw_ttc_s
    if fcw <= 0.0:
        return []
    own_base = load_scenario(path, [*args.overrides, f"aeb.partial_ttc_s={fcw!r}"])
    own = run_matrix(args.protocol, test=args.test, systems=parse_systems("AEB"), n_runs=1,
                     base=own_base, seed=args.seed, catalogue=args.catalogue, rules=rules,
                     n_phases=args.phases)  # fmt: skip
    return own_fcw_entries(res, own, fcw)


def _text(res, sweep: list[dict], written: list[str], exported: list[str]) -> str:
    """The printed matrix, the sweep table and what was written."""
    from v2xsafety.experiments.ncap.result import format_matrix, format_sweep

    lines = [format_matrix(res)]
    if sweep:
        lines += ["", format_sweep(res, sweep)]
    if written or exported:
        lines.append(f"wrote {len(written)} files" + (f" and {len(exported)} .xosc"
                                                      if exported else ""))  # fmt: skip
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:
    """``v2xsafety ncap``: check, export, run the matrix, write, report."""
    from v2xsafety.errors import InputError
    from v2xsafety.experiments.ncap.catalogue import catalogue_cells
    from v2xsafety.experiments.ncap.result import sweep_table
    from v2xsafety.experiments.ncap.run import run_matrix
    from v2xsafety.experiments.ncap.system import parse_systems
    from v2xsafety.outdir import open_output
    from v2xsafety.scenario import load_scenario

    if args.scenario is not None and args.scenario_opt is not None:
        raise InputError(
            "the scenario file is given twice (positional and --scenario): give it once"
        )
    path = args.scenario if args.scenario is not None else args.scenario_opt
    systems = parse_systems(args.systems)
    cells = catalogue_cells(args.protocol, args.test, args.catalogue)  # checks before running
    base = load_scenario(path, args.overrides)
    rules = _rules(args, base)
    if args.out is not None:  # checked and locked before any work; written at the end
        txn = open_output(args.out, "--out", seed=args.seed)
    exported = _export(args, cells, base)
    res = run_matrix(args.protocol, test=args.test, systems=systems, n_runs=args.runs,
                     base=base, seed=args.seed, catalogue=args.catalogue, rules=rules,
                     n_phases=args.phases)  # fmt: skip
    sweep = sweep_table(res) if len(rules) > 1 else []
    if sweep:
        sweep += _own_fcw(args, path, res, rules, systems)
    written = _write(txn, res, sweep) if args.out is not None else []
    emit(args, _result(res, sweep, written, exported),
         lambda _: _text(res, sweep, written, exported))  # fmt: skip
    return 0
