"""The paper's figures (Sec. 5, Figs. 2-5) from simulated traces.

Matplotlib is used with the non-interactive Agg backend; every figure is
written as PNG and PDF, atomically.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from v2xsafety.comm.models import scheme_colour, scheme_names  # noqa: E402
from v2xsafety.experiments.engine import SLIP_MIN_SPEED  # noqa: E402
from v2xsafety.experiments.result import PlatoonResult  # noqa: E402
from v2xsafety.io import atomic_path  # noqa: E402
from v2xsafety.vehicle.combined_slip import lateral_reduction  # noqa: E402

__all__ = [
    "SCHEME_COLORS",
    "scheme_style",
    "save_figure",
    "gap_figure",
    "case1_figures",
    "case2_figures",
    "paper_figures",
    "lateral_reserve_figure",
]


class _SchemeColours(Mapping):
    """Scheme name (any letter case) -> its model's colour, read from the registry."""

    def __getitem__(self, name: str) -> str:
        from v2xsafety.errors import InputError

        try:
            return scheme_colour(name)
        except InputError:
            raise KeyError(name) from None

    def __iter__(self):
        return iter(scheme_names())

    def __len__(self) -> int:
        return len(scheme_names())


#: Colour of every registered scheme (:attr:`DeliveryModel.colour`), a live view.
SCHEME_COLORS: Mapping[str, str] = _SchemeColours()
LEAD_COLOR = "tab:blue"
T_MAX = 8.0  # [s] shown time window

# line style and marker per scheme, so that curves that coincide stay distinguishable
# (V2I and SV2I often overlap) also in greyscale print
_STYLES = {
    "NC": ("-", "o"),
    "V2I": ("--", "s"),
    "SV2I": ((0, (1.0, 1.2)), "^"),
}
_MORE_STYLES = (((0, (6, 2, 1, 2)), "D"), ((0, (3, 1, 1, 1, 1, 1)), "v"), ("-", "P"), ("--", "X"))
#: No timestamps in the files: identical runs write identical figures.
#: (PDF: no CreationDate; PNG: Agg writes only "Software"; SVG, should one be added: no Date.)
_METADATA = {"pdf": {"CreationDate": None}, "png": {}, "svg": {"Date": None}}


