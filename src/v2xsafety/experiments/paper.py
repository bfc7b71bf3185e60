"""The paper's experiments (Sec. 5): both cases under NC, V2I and SV2I, end to end.

For each case and scheme the engine runs ``n_mc`` Monte Carlo runs (the
warning delays are random: tau_q under V2I, tau_f under SV2I).  Run 0 is the
*representative run* of the seed: its metrics form ``metrics.csv`` and its
traces the figures.  ``montecarlo.csv`` summarises all runs (means,
5th/95th percentiles, collision probability with its Clopper-Pearson 95 % interval,
``collision_probability_ci95_low/high``), which is where statements about a
scheme, rather than about one draw of its delay, are read.
"""

from __future__ import annotations

import importlib.resources
import warnings
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from v2xsafety.comm.params import PAPER_SCHEMES as SCHEMES  # the paper's three, by definition
from v2xsafety.errors import InputError
from v2xsafety.experiments.engine import METRICS
from v2xsafety.experiments.platoon import EquilibriumWarning, simulate_platoon
from v2xsafety.experiments.result import PlatoonResult
from v2xsafety.experiments.summary import clopper_pearson
from v2xsafety.io import write_json, write_table
from v2xsafety.progress import progress
from v2xsafety.scenario import Scenario, dump_scenario, load_scenario, write_scenario

__all__ = [
    "CASES",
    "case_scenario",
    "trace_path",
    "ReproduceResult",
    "reproduce",
    "SUMMARY_COLUMNS",
]

CASES = ("case1", "case2")

#: ``figures(results, fig_dir) -> files``: draws the paper's figures of a reproduction
#: (:func:`v2xsafety.plots.figures.paper_figures`), handed to :func:`reproduce`.
FigureDrawer = Callable[[Mapping[tuple[str, str], PlatoonResult], Path], list[Path]]
SUMMARY_COLUMNS = (
    "warning_delay_s",
    "collision",
    "collision_time_s",
    "min_gap_m",
    "max_slip_front",
    "max_slip_rear",
    "max_decel_mps2",
    "max_requested_decel_mps2",
    "abs_active_s",
)


def trace_path(out_dir: str | Path, case: str, scheme: str) -> Path:
    """Where ``reproduce`` writes the trace of run 0 of one case and scheme.

    A hive-partitioned dataset, ``traces/case=<case>/scheme=<scheme>/part-0.parquet``: the
    ``case`` and ``scheme`` columns come from the path, so one call reads the whole study
    as one table, e.g. ``pyarrow.dataset.dataset(DIR / "traces", partitioning="hive")``,
    polars ``pl.read_parquet(f"{DIR}/traces/**/*.parquet", hive_partitioning=True)`` or
    DuckDB ``read_parquet('DIR/traces/**/*.parquet', hive_partitioning = true)`` (quote
    ``"case"``, an SQL keyword).  Each file holds every trace column (time, vehicle, the
    channels) and the resolved scenario in its metadata.
    """
    return Path(out_dir) / "traces" / f"case={case}" / f"scheme={scheme}" / "part-0.parquet"


def case_scenario(case: str, overrides: list[str] | tuple[str, ...] = ()) -> Scenario:
    """The packaged scenario of ``case`` ("case1" or "case2"), with overrides."""
    if case not in CASES:
        raise ValueError(case)
    ref = importlib.resources.files("v2xsafety") / "data" / f"{case}.toml"
    with importlib.resources.as_file(ref) as path:
        return load_scenario(path, overrides)


@dataclass
class ReproduceResult:
    """Rows of ``metrics.csv`` and ``montecarlo.csv`` and the simulated results."""

    rows: dict[str, list[Any]]
    mc_rows: dict[str, list[Any]]
    results: dict[tuple[str, str], PlatoonResult]
    files: list[Path]

    def row(self, case: str, scheme: str) -> dict[str, Any]:
        """The metrics row of one case and scheme (representative run)."""
        for k in range(len(self.rows["case"])):
            if self.rows["case"][k] == case and self.rows["scheme"][k] == scheme:
                return {c: v[k] for c, v in self.rows.items()}
        raise KeyError((case, scheme))

    def mc(self, case: str, scheme: str) -> dict[str, Any]:
        """The Monte Carlo summary row of one case and scheme."""
        for k in range(len(self.mc_rows["case"])):
            if self.mc_rows["case"][k] == case and self.mc_rows["scheme"][k] == scheme:
                return {c: v[k] for c, v in self.mc_rows.items()}
        raise KeyError((case, scheme))


def _summary(res: PlatoonResult) -> dict[str, float]:
    out: dict[str, float] = {"runs": float(res.run_ids.shape[0])}
    for m in METRICS:
        x = res.metrics[m][:, 1]
        if m == "collision":
            out["collision_probability"] = float(np.mean(x))
            continue
        fin = x[np.isfinite(x)]
        out[f"{m}_mean"] = float(np.mean(fin)) if fin.size else float("nan")
        out[f"{m}_p05"] = float(np.percentile(fin, 5)) if fin.size else float("nan")
        out[f"{m}_p95"] = float(np.percentile(fin, 95)) if fin.size else float("nan")
    # appended after the columns of the stored table (tests/test_reproduction_unchanged.py)
    k = int(np.count_nonzero(res.metrics["collision"][:, 1] > 0))
    lo, hi = clopper_pearson(k, res.run_ids.shape[0])
    out["collision_probability_ci95_low"] = lo
    out["collision_probability_ci95_high"] = hi
    return out


