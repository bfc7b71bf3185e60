"""``v2xsafety run``: simulate any platoon scenario and write its metrics and traces."""

from __future__ import annotations

import argparse
import contextlib
import json
import sys
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from v2xsafety.cli.common import (
    add_json_arg,
    add_scenario_args,
    emit,
    load_from_args,
    nonneg_int,
    positive_int,
    scheme_arg,
    scheme_choices_text,
)


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "run",
        help="simulate a platoon scenario (N vehicles) under one scheme",
        description=(
            "Simulate the platoon of SCENARIO.toml: the lead brakes for the danger, the followers "
            "are warned under the scheme and brake under the scenario's control law "
            "(controller.law: the paper's consensus law with the event-triggered add-on by "
            "default, or acc, cacc, aeb, a plugin's). "
            "Prints a summary per follower (P(collision) with its Clopper-Pearson 95 % "
            "interval, impact speed, minimum gap, peak slip and lateral reserve: mean with a "
            "Student-t 95 % interval and percentiles), then the first per-run rows; with --out "
            "writes DIR/metrics.csv and "
            "DIR/metrics.parquet (one row per run and follower), DIR/trace.parquet (run 0) and "
            "the resolved DIR/scenario.toml; with --figure DIR2, DIR2/run.png/.pdf: gap, speed "
            "and acceleration of every vehicle of run 0 over time, the warning's arrival "
            "marked."
        ),
    )
    add_scenario_args(p)
    p.add_argument(
        "--scheme",
        type=scheme_arg,
        help=f"{scheme_choices_text()} (any case); default: comm.scheme",
    )
    p.add_argument("--seed", type=nonneg_int, help="seed of every random draw (default: sim.seed)")
    p.add_argument("--runs", type=positive_int, default=1, help="Monte Carlo runs (default: 1)")
    p.add_argument("--out", metavar="DIR", help="write metrics, trace and resolved scenario to DIR")
    p.add_argument(
        "--figure",
        metavar="DIR",
        help="draw the gap, speed and acceleration of every vehicle of run 0 over time, the "
        "warning's arrival marked, to DIR/run.png and .pdf",
    )
    p.add_argument(
        "--estimator",
        choices=("mc", "importance"),
        default="mc",
        help="P(collision) by plain Monte Carlo (default) or, for rare V2I collisions, by "
        "importance sampling of the queue sojourn tau_q (stationary M/M/1, constant load; "
        "runs drawn from the tilted proposal get a column 'weight'; docs/model.md, "
        "'Rare events')",
    )
    p.add_argument(
        "--summary-only",
        action="store_true",
        help="print only the per-follower summary (--json: leave out the per-run rows)",
    )
    add_json_arg(p)
    p.set_defaults(handler=run)


#: Runs per kernel call of ``run``: the progress bar advances once per chunk.
CHUNK_RUNS = 10_000


def iter_chunks(sc, n_runs: int, *, chunk: int = CHUNK_RUNS, json: bool = False,
                enabled: bool | None = None):  # fmt: skip
    """:func:`simulate_platoon` of ``n_runs`` runs, yielded in chunks of ``chunk`` runs.

    Run ``b`` depends only on the seed and its index (``first_run``), so the chunks hold
    the values one call of ``n_runs`` runs would give, in run order; the first chunk
    carries run 0's trace.  The progress bar advances once per chunk.
    """
    from v2xsafety.experiments.platoon import simulate_platoon
    from v2xsafety.progress import progress_bar

    with progress_bar(n_runs, "run", unit="run", json=json, enabled=enabled) as bar:
        for first in range(0, n_runs, chunk):
            k = min(chunk, n_runs - first)
            yield simulate_platoon(sc, n_runs=k, first_run=first,
                                   n_trace=1 if first == 0 else 0)  # fmt: skip
            bar.update(k)


def simulate_in_chunks(sc, n_runs: int, *, chunk: int = CHUNK_RUNS, json: bool = False,
                       enabled: bool | None = None):  # fmt: skip
    """:func:`simulate_platoon` of ``n_runs`` runs in chunks of ``chunk``, with a progress bar.

    Run ``b`` depends only on the seed and its index (``first_run``), so the result is
    bit-identical to one call of ``n_runs`` runs: the chunks' metrics and extras are
    concatenated in run order; run 0's trace comes from the first chunk.  Keeps every
    run's arrays: ``run`` itself streams them (:func:`iter_chunks`).
    """
    from v2xsafety.experiments.result import PlatoonResult

    parts = list(iter_chunks(sc, n_runs, chunk=chunk, json=json, enabled=enabled))
    if len(parts) == 1:
        return parts[0]
    head = parts[0]

    def cat(key, arrays):
        return None if arrays[0] is None else np.concatenate(arrays, axis=0)

    return PlatoonResult(
        scenario=head.scenario,
        run_ids=np.concatenate([p.run_ids for p in parts]),
        metrics={m: np.concatenate([p.metrics[m] for p in parts]) for m in head.metrics},
        time_s=head.time_s,
        traces=head.traces,
        extras={k: cat(k, [p.extras.get(k) for p in parts]) for k in head.extras},
        model_name=head.model_name,
    )