def scheme_style(name: str, n_points: int | None = None) -> dict:
    """Matplotlib keywords of a scheme's curve: its colour, a dash pattern and a marker.

    Every built-in scheme has its own dashes and marker; other registered schemes get
    the next pattern of a fixed cycle (by their place in the registry), so overlapping
    curves stay visible.  ``n_points``: markers at about ten places along the curve.
    """
    key = str(name).upper()
    if key in _STYLES:
        ls, marker = _STYLES[key]
    else:
        others = [s for s in scheme_names() if s.upper() not in _STYLES]
        k = others.index(name) if name in others else 0
        ls, marker = _MORE_STYLES[k % len(_MORE_STYLES)]
    style = {"color": scheme_colour(name), "ls": ls, "marker": marker, "ms": 4.5,
             "mfc": "none", "label": name}  # fmt: skip
    if n_points is not None and n_points > 12:
        # staggered by scheme, so markers of coinciding curves do not sit on each other
        step = max(n_points // 10, 1)
        style["markevery"] = (list(_STYLES).index(key) * step // 3 if key in _STYLES else 0, step)
    return style


def save_figure(fig: plt.Figure, stem: Path) -> list[Path]:
    """Write ``stem.png`` and ``stem.pdf`` atomically; close the figure.

    The files carry no creation date, so the same figure gives the same bytes.
    """
    out = []
    for ext in ("png", "pdf"):
        path = stem.with_suffix(f".{ext}")
        with atomic_path(path) as tmp:
            fig.savefig(tmp, format=ext, dpi=150, bbox_inches="tight", metadata=_METADATA[ext])
        out.append(path)
    plt.close(fig)
    return out


def _window(res: PlatoonResult):
    t = res.time_s
    return t, t <= T_MAX


def _scheme_grid(results: Mapping[str, PlatoonResult]):
    """A 2 x (number of schemes) grid of axes sharing time and row scales."""
    n = len(results)
    return plt.subplots(2, n, figsize=(4.2 * n, 6.0), sharex=True, sharey="row")


def run0_note(fig: plt.Figure, results: Mapping[str, PlatoonResult], tag: str) -> None:
    """Say under the figure that its curves are one run (run 0), not the Monte Carlo."""
    res = next(iter(results.values()))
    n = int(res.run_ids.shape[0])
    what = (
        f"one run: the representative run {int(res.run_ids[0])} of {n} Monte Carlo runs "
        f"(seed {res.scenario.sim.seed}); their distributions: {tag}_montecarlo"
        if n > 1
        else f"one run (run {int(res.run_ids[0])}, seed {res.scenario.sim.seed})"
    )
    fig.text(0.01, 0.0, what, fontsize=8, ha="left", va="top", color="0.3")


def _ecdf(ax, x: np.ndarray, scale: float, **style) -> None:
    """The empirical CDF of the finite values of ``x`` (times ``scale``), as steps."""
    v = np.sort(x[np.isfinite(x)]) * scale
    if v.size == 0:
        return
    p = np.arange(1, v.size + 1) / v.size
    ax.step(np.concatenate([[v[0]], v]), np.concatenate([[0.0], p]), where="post", lw=1.2,
            **style)  # fmt: skip


#: The follower-1 distributions a ``reproduce`` Monte Carlo summarises (montecarlo.csv),
#: as (metric, scale, axis label).
MC_PANELS = (
    ("warning_delay_s", 1e3, "warning delay [ms]"),
    ("min_gap_m", 1.0, "minimum gap, bumper to bumper [m]"),
    ("max_slip_front", 100.0, "peak braking slip, front axle [%]"),
    ("max_slip_rear", 100.0, "peak braking slip, rear axle [%]"),
    ("max_decel_mps2", 1.0, "peak deceleration [m/s$^2$]"),
)


def montecarlo_figure(
    results: Mapping[str, PlatoonResult], out_dir: Path, tag: str
) -> list[Path]:
    """The Monte Carlo behind ``montecarlo.csv``: P(collision) of follower i per scheme
    with its Clopper-Pearson 95 % interval, and the empirical CDF over all runs of each
    follower-1 metric the table summarises (mean, p05, p95 marked by the CDF's 0.05 and
    0.95 levels)."""
    from v2xsafety.experiments.summary import clopper_pearson

    fig, axes = plt.subplots(2, 3, figsize=(13.0, 7.0))
    ax = axes[0, 0]
    names = list(results)
    for j, (s, res) in enumerate(results.items()):
        coll = res.metrics["collision"][:, 1] > 0
        n, k = coll.size, int(np.count_nonzero(coll))
        lo, hi = clopper_pearson(k, n)
        p = k / n
        ax.bar(j, p, color=scheme_colour(s), alpha=0.7)
        ax.errorbar(j, p, yerr=[[p - lo], [hi - p]], color="k", capsize=5, lw=1.2)
        ax.annotate(f"{k}/{n}", (j, hi), xytext=(0, 4), textcoords="offset points",
                    ha="center", fontsize=8)  # fmt: skip
    ax.set_xticks(range(len(names)), names)
    ax.set_ylim(0.0, 1.1)
    ax.set_ylabel("P(collision) of follower i, 95 % interval")
    ax.grid(alpha=0.3, axis="y")
    for ax, (m, scale, label) in zip(axes.flat[1:], MC_PANELS, strict=True):
        for s, res in results.items():
            _ecdf(ax, np.asarray(res.metrics[m][:, 1], dtype=float), scale,
                  color=scheme_colour(s), label=s)  # fmt: skip
        for q in (0.05, 0.95):
            ax.axhline(q, color="0.6", lw=0.7, ls=":")
        ax.set_xlabel(label)
        ax.set_ylabel("share of runs at or below")
        ax.set_ylim(0.0, 1.02)
        ax.grid(alpha=0.3)
        ax.legend(loc="best", fontsize=8)
    res = next(iter(results.values()))
    fig.suptitle(
        f"{tag}: the Monte Carlo of {res.run_ids.shape[0]} runs per scheme (seed "
        f"{res.scenario.sim.seed}), follower i"
    )
    fig.tight_layout()
    return save_figure(fig, out_dir / f"{tag}_montecarlo")


def _lead_and_follower(ax, t, w, lead, fol, scheme: str, scale: float = 1.0) -> None:
    """Lead j (blue) and follower i (the scheme's colour) on one axis."""
    ax.plot(t[w], lead[w] * scale, color=LEAD_COLOR, label="lead j")
    ax.plot(t[w], fol[w] * scale, color=scheme_colour(scheme), ls="--", label="follower i")
    ax.grid(alpha=0.3)


def case1_figures(
    results: Mapping[str, PlatoonResult], out_dir: Path, tag: str = "case1"
) -> list[Path]:
    """Fig. 2 (speed and measured acceleration of lead j and follower i per scheme) and
    Fig. 3 (front and rear slip of the follower), for Case 1."""
    paths: list[Path] = []
    fig, axes = _scheme_grid(results)
    for col, (s, res) in enumerate(results.items()):
        t, w = _window(res)
        lead, fol = res.vehicle_trace(0), res.vehicle_trace(1)
        ax = axes[0, col]
        _lead_and_follower(ax, t, w, lead["speed_mps"], fol["speed_mps"], s, scale=3.6)
        ax.set_title(s)
        if col == 0:
            ax.set_ylabel("speed [km/h]")
        ax.legend(loc="upper right", fontsize=8)
        ax = axes[1, col]
        _lead_and_follower(ax, t, w, lead["accel_mps2"], fol["accel_mps2"], s)
        ax.set_xlabel("time since the danger [s]")
        if col == 0:
            ax.set_ylabel("measured acceleration [m/s$^2$]")
    fig.suptitle(f"{tag}: speed and measured acceleration of lead j and follower i")
    run0_note(fig, results, tag)
    paths += save_figure(fig, out_dir / f"{tag}_speed_accel")
    paths += _slip_figure(results, out_dir, tag)
    paths += lateral_reserve_figure(results, out_dir, tag)
    paths += gap_figure(results, out_dir, tag)
    paths += montecarlo_figure(results, out_dir, tag)
    return paths


def _slip_figure(results: Mapping[str, PlatoonResult], out_dir: Path, tag: str) -> list[Path]:
    """Braking slip of follower i per axle, as a positive percentage (the tables' sign)."""
    fig, axes = plt.subplots(2, 1, figsize=(8.0, 6.0), sharex=True, sharey=True)
    for s, res in results.items():
        t, w = _window(res)
        fol = res.vehicle_trace(1)
        for ax, axle in zip(axes, ("front", "rear"), strict=True):
            # the trace has the SAE sign (negative while braking); shown as braking slip > 0
            slip = -100.0 * fol[f"slip_{axle}"][w]
            ax.plot(t[w], slip, lw=1.2, **scheme_style(s, int(w.sum())))
    for ax, axle in zip(axes, ("front", "rear"), strict=True):
        ax.set_ylabel(f"braking slip, {axle} axle [%]")
        ax.grid(alpha=0.3)
        ax.legend(loc="upper right", fontsize=8)
    axes[1].set_xlabel("time since the danger [s]")
    fig.suptitle(f"{tag}: braking slip of follower i, front and rear axle")
    run0_note(fig, results, tag)
    return save_figure(fig, out_dir / f"{tag}_slip")


def lateral_reserve_figure(
    results: Mapping[str, PlatoonResult], out_dir: Path, tag: str
) -> list[Path]:
    """The lateral grip left on each axle of follower i over time, eq. (1.13) of the slip.

    Beyond the paper: its maneuverability argument made visible.  Shown while the
    follower moves faster than the slip metrics' threshold (1 m/s).
    """
    fig, axes = plt.subplots(2, 1, figsize=(8.0, 6.0), sharex=True, sharey=True)
    alpha_deg = 2.0
    for s, res in results.items():
        t, w = _window(res)
        fol = res.vehicle_trace(1)
        tyre = res.scenario.vehicle_sections(1).tyre  # follower i = vehicle 1
        alpha_deg = tyre.reserve_slip_angle_deg
        moving = fol["speed_mps"] >= SLIP_MIN_SPEED
        for ax, axle in zip(axes, ("front", "rear"), strict=True):
            g = lateral_reduction(-np.abs(fol[f"slip_{axle}"]), math.radians(alpha_deg), tyre)
            g = np.where(moving, g, np.nan)
            ax.plot(t[w], 100 * g[w], lw=1.2, **scheme_style(s, int(w.sum())))
    for ax, axle in zip(axes, ("front", "rear"), strict=True):
        ax.set_ylabel(f"lateral grip left, {axle} axle [%]")
        ax.set_ylim(0, 105)
        ax.grid(alpha=0.3)
        ax.legend(loc="lower right", fontsize=8)
    axes[1].set_xlabel("time since the danger [s]")
    fig.suptitle(
        f"{tag}: lateral grip follower i keeps while braking (at {alpha_deg:g} deg slip angle)"
    )
    run0_note(fig, results, tag)
    return save_figure(fig, out_dir / f"{tag}_lateral_reserve")


def case2_figures(
    results: Mapping[str, PlatoonResult], out_dir: Path, tag: str = "case2"
) -> list[Path]:
    """Fig. 4 (positions of both vehicles; requested against measured deceleration of the
    follower) and Fig. 5 (front and rear slip of the follower), for Case 2."""
    paths: list[Path] = []
    fig, axes = _scheme_grid(results)
    for col, (s, res) in enumerate(results.items()):
        t, w = _window(res)
        lead, fol = res.vehicle_trace(0), res.vehicle_trace(1)
        ax = axes[0, col]
        _lead_and_follower(ax, t, w, lead["position_m"], fol["position_m"], s)
        tc = res.metrics["collision_time_s"][0, 1]
        if res.metrics["collision"][0, 1] > 0:
            ax.axvline(tc, color="k", lw=0.8, ls="--")
            ax.annotate(f"collision {tc:.2f} s", (tc, ax.get_ylim()[0]), fontsize=8, xytext=(3, 5),
                        textcoords="offset points")  # fmt: skip
        ax.set_title(s)
        if col == 0:
            ax.set_ylabel("CG position [m]")
        ax.legend(loc="lower right", fontsize=8)
        ax = axes[1, col]
        ax.plot(
            t[w], -fol["requested_accel_mps2"][w], color="k", lw=1.0, ls="--", label="requested"
        )
        ax.plot(t[w], -fol["accel_mps2"][w], color=scheme_colour(s), lw=1.0, label="measured")
        ax.grid(alpha=0.3)
        ax.set_xlabel("time since the danger [s]")
        if col == 0:
            ax.set_ylabel("deceleration of follower i [m/s$^2$]")
        ax.legend(loc="upper right", fontsize=8)
    fig.suptitle(f"{tag}: CG positions, and requested vs measured deceleration of follower i")
    run0_note(fig, results, tag)
    paths += save_figure(fig, out_dir / f"{tag}_position_decel")
    paths += _slip_figure(results, out_dir, tag)
    paths += lateral_reserve_figure(results, out_dir, tag)
    paths += gap_figure(results, out_dir, tag)
    paths += montecarlo_figure(results, out_dir, tag)
    return paths


def gap_figure(results: Mapping[str, PlatoonResult], out_dir: Path, tag: str) -> list[Path]:
    """The bumper-to-bumper gap between lead j and follower i over time, every scheme.

    gap = x_j - x_i - (L_j + L_i) / 2 from the CG positions and the vehicle lengths: the
    collision is where it reaches 0 (the engine's ``collision_time_s``).  Past contact
    the model lets the bodies overlap (negative gap); that part is shaded.
    """
    from v2xsafety.vehicle.braking import vehicle_lengths

    fig, ax = plt.subplots(figsize=(8.0, 4.2))
    for s, res in results.items():
        t, w = _window(res)
        lengths = vehicle_lengths(res.scenario)
        x0, x1 = res.vehicle_trace(0)["position_m"], res.vehicle_trace(1)["position_m"]
        gap = x0 - x1 - 0.5 * (lengths[0] + lengths[1])
        style = scheme_style(s, int(w.sum()))
        ax.plot(t[w], gap[w], lw=1.2, **style)
        if res.metrics["collision"][0, 1] > 0:
            tc = float(res.metrics["collision_time_s"][0, 1])
            ax.plot([tc], [0.0], marker="X", ms=9, color=style["color"], ls="none", zorder=5)
            ax.annotate(f"{s}: collision at {tc:.2f} s", (tc, 0.0), xytext=(6, 8),
                        textcoords="offset points", fontsize=8, color=style["color"])  # fmt: skip
    ax.axhline(0.0, color="k", lw=0.9)
    lo = min(ax.get_ylim()[0], -0.5)
    ax.axhspan(lo, 0.0, color="0.85", zorder=0, label="overlap after contact")
    ax.set_ylim(bottom=lo)
    ax.set_xlabel("time since the danger [s]")
    ax.set_ylabel("gap lead j to follower i, bumper to bumper [m]")
    ax.grid(alpha=0.3)
    ax.legend(loc="upper right", fontsize=8)
    fig.suptitle(f"{tag}: bumper-to-bumper gap (0 = contact)")
    run0_note(fig, results, tag)
    return save_figure(fig, out_dir / f"{tag}_gap")


def paper_figures(results: Mapping[tuple[str, str], PlatoonResult], out_dir: Path) -> list[Path]:
    """Figs. 2-5 of a reproduction: case 1's and case 2's figures under the paper's schemes.

    ``results`` maps (case, scheme) to its result (:attr:`ReproduceResult.results`);
    the drawer :func:`v2xsafety.experiments.paper.reproduce` is handed by the CLI.
    """
    from v2xsafety.comm.params import PAPER_SCHEMES

    files = case1_figures({s: results[("case1", s)] for s in PAPER_SCHEMES}, out_dir)
    return files + case2_figures({s: results[("case2", s)] for s in PAPER_SCHEMES}, out_dir)
