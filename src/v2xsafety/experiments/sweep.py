"""Parameter sweeps: safety maps over a grid of scenario values, per scheme.

Each grid point is a scenario (the base scenario with the point's values set
through the same ``section.key=value`` overrides the CLI takes) run for
``n_runs`` Monte Carlo runs as one batched kernel call, under every requested
scheme.  All points share the same seed and run indices (common random numbers),
so differences between neighbouring points are not noise of different draws.
Points can be spread over a Dask cluster (``pip install v2xsafety[dask]``); the
result does not depend on where or in which order the points run.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import math
import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from v2xsafety.comm.params import PAPER_SCHEMES
from v2xsafety.control.params import DeprecatedKeyWarning, deprecated_key_note
from v2xsafety.errors import InputError
from v2xsafety.scenario import Scenario, scenario_from_dict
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

#: [s] how long ``--dask ADDRESS`` waits for the scheduler before giving up.
DASK_CONNECT_TIMEOUT_S = 4.0

#: The statistics a point and each of its followers share: runs, P(collision) with its
#: Clopper-Pearson 95 % interval, the mean minimum gap [m] with a Student-t 95 % interval
#: and its 5th percentile.
_GAP_STATS = (
    "n_runs",
    "collision_probability",
    "collision_probability_ci95_low",
    "collision_probability_ci95_high",
    "min_gap_m_mean",
    "min_gap_m_ci95_low",
    "min_gap_m_ci95_high",
    "min_gap_m_p05",
)
SWEEP_STATS = (
    *_GAP_STATS,
    "max_slip_mean",
    "max_slip_p95",
    "lateral_reserve_mean",
    "lateral_reserve_p05",
    "max_decel_mps2_mean",
    "abs_active_s_mean",
    "warning_delay_s_mean",
    "stopped_share",
)
#: Statistics of every follower of a point (:attr:`SweepResult.followers`): P(collision of
#: this follower with its predecessor) with its Clopper-Pearson 95 % interval, the mean of its
#: minimum gap [m] with a Student-t 95 % interval and the 5th percentile, and the mean impact
#: speed of its collided runs [m/s] (None without a collision).
FOLLOWER_STATS = (*_GAP_STATS, "impact_speed_mps_mean")


@dataclass(frozen=True)
class Axis:
    """One swept key (``section.key``) and its values.

    ``tied`` axes move with this one, value for value (the same number of values): the
    grid has one dimension for all of them (``sweep --tie``), e.g. ACC's time gap with the
    consensus law's headway, or a gap with the speed it belongs to.
    """

    key: str
    values: tuple[float, ...]
    tied: tuple[Axis, ...] = ()

    def tie(self, other: Axis) -> Axis:
        """This axis with ``other`` tied to it (checked: same length, a new key)."""
        if len(other.values) != len(self.values):
            raise InputError(
                f"sweep axis {other.key!r} has {len(other.values)} values: tied to "
                f"{self.key!r} it needs {len(self.values)} (one per value of it)"
            )
        if other.key in self.keys:
            raise InputError(f"sweep axis {other.key!r} is tied to itself")
        return Axis(self.key, self.values, self.tied + (other,))

    @property
    def keys(self) -> tuple[str, ...]:
        """The swept key and those tied to it."""
        return (self.key,) + tuple(t.key for t in self.tied)

    def overrides(self, index: int, base: dict[str, Any]) -> list[str]:
        """The overrides of value number ``index`` of this axis and of its tied axes."""
        return [a.override(a.values[index], base) for a in (self, *self.tied)]

    def values_at(self, index: int) -> tuple[float, ...]:
        """Value number ``index`` of this axis and of each tied axis."""
        return tuple(a.values[index] for a in (self, *self.tied))

    def override(self, value: float, base: dict[str, Any]) -> str:
        """The ``section.key=value`` override of this axis at ``value``.

        ``section.key[i]`` sets element i of a list (``platoon.initial_speeds_kph[1]``: the
        first follower's speed); ``platoon.initial_gaps_m`` without an index sets every gap.
        """
        path, idx = self.key, None
        if path.endswith("]") and "[" in path:
            path, _, rest = path.partition("[")
            try:
                idx = int(rest[:-1])
            except ValueError:
                raise InputError(
                    f"sweep axis {self.key!r} has a bad index: expected key[i]"
                ) from None
        path = canonical_key(path)  # a deprecated alias (controller.delta_cp): its key now
        sec, name = path.split(".")
        current = base.get(sec, {}).get(name)
        if idx is not None:
            if not isinstance(current, list) or not 0 <= idx < len(current):
                n = len(current) if isinstance(current, list) else 0
                raise InputError(
                    f"sweep axis {self.key!r}: index {idx} is out of range: allowed [0, {n - 1}]"
                )
            lst = list(current)
            lst[idx] = float(value)
            return f"{path}=[{', '.join(repr(float(v)) for v in lst)}]"
        if isinstance(current, list):
            return f"{path}=[{', '.join([repr(float(value))] * len(current))}]"
        return f"{path}={value!r}"


def parse_tie(text: str, axis: Axis) -> Axis:
    """``axis`` with the axis of ``text`` tied to it (``sweep --tie``).

    ``text`` is an axis (``section.key=start:stop:num`` or ``=v1,v2,...``, as many values as
    ``axis``) or a bare ``section.key``, which takes the values of ``axis``.
    """
    if "=" not in text:
        key = text.strip()
        parse_axis(f"{key}=0")  # the key's form
        return axis.tie(Axis(key, axis.values))
    return axis.tie(parse_axis(text))


def parse_axis(text: str) -> Axis:
    """``section.key=start:stop:num`` (inclusive linspace) or ``section.key=v1,v2,...``."""
    if "=" not in text:
        raise InputError(f"sweep axis {text!r} is malformed: expected section.key=start:stop:num")
    key, spec = (t.strip() for t in text.split("=", 1))
    if key.split("[")[0].count(".") != 1:
        raise InputError(f"sweep axis {text!r} is malformed: expected section.key=start:stop:num")
    if canonical_key(key) != key:  # the column keeps the key as given
        warnings.warn(deprecated_key_note(key), DeprecatedKeyWarning, stacklevel=2)
    malformed = InputError(
        f"sweep axis {text!r} is malformed: expected section.key=start:stop:num or v1,v2,..."
    )
    if ":" in spec:
        try:
            a, b, n = spec.split(":")
            lo, hi, num = float(a), float(b), int(n)
        except ValueError:
            raise malformed from None
        if not 1 <= num <= 10000:
            raise InputError(f"sweep axis {key}: num = {num} is out of range: allowed [1, 10000]")
        values = tuple(float(v) for v in np.linspace(lo, hi, num))
    else:
        try:
            values = tuple(float(v) for v in spec.split(","))
        except ValueError:
            raise malformed from None
    if not all(np.isfinite(values)):
        raise malformed
    return Axis(key, values)


@dataclass
class SweepResult:
    """Statistics per (grid point, scheme) as columns: the axis keys, ``scheme``, then
    :data:`SWEEP_STATS` (``n_runs``; ``collision_probability``, the share of runs with a
    collision anywhere in the platoon, and its Clopper-Pearson 95 % interval
    ``collision_probability_ci95_low/high``; means and percentiles of the rest)."""

    axes: tuple[Axis, ...]
    columns: dict[str, list[Any]]
    #: (point, scheme) pairs read from finished parts, and run now
    reused: int = 0
    computed: int = 0
    #: parts in the parts directory that belong to other configurations (left alone)
    stale_parts: list[Path] = field(default_factory=list)
    #: one row per (point, scheme, follower): the axis keys, ``scheme``, ``vehicle``, then
    #: :data:`FOLLOWER_STATS` (the rows of :attr:`columns` are of the worst follower)
    followers: dict[str, list[Any]] = field(default_factory=dict)
    #: one line when some points start far from their law's equilibrium, else None
    #: (:func:`equilibrium_note`)
    equilibrium_warning: str | None = None

    def grid(self, stat: str, scheme: str) -> np.ndarray:
        """``stat`` of ``scheme`` as an array shaped like the grid (axis order)."""
        shape = tuple(len(a.values) for a in self.axes)
        sel = [k for k, s in enumerate(self.columns["scheme"]) if s == scheme]
        return np.asarray([self.columns[stat][k] for k in sel], dtype=float).reshape(shape)


def _point_stats(
    base: dict[str, Any],
    overrides: list[str],
    scheme: str,
    n_runs: int,
    setup: Callable[[], Any] | None = None,
) -> dict[str, float]:
    from v2xsafety.experiments.platoon import simulate_platoon
    from v2xsafety.experiments.summary import clopper_pearson

    if setup is not None:  # on a Dask worker: e.g. load the user's plugins
        setup()
    sc = scenario_from_dict(base, overrides)
    # no per-point warnings (a grid repeats them, a Dask worker prints them in full): the
    # rows carry stopped_share, the share of runs in which every vehicle stood still
    res = simulate_platoon(sc, scheme=scheme, n_runs=n_runs, n_trace=0, warn=False)
    m = res.metrics
    fol = slice(1, None)
    min_gap = np.min(m["min_gap_m"][:, fol], axis=1)
    slip = np.max(np.maximum(m["max_slip_front"][:, fol], m["max_slip_rear"][:, fol]), axis=1)
    lat = m["lateral_reserve_front"][:, fol], m["lateral_reserve_rear"][:, fol]
    lat = np.min(np.minimum(*lat), axis=1)  # weakest axle of any follower, eq. (1.13)
    hit = np.any(m["collision"][:, fol] > 0, axis=1)  # a collision anywhere in the platoon
    lo, hi = clopper_pearson(int(np.count_nonzero(hit)), n_runs)
    g_lo, g_hi = _mean_ci(min_gap)
    return {
        "n_runs": int(n_runs),
        "collision_probability": float(np.mean(hit)),
        "collision_probability_ci95_low": lo,
        "collision_probability_ci95_high": hi,
        "min_gap_m_mean": float(np.mean(min_gap)),
        "min_gap_m_ci95_low": g_lo,
        "min_gap_m_ci95_high": g_hi,
        "min_gap_m_p05": float(np.percentile(min_gap, 5)),
        "max_slip_mean": float(np.mean(slip)),
        "max_slip_p95": float(np.percentile(slip, 95)),
        "lateral_reserve_mean": float(np.mean(lat)),
        "lateral_reserve_p05": float(np.percentile(lat, 5)),
        "max_decel_mps2_mean": float(np.mean(np.max(m["max_decel_mps2"][:, fol], axis=1))),
        "abs_active_s_mean": float(np.mean(np.max(m["abs_active_s"][:, fol], axis=1))),
        "warning_delay_s_mean": float(np.mean(m["warning_delay_s"][:, 1])),
        "stopped_share": float(np.mean(np.all(m["stopped"] > 0.5, axis=1))),
        "followers": [_follower_stats(m, i, n_runs) for i in range(1, m["collision"].shape[1])],
    }


def _mean_ci(x: np.ndarray) -> tuple[float, float]:
    """Student-t 95 % interval of the mean of the finite values of ``x`` (NaN below 2)."""
    from v2xsafety.experiments.summary import t_interval

    x = np.asarray(x, dtype=float)
    return t_interval(x[np.isfinite(x)])


def _follower_stats(m: dict[str, np.ndarray], i: int, n_runs: int) -> dict[str, Any]:
    """:data:`FOLLOWER_STATS` of follower ``i`` (against its predecessor)."""
    from v2xsafety.experiments.summary import clopper_pearson

    hit = m["collision"][:, i] > 0
    k = int(np.count_nonzero(hit))
    lo, hi = clopper_pearson(k, n_runs)
    gap = m["min_gap_m"][:, i]
    g_lo, g_hi = _mean_ci(gap)
    vimp = m["impact_speed_mps"][hit, i]
    return {
        "n_runs": int(n_runs),
        "collision_probability": k / n_runs,
        "collision_probability_ci95_low": lo,
        "collision_probability_ci95_high": hi,
        "min_gap_m_mean": float(np.mean(gap)),
        "min_gap_m_ci95_low": g_lo,
        "min_gap_m_ci95_high": g_hi,
        "min_gap_m_p05": float(np.percentile(gap, 5)),
        "impact_speed_mps_mean": float(np.mean(vimp)) if k else float("nan"),
    }


#: A point starts far from equilibrium when some follower's gap is off the law's desired gap
#: by more than this fraction of it (or the law asks more than the acceleration ceiling).
FAR_GAP_FRACTION = 0.5


def start_request(sc: Scenario) -> tuple[int, float]:
    """The follower whose law asks most right after a warning at t = 0, and that request.

    The law evaluated on the initial state with theta = 1 (as ``run`` does for its
    one-line warning, :func:`v2xsafety.experiments.platoon.initial_requests`).

    Returns
    -------
    tuple of (int, float)
        Vehicle index (1 = first follower) and its requested acceleration [m/s^2].
    """
    from v2xsafety.experiments.platoon import initial_requests

    asks = initial_requests(sc)
    worst = int(np.argmax(asks))
    return worst + 1, float(asks[worst])


def start_gap_error(sc: Scenario) -> tuple[int, float]:
    """The follower whose initial gap is farthest from its law's desired gap, and how far.

    Returns
    -------
    tuple of (int, float)
        Vehicle index and ``|gap - desired| / desired`` [-] (in the law's own measure, CG
        or bumper); (0, 0.0) for a law without a spacing policy.
    """
    from v2xsafety.constants import KPH
    from v2xsafety.control.laws import spacing_policy_of

    policy = spacing_policy_of(sc)
    if policy is None:
        return 0, 0.0
    cg = sc.cg_gaps_m()
    worst, err = 0, 0.0
    for k, v in enumerate(sc.platoon.initial_speeds_kph[1:]):
        gap = cg[k]
        if policy.reference == "bumper":
            gap -= 0.5 * (sc._length(k) + sc._length(k + 1))
        want = policy.gap_m(v * KPH)
        e = abs(gap - want) / max(want, 1e-9)
        if e > err:
            worst, err = k + 1, e
    return worst, float(err)


def equilibrium_note(far: list[tuple[str, str]], n_points: int) -> str:
    """The one-line warning of a sweep whose points start far from equilibrium.

    ``far``: (point, why) of each such point.
    """
    return (
        f"{len(far)} of {n_points} sweep points start far from the control law's "
        f"equilibrium (e.g. {far[0][0]}: {far[0][1]}): there the acceleration limits and the "
        "start transient, not the scheme, decide the result; start at rest with --set "
        "platoon.start=equilibrium (and sweep platoon.gap_factor for the distance from it)"
    )


def _far_reason(sc: Scenario) -> str | None:
    """Why the point ``sc`` starts far from equilibrium, or None."""
    veh, ask = start_request(sc)
    amax = sc.controller.max_accel_mps2
    if ask > amax:
        return (
            f"vehicle {veh} asks {ask:+.3g} m/s^2 right after a warning, more than "
            f"controller.max_accel_mps2 = {amax:g}"
        )
    veh, err = start_gap_error(sc)
    if err > FAR_GAP_FRACTION:
        return f"vehicle {veh} starts {100 * err:.0f} % off its law's desired gap"
    return None


def part_key(point_toml: str, scheme: str, n_runs: int, seed: int) -> str:
    """Name of a point's part: the first 16 hex digits of a SHA-256 of what decides it.

    Hashed: the resolved point scenario (its TOML dump, scheme applied), the scheme, the
    number of runs, the seed and the package version, so a changed parameter, run count,
    seed or release never reuses an old result.
    """
    from v2xsafety import __version__

    text = json.dumps(
        {"scenario": point_toml, "scheme": scheme, "n_runs": int(n_runs), "seed": int(seed),
         "version": __version__},
        sort_keys=True,
    )  # fmt: skip
    return hashlib.sha256(text.encode("utf-8")).hexdigest()[:16]


@dataclass(frozen=True)
class _Job:
    values: tuple[float, ...]
    overrides: list[str]
    scheme: str
    key: str
    scenario_toml: str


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
                  setup=worker_setup)  # fmt: skip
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


def _grid_jobs(
    base_dict: dict[str, Any],
    axes: Sequence[Axis],
    keys: list[str],
    schemes: list[str],
    n_runs: int,
) -> tuple[list[_Job], list[tuple[str, str]], int]:
    """One job per (grid point, scheme), every point validated before any work; the
    points far from their law's equilibrium (overrides, reason) and the point count."""
    from v2xsafety.scenario import dump_scenario

    jobs: list[_Job] = []
    far: list[tuple[str, str]] = []
    n_points = 0
    for idx in itertools.product(*(range(len(a.values)) for a in axes)):
        ov = [o for a, i in zip(axes, idx, strict=True) for o in a.overrides(i, base_dict)]
        values = tuple(v for a, i in zip(axes, idx, strict=True) for v in a.values_at(i))
        sc = scenario_from_dict(base_dict, ov)  # validate every point before any work
        if sc.platoon.start == "equilibrium" and "platoon.initial_gaps_m" in (
            k.split("[")[0] for k in keys
        ):
            raise InputError(
                "sweep axis platoon.initial_gaps_m has no effect with platoon.start = "
                "'equilibrium' (the gaps follow the law's spacing policy): sweep "
                "platoon.gap_factor instead"
            )
        n_points += 1
        why = _far_reason(sc)
        if why is not None:
            far.append((", ".join(ov), why))
        for s in schemes:
            text = dump_scenario(sc.replace(comm=sc.comm.replace(scheme=s)))
            jobs.append(_Job(values, ov, s, part_key(text, s, n_runs, sc.sim.seed), text))
    return jobs, far, n_points


def _finished_parts(
    parts: Path | None, jobs: list[_Job]
) -> tuple[list[dict[str, Any] | None], list[Path]]:
    """Each job's statistics read from its finished part (None: to run), and the parts of
    other configurations (left alone)."""
    stats: list[dict[str, Any] | None] = [None] * len(jobs)
    if parts is None:
        return stats, []
    parts.mkdir(parents=True, exist_ok=True)
    wanted = {j.key for j in jobs}
    stale = sorted(p for p in parts.glob("*.parquet") if p.stem not in wanted)
    for i, job in enumerate(jobs):
        stats[i] = _read_part(parts / f"{job.key}.parquet", job)
    return stats, stale


def _tables(
    keys: list[str], schemes: list[str], jobs: list[_Job], stats: list[dict[str, Any] | None]
) -> tuple[dict[str, list[Any]], dict[str, list[Any]]]:
    """The sweep's two tables, rows by scheme then grid order: per point (its worst
    follower) and per (point, follower); NaN as None."""
    columns: dict[str, list[Any]] = {k: [] for k in keys}
    columns["scheme"] = []
    for st in SWEEP_STATS:
        columns[st] = []
    followers: dict[str, list[Any]] = {k: [] for k in keys}
    followers["scheme"], followers["vehicle"] = [], []
    for st in FOLLOWER_STATS:
        followers[st] = []
    order = sorted(range(len(jobs)), key=lambda j: (schemes.index(jobs[j].scheme), j))
    for j in order:
        for k, v in zip(keys, jobs[j].values, strict=True):
            columns[k].append(v)
        columns["scheme"].append(jobs[j].scheme)
        row = stats[j]
        assert row is not None
        for st in SWEEP_STATS:
            columns[st].append(row[st])
        for veh, frow in enumerate(row["followers"], start=1):
            for k, v in zip(keys, jobs[j].values, strict=True):
                followers[k].append(v)
            followers["scheme"].append(jobs[j].scheme)
            followers["vehicle"].append(veh)
            for st in FOLLOWER_STATS:
                followers[st].append(frow[st])
    for table, names in ((columns, SWEEP_STATS), (followers, FOLLOWER_STATS)):
        for st in names[1:]:  # None where not applicable: null in the files, and rows
            table[st] = [None if v is None or math.isnan(v) else v for v in table[st]]
    return columns, followers


def _write_part(path: Path, keys: list[str], job: _Job, st: dict[str, Any]) -> None:
    """One (point, scheme) as a one-row Parquet part, written atomically."""
    from v2xsafety.io import write_table

    cols: dict[str, list[Any]] = {k: [v] for k, v in zip(keys, job.values, strict=True)}
    cols["scheme"] = [job.scheme]
    for s in SWEEP_STATS:
        cols[s] = [st[s]]
    meta = {"scenario": job.scenario_toml, "part_key": job.key, "overrides": json.dumps(
        job.overrides), "followers": json.dumps(_nan_free(st["followers"]))}  # fmt: skip
    write_table(path, cols, meta)


def _nan_free(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Rows with NaN as None (strict JSON)."""
    return [
        {k: None if isinstance(v, float) and math.isnan(v) else v for k, v in r.items()}
        for r in rows
    ]


def _read_part(path: Path, job: _Job) -> dict[str, Any] | None:
    """The statistics of a finished part, or None when it is missing or not this job's."""
    if not path.is_file():
        return None
    import pyarrow.parquet as pq

    try:
        table = pq.read_table(path)
    except (OSError, ValueError):  # unreadable (e.g. damaged by hand): run the point again
        return None
    meta = table.schema.metadata or {}
    if (
        meta.get(b"part_key", b"").decode() != job.key
        or meta.get(b"scenario", b"").decode() != job.scenario_toml
        or table.num_rows != 1
        or not set(SWEEP_STATS) <= set(table.column_names)
        or b"followers" not in meta
    ):
        return None
    row = table.to_pylist()[0]
    out: dict[str, Any] = {s: row[s] for s in SWEEP_STATS}
    try:
        fol = json.loads(meta[b"followers"].decode())
        out["followers"] = [
            {k: float("nan") if r[k] is None else r[k] for k in FOLLOWER_STATS} for r in fol
        ]
    except (ValueError, KeyError, TypeError):
        return None
    return out


def check_dask_address(address: str) -> str:
    """Check a ``--dask`` address (``local``, ``tcp://host:port``, ``host:port``, ...).

    Only its form is checked (no connection): scheme known to distributed, and a host
    and a port for tcp and tls.

    Raises
    ------
    InputError
        A malformed address, naming ``--dask``; or distributed is not installed.
    """
    if address == "local":
        return address
    try:
        from distributed.comm import parse_address, parse_host_port
        from distributed.comm.registry import backends
    except ImportError:
        raise InputError(
            "--dask needs the optional dependency: pip install 'v2xsafety[dask]'"
        ) from None
    bad = (
        f"--dask {address!r} is not a scheduler address: expected 'local', "
        "tcp://HOST:PORT or HOST:PORT"
    )
    try:
        scheme, loc = parse_address(address)
        if scheme not in backends:
            raise InputError(f"{bad} (unknown protocol {scheme!r})")
        if scheme in ("tcp", "tls"):
            host, port = parse_host_port(loc)
            if not host or any(c.isspace() for c in host) or not 0 < int(port) < 65536:
                raise InputError(bad)
    except ValueError as exc:
        if isinstance(exc, InputError):
            raise
        raise InputError(f"{bad} ({exc})") from None
    return address


def _run_dask(
    address: str,
    base: dict[str, Any],
    jobs: list[_Job],
    pending: list[int],
    n_runs: int,
    finished: Callable[[int, dict[str, Any]], None],
    wrap: Callable[..., Any],
    reused: int,
    setup: Callable[[], Any] | None = None,
) -> None:
    try:
        from dask.distributed import Client, LocalCluster
    except ImportError:
        raise InputError(
            "--dask needs the optional dependency: pip install 'v2xsafety[dask]'"
        ) from None
    if address == "local":
        with (
            LocalCluster(processes=True, threads_per_worker=1) as cluster,
            Client(cluster) as client,
        ):
            _submit(client, base, jobs, pending, n_runs, finished, wrap, reused, setup)
        return
    check_dask_address(address)
    try:
        client = Client(address, timeout=DASK_CONNECT_TIMEOUT_S)
    except (OSError, TimeoutError) as exc:
        raise InputError(
            f"the Dask scheduler at {address} cannot be reached ({exc}): start it "
            "(dask scheduler) or use --dask local"
        ) from None
    except ValueError as exc:
        raise InputError(f"--dask {address!r} is not a scheduler address: {exc}") from None
    with client:
        _submit(client, base, jobs, pending, n_runs, finished, wrap, reused, setup)


def _submit(
    client: Any,
    base: dict[str, Any],
    jobs: list[_Job],
    pending: list[int],
    n_runs: int,
    finished: Callable[[int, dict[str, Any]], None],
    wrap: Callable[..., Any],
    reused: int,
    setup: Callable[[], Any] | None = None,
) -> None:
    """Submit the pending points; write each as it completes, in whatever order."""
    from dask.distributed import as_completed

    futures = {}
    for i in pending:
        job = jobs[i]
        fut = client.submit(
            _point_stats, base, job.overrides, job.scheme, n_runs, setup,
            key=f"v2xsafety-point-{job.key}", retries=2, pure=False,
        )  # fmt: skip
        futures[fut] = i
    for fut in wrap(as_completed(futures), total=len(pending), initial=reused):
        i = futures[fut]
        try:
            st = fut.result()
        except InputError:
            raise
        except Exception as exc:  # a worker died more often than the retries allow, ...
            job = jobs[i]
            raise InputError(
                f"sweep point {', '.join(job.overrides)} [{job.scheme}] failed on the Dask "
                f"cluster ({type(exc).__name__}: {exc}); finished points are kept in the "
                "parts directory: rerun the same command to resume"
            ) from None
        finished(i, st)
        fut.release()