#: Per-run rows ``run`` prints in text mode.
TEXT_ROWS = 20


#: Rows ``run --json`` turns into dicts at a time while it prints them.
JSON_ROWS = 1000


def _rows(table: dict, limit: int | None = None, start: int = 0) -> list[dict]:
    """Rows ``start`` to ``start + limit`` (default: to the end) of ``table`` as dicts of
    Python values."""
    n = len(table["run"])
    stop = n if limit is None else min(start + limit, n)
    return [
        {k: (v[r].item() if isinstance(v[r], np.generic) else v[r]) for k, v in table.items()}
        for r in range(start, stop)
    ]


def _scenario(args: argparse.Namespace):
    """The resolved scenario, its memory and time checked before any work."""
    from v2xsafety.cost import check_run, note_time, run_seconds

    extra = [] if args.seed is None else [f"sim.seed={args.seed}"]
    if args.scheme is not None:
        extra.append(f"comm.scheme={args.scheme}")
    sc = load_from_args(args, extra)
    rows_json = args.json and not args.summary_only
    # memory (chunk, kept summary arrays, --json rows, the trace) before any work
    check_run(sc, args.runs, rows=rows_json, streamed=args.estimator == "mc", chunk=CHUNK_RUNS)
    note_time(f"--runs {args.runs} of {sc.platoon.n_vehicles} vehicles",
              run_seconds(sc, args.runs))  # fmt: skip
    return sc


def _open_outputs(args: argparse.Namespace, sc):
    """The ``--out`` and ``--figure`` transactions (None: not asked for), checked and
    locked before any work; committed at the end."""
    from v2xsafety.outdir import open_output

    txn = None if args.out is None else open_output(args.out, "--out", seed=sc.sim.seed)
    fig_txn = (None if args.figure is None
               else open_output(args.figure, "--figure", seed=sc.sim.seed))  # fmt: skip
    return txn, fig_txn


def _results(args: argparse.Namespace, sc):
    """The estimate (importance sampling, else None) and the results to stream, in order."""
    from v2xsafety.errors import InputError

    if args.estimator != "importance":
        return None, iter_chunks(sc, args.runs, chunk=CHUNK_RUNS, json=args.json)
    from v2xsafety.experiments.rare import estimate_collision_probability

    if args.runs < 2:
        raise InputError(f"--runs = {args.runs} is out of range: allowed [2, inf) with "
                         "--estimator importance")  # fmt: skip
    est = estimate_collision_probability(sc, None, args.runs, "importance", n_trace=1)
    return est, iter([est.result])


def _table_of(part, est) -> dict:
    """The per-run, per-follower table of one result (with ``weight`` under importance)."""
    table = part.follower_table()
    if est is not None:  # the likelihood ratio of each run, repeated for its followers
        table["weight"] = np.repeat(est.weights, part.metrics["collision"].shape[1] - 1)
    return table


@dataclass
class _Streamed:
    """What ``run`` keeps of the streamed results: the compact summary arrays, the first
    rows for the text, and (for the --json rows) the results themselves."""

    acc: Any
    head: Any = None
    kept: list = field(default_factory=list)
    text_rows: list[dict] = field(default_factory=list)
    n_rows: int = 0


def _stream(args: argparse.Namespace, parts, est, txn) -> _Streamed:
    """Feed each result's rows to the ``--out`` writers and the summary, then drop them.

    Writes ``metrics.csv``, ``metrics.parquet``, ``trace.parquet`` (run 0) and the
    resolved ``scenario.toml`` into the ``--out`` transaction, if any.
    """
    from v2xsafety.experiments.summary import SummaryAccumulator
    from v2xsafety.io import TableWriter, write_table
    from v2xsafety.scenario import dump_scenario, write_scenario

    rows_json = args.json and not args.summary_only
    kept = _Streamed(SummaryAccumulator())
    with contextlib.ExitStack() as stack:
        writers = []
        out = stack.enter_context(txn) if txn is not None else None
        for part in parts:
            table = _table_of(part, est)
            if kept.head is None:
                kept.head = part
                if out is not None:
                    meta = {"scenario": dump_scenario(part.scenario)}
                    writers = [
                        stack.enter_context(TableWriter(out / "metrics.csv")),
                        stack.enter_context(TableWriter(out / "metrics.parquet", meta)),
                    ]
            for w in writers:
                w.write(table)
            kept.acc.add(part.metrics)
            if rows_json:
                kept.kept.append(part)
            if not args.json and len(kept.text_rows) < TEXT_ROWS:
                kept.text_rows += _rows(table, TEXT_ROWS - len(kept.text_rows))
            kept.n_rows += len(table["run"])
            del table
        assert kept.head is not None
        if out is not None:
            write_table(out / "trace.parquet", kept.head.trace_table(0), meta)
            write_scenario(kept.head.scenario, out / "scenario.toml")
    return kept