def reproduce(
    out_dir: str | Path | None,
    *,
    seed: int | None = 0,
    n_mc: int = 200,
    overrides: list[str] | tuple[str, ...] = (),
    figures: FigureDrawer | bool | None = None,
    show_progress: bool | None = None,
) -> ReproduceResult:
    """Run both cases under every scheme; write metrics, traces, figures and scenarios.

    Parameters
    ----------
    out_dir : path or None
        Output directory (``None``: compute only, write nothing).
    seed : int or None
        Seed of every random draw (``sim.seed``); None keeps the cases' own (0, or a
        ``sim.seed`` override).
    n_mc : int
        Monte Carlo runs per case and scheme (run 0 is the representative run).
    overrides : sequence of str
        ``section.key=value`` applied to both cases.
    figures : callable, optional
        Draws the paper's figures: ``figures(results, out_dir / "figures")`` returns the
        files it wrote, ``results`` mapping (case, scheme) to its :class:`PlatoonResult`;
        pass :func:`v2xsafety.plots.figures.paper_figures` (what ``v2xsafety reproduce``
        does).  None or False: no figures.  Handed in by the caller, so that the
        experiments never import the plots above them (docs/model.md, layers).
    show_progress : bool, optional
        Draw a bar per case and scheme on stderr (default: iff stderr is a terminal).
    """
    if figures is True:
        raise InputError(
            "figures = True is out of range: pass the drawer, "
            "figures=v2xsafety.plots.figures.paper_figures (or None for no figures)"
        )
    draw = figures or None
    if draw is not None and not callable(draw):
        raise InputError(f"figures = {figures!r} is out of range: allowed a callable or None")
    out = Path(out_dir) if out_dir is not None else None
    seed_ov = [] if seed is None else [f"sim.seed={seed}"]
    scenarios = {c: case_scenario(c, [*overrides, *seed_ov]) for c in CASES}
    rows: dict[str, list[Any]] = {"case": [], "scheme": []}
    for m in METRICS:
        rows[m] = []
    mc_rows: dict[str, list[Any]] = {"case": [], "scheme": []}
    results: dict[tuple[str, str], PlatoonResult] = {}
    files: list[Path] = []
    jobs = [(c, s) for c in CASES for s in SCHEMES]
    for case, scheme in progress(jobs, label="reproduce", unit="case", enabled=show_progress):
        res = _run_case(scenarios[case], scheme, n_mc)
        results[(case, scheme)] = res
        _add_rows(rows, mc_rows, case, scheme, res)
        if out is not None:
            meta = {"scenario": dump_scenario(res.scenario)}
            files.append(write_table(trace_path(out, case, scheme), res.trace_table(0), meta))
            files.append(write_scenario(res.scenario, out / "scenarios" / f"{case}_{scheme}.toml"))
    if out is not None:
        run = {"seed": scenarios[CASES[0]].sim.seed, "n_mc": n_mc, "overrides": list(overrides)}
        files += _write_tables(out, results, rows, mc_rows, run)
        if draw is not None:
            files += list(draw(results, out / "figures"))
    return ReproduceResult(rows=rows, mc_rows=mc_rows, results=results, files=files)


def _run_case(sc: Scenario, scheme: str, n_mc: int) -> PlatoonResult:
    """One case under one scheme: ``n_mc`` runs, run 0 traced."""
    with warnings.catch_warnings():
        # both cases start off the spacing equilibrium by the paper's design (20 m gap,
        # 10 m standstill spacing): documented in docs/assumptions.md, not news here
        warnings.simplefilter("ignore", EquilibriumWarning)
        return simulate_platoon(sc, scheme=scheme, n_runs=n_mc, n_trace=1)


def _add_rows(rows: dict, mc_rows: dict, case: str, scheme: str, res: PlatoonResult) -> None:
    """Append run 0's follower metrics to ``rows`` and the Monte Carlo summary to
    ``mc_rows`` (in place)."""
    rows["case"].append(case)
    rows["scheme"].append(scheme)
    for m in METRICS:
        v = res.metrics[m][0, 1]
        rows[m].append(bool(v) if m == "collision" else float(v))
    mc_rows["case"].append(case)
    mc_rows["scheme"].append(scheme)
    for k, v in _summary(res).items():
        mc_rows.setdefault(k, []).append(v)


def _write_tables(
    out: Path, results: dict, rows: dict, mc_rows: dict, run: dict[str, Any]
) -> list[Path]:
    """metrics.csv/.parquet, montecarlo.csv/.parquet (every scenario in the Parquet
    metadata) and run.json, in that order."""
    meta = {f"scenario.{c}_{s}": dump_scenario(r.scenario) for (c, s), r in results.items()}
    return [
        write_table(out / "metrics.csv", rows),
        write_table(out / "metrics.parquet", rows, meta),
        write_table(out / "montecarlo.csv", mc_rows),
        write_table(out / "montecarlo.parquet", mc_rows, meta),
        write_json(out / "run.json", run),
    ]
