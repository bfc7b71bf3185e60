"""Parameter sweeps: safety maps over a grid of scenario values, per scheme.

Each grid point is a scenario (the base scenario with the point's values set
through the same ``section.key=value`` overrides the CLI takes) run for
``n_runs`` Monte Carlo runs as one batched kernel call, under every requested
scheme.  All points share the same seed and run indices (common random numbers),
so differences between neighbouring points are not noise of different draws.
Points can be spread over a Dask cluster (``pip install v2xsafety[dask]``); the
result does not depend on where or in which order the points run.

The package, one reason to change per module (every name imports from here, as from the
single ``sweep.py`` it was):

============  ==========================================================================
``grid``      the axes (:class:`Axis`, :func:`parse_axis`, :func:`parse_tie`), the jobs
              of (point, scheme) and their :func:`part_key`
``start``     whether a point starts far from its law's equilibrium
``stats``     what one point measures (:data:`SWEEP_STATS`, :data:`FOLLOWER_STATS`)
``parts``     resuming: the finished parts written and read back
``cluster``   running the points on Dask (:func:`check_dask_address`)
``result``    :class:`SweepResult` and its tables
here          :func:`run_sweep`, which runs the jobs in order
============  ==========================================================================
"""

# ruff: noqa: F401  (the former single module's private helpers stay importable from here)
from __future__ import annotations

from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from v2xsafety.comm.params import PAPER_SCHEMES
from v2xsafety.errors import InputError
from v2xsafety.experiments.sweep.cluster import (
    DASK_CONNECT_TIMEOUT_S,
    _run_dask,
    _submit,
    check_dask_address,
)
from v2xsafety.experiments.sweep.grid import (
    Axis,
    _grid_jobs,
    _Job,
    parse_axis,
    parse_tie,
    part_key,
)
from v2xsafety.experiments.sweep.parts import _finished_parts, _nan_free, _read_part, _write_part
from v2xsafety.experiments.sweep.result import SweepResult, _tables
from v2xsafety.experiments.sweep.start import (
    FAR_GAP_FRACTION,
    _far_reason,
    equilibrium_note,
    start_gap_error,
    start_request,
)
from v2xsafety.experiments.sweep.stats import (
    _GAP_STATS,
    FOLLOWER_STATS,
    SWEEP_STATS,
    _follower_stats,
    _mean_ci,
    _point_stats,
)
from v2xsafety.scenario import Scenario
from v2xsafety.scenario.loader import canonical_key

__all__ = [
    "Axis",
    "parse_axis",
    "parse_tie",
    "FOLLOWER_STATS",
    "start_request",
    "start_gap_error",
    "FAR_GAP_FRACTION",
    "equilibrium_note",
    "SweepResult",
    "run_sweep",
    "part_key",
    "check_dask_address",
    "SWEEP_STATS",
    "DASK_CONNECT_TIMEOUT_S",
]