def _figure(args: argparse.Namespace, head, fig_txn) -> list[str] | None:
    """``--figure``: run 0's gap, speed and acceleration (None: not asked for)."""
    if fig_txn is None:
        return None
    from v2xsafety.plots.run import run_figure

    with fig_txn as fig_dir:
        return [str(fig_txn.final(f)) for f in run_figure(head, fig_dir, n_runs=args.runs)]


def _summary(est, acc) -> dict:
    """The per-follower summary (Monte Carlo) or the importance-sampling estimate."""
    from v2xsafety.experiments.rare import IS_NOTE
    from v2xsafety.experiments.summary import MEAN_INTERVAL, P_COLLISION_INTERVAL

    if est is not None:
        summary = est.to_dict()
        summary["note"] = IS_NOTE
        return summary
    return {
        "estimator": "mc",
        "p_collision_interval": P_COLLISION_INTERVAL,
        "mean_interval": MEAN_INTERVAL,
        "vehicles": [s.to_dict() for s in acc.summaries()],
    }


def _print_json(args, sc, kept: _Streamed, est, response, summary, figure_files) -> None:
    """The JSON object; its per-run ``followers`` rows printed chunk by chunk."""
    from v2xsafety.cli.common import _strict
    from v2xsafety.io import _json_default

    out_obj = {"scenario": sc.name, "scheme": kept.head.scheme, "runs": args.runs,
               "warning_response": response, "summary": summary}  # fmt: skip
    if figure_files is not None:
        out_obj["figure"] = figure_files
    if args.summary_only:
        emit(args, out_obj)
        return
    # the object of emit() with "followers" last, its rows printed chunk by chunk
    text = json.dumps(_strict(out_obj), default=_json_default, allow_nan=False)
    sys.stdout.write(text[:-1] + ', "followers": [')
    sep = ""
    for part in kept.kept:
        table = _table_of(part, est)
        for start in range(0, len(table["run"]), JSON_ROWS):
            for row in _rows(table, JSON_ROWS, start):
                sys.stdout.write(sep + json.dumps(_strict(row), default=_json_default,
                                                  allow_nan=False))  # fmt: skip
                sep = ", "
    sys.stdout.write("]}\n")
    sys.stdout.flush()


def _row_line(row: dict, weighted: bool) -> str:
    """One per-run row of the text output."""
    coll = f"COLLISION at {row['collision_time_s']:.2f} s" if row["collision"] else "no collision"
    if np.isfinite(row["crossing_time_s"]):
        coll += f" (positions cross at {row['crossing_time_s']:.2f} s)"
    return (
        f"run {row['run']} vehicle {row['vehicle']} [{row['scheme']}]: "
        f"delay {row['warning_delay_s']:.3f} s, {coll}, "
        f"min gap {round(row['min_gap_m'], 2) + 0.0:.2f} m, slip front/rear "  # no "-0.00"
        f"{100 * row['max_slip_front']:.1f}/{100 * row['max_slip_rear']:.1f} %, "
        f"lateral grip left {100 * row['lateral_reserve_front']:.0f}/"
        f"{100 * row['lateral_reserve_rear']:.0f} %, "
        f"decel {row['max_decel_mps2']:.2f} m/s^2 "
        f"(requested {row['max_requested_decel_mps2']:.2f})"
        + (f", weight {row['weight']:.3g}" if weighted else "")
    )


def _response_line(sc, response: str | None) -> str:
    """What a received warning does to the scenario's law, as printed."""
    what = response or (
        "none: the law ignores the road-side warning, so NC, V2I and SV2I differ only in "
        "when a follower is informed"
    )
    return f"warning response of controller.law = {sc.controller.law!r}: " + what


def _print_text(args, sc, kept: _Streamed, est, response_line, figure_files) -> None:
    """The summary, the warning response, then the first :data:`TEXT_ROWS` rows."""
    from v2xsafety.experiments.rare import format_estimate
    from v2xsafety.experiments.summary import format_summary

    if est is not None:
        print(format_estimate(est, sc.name))
    else:
        print(f"{sc.name} [{kept.head.scheme}], {args.runs} runs")
        print(format_summary(kept.acc.summaries()))
    print(response_line)
    if figure_files is not None:
        print("figure: " + ", ".join(figure_files))
    if args.summary_only:
        return
    for row in kept.text_rows:
        print(_row_line(row, est is not None))
    if kept.n_rows > TEXT_ROWS:
        print(f"... {kept.n_rows - TEXT_ROWS} more rows (use --out or --json)")


def run(args: argparse.Namespace) -> int:
    """``v2xsafety run``: check, open the outputs, stream the runs, draw, report."""
    from v2xsafety.scenario.parts import law_warning_response

    sc = _scenario(args)
    txn, fig_txn = _open_outputs(args, sc)
    est, parts = _results(args, sc)
    kept = _stream(args, parts, est, txn)
    figure_files = _figure(args, kept.head, fig_txn)
    response = law_warning_response(sc)  # what a received warning does to the law
    summary = _summary(est, kept.acc)
    if args.json:
        _print_json(args, sc, kept, est, response, summary, figure_files)
    else:
        _print_text(args, sc, kept, est, _response_line(sc, response), figure_files)
    return 0