def run_sweep(
    base: Scenario,
    axes: Sequence[Axis],
    *,
    schemes: Sequence[str] = PAPER_SCHEMES,
    n_runs: int = 100,
    dask_address: str | None = None,
    progress: Callable[..., Any] | None = None,
    parts_dir: str | Path | None = None,
    worker_setup: Callable[[], Any] | None = None,
) -> SweepResult:
    """Run the grid spanned by ``axes`` under every scheme.

    Parameters
    ----------
    base : Scenario
        The scenario every point starts from.
    axes : sequence of Axis
        Swept keys; the grid is their Cartesian product (first axis slowest).
    schemes : sequence of str
        Schemes to run at every point: any registered delivery model
        (:func:`v2xsafety.comm.models.scheme_names`, any letter case); default the
        paper's NC, V2I and SV2I.
    n_runs : int
        Monte Carlo runs per point and scheme.
    dask_address : str, optional
        Address of a Dask scheduler (or ``"local"`` for a local cluster) to spread
        the points over; needs the ``dask`` extra.  Points are taken as they complete
        and retried twice when a worker dies.
    progress : callable, optional
        Wraps the iterable of finished points: called as
        ``progress(iterable, total=n_pending, initial=n_reused)`` (e.g.
        :func:`v2xsafety.progress.progress` with a label).
    parts_dir : path, optional
        Make the sweep resumable: each (point, scheme) is written, as soon as it is
        done, as its own Parquet part ``parts_dir/<key>.parquet`` (:func:`part_key`;
        one row: the axis values, ``scheme`` and the statistics; the resolved point
        scenario in its metadata), atomically.  Parts already there are read instead
        of run again, so rerunning an interrupted sweep finishes only the rest and gives
        the same table as an uninterrupted one.  Parts of other configurations are
        never read; they are listed in :attr:`SweepResult.stale_parts`.
    worker_setup : callable, optional
        Called with no arguments before every point (on a Dask worker: in its process),
        e.g. :func:`v2xsafety.plugins.load_plugins` so that the workers know the user's
        parts (``v2xsafety sweep`` passes it).  Handed in by the caller: the experiments
        never import the layer above them (docs/model.md, layers).

    Returns
    -------
    SweepResult
        Rows in a fixed order (scheme, then grid order), whatever order the points
        finished in.
    """
    schemes, keys = _checked(axes, n_runs, schemes)
    from v2xsafety.cost import check_sweep_jobs

    # the grid's size, memory and queue warm-up before the job list is built
    check_sweep_jobs([len(a.values) for a in axes], len(schemes), n_runs, base)
    base_dict = base.to_dict()
    jobs, far, n_points = _grid_jobs(base_dict, axes, keys, schemes, n_runs)
    parts = Path(parts_dir) if parts_dir is not None else None
    stats, stale = _finished_parts(parts, jobs)
    pending = [i for i, st in enumerate(stats) if st is None]
    reused = len(jobs) - len(pending)

    def finished(i: int, st: dict[str, Any]) -> None:
        stats[i] = st
        if parts is not None:
            _write_part(parts / f"{jobs[i].key}.parquet", keys, jobs[i], st)

    wrap = progress if progress is not None else (lambda it, **_: it)
    if dask_address is not None and pending:
        _run_dask(dask_address, base_dict, jobs, pending, n_runs, finished, wrap, reused,
                  setup=worker_setup, point=_point_stats)  # fmt: skip
    else:
        for i in wrap(pending, total=len(pending), initial=reused):
            job = jobs[i]
            finished(i, _point_stats(base_dict, job.overrides, job.scheme, n_runs, worker_setup))
    columns, followers = _tables(keys, schemes, jobs, stats)
    return SweepResult(
        axes=tuple(axes), columns=columns, reused=reused, computed=len(pending),
        stale_parts=stale, followers=followers,
        equilibrium_warning=equilibrium_note(far, n_points) if far else None,
    )  # fmt: skip


def _checked(
    axes: Sequence[Axis], n_runs: int, schemes: Sequence[str]
) -> tuple[list[str], list[str]]:
    """The canonical scheme names (each once) and the swept keys, checked: at least one
    axis, one run and one scheme, and no key swept twice (an alias counts as its key)."""
    if not axes:
        raise InputError("no sweep axis given: give at least one section.key=start:stop:num")
    if n_runs < 1:
        raise InputError(f"n_runs = {n_runs} is out of range: allowed [1, inf)")
    from v2xsafety.comm.models import delivery_model

    schemes = list(dict.fromkeys(delivery_model(s).name for s in schemes))
    if not schemes:
        raise InputError("schemes is empty: give at least one delivery model")
    keys = [k for a in axes for k in a.keys]
    named = {canonical_key(k.partition("[")[0]) + "".join(k.partition("[")[1:]) for k in keys}
    if len(named) != len(keys):  # a deprecated alias names its key now (controller.cp)
        raise InputError("two sweep axes name the same key")
    return schemes, keys
