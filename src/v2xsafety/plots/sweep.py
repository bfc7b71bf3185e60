"""Safety maps of a parameter sweep: curves (one swept key) or heat maps (two keys).

Axes are labelled in words with units (:func:`axis_label`); slip and lateral grip
are shown in percent, braking slip positive as in the tables; heat maps state the
runs per cell and mark the cells whose P(collision) is not resolved against the
thresholds :data:`P_THRESHOLDS` (its Clopper-Pearson 95 % interval straddles one) by
hatching, and write in each cell the collided runs over the runs (up to
:data:`MAX_LABELLED_CELLS` cells), so a hatched cell with "0/50" reads as "no collision seen,
too few runs to tell below 1 %", not as a collision mark.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.patheffects as pe  # noqa: E402
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.patches import Rectangle  # noqa: E402

from v2xsafety.experiments.sweep import SweepResult  # noqa: E402
from v2xsafety.plots.figures import save_figure, scheme_style  # noqa: E402

__all__ = ["sweep_figures", "axis_label", "AXIS_LABELS", "P_THRESHOLDS", "GAP_CLIP_M"]

#: The shown statistics: label and the factor from the table's unit to the shown one.
STATS = {
    "collision_probability": ("P(collision) [-]", 1.0),
    "max_slip_mean": ("mean peak braking slip, worse axle [%]", 100.0),
    "lateral_reserve_mean": ("mean lateral grip left, weakest axle [%]", 100.0),
    "min_gap_m_mean": ("mean minimum gap, bumper to bumper [m]", 1.0),
}
#: Thresholds of P(collision) against which heat-map cells are checked.
P_THRESHOLDS = (0.01, 0.5)
#: The minimum-gap colour scale ends here [m]: below 0 the bodies overlap after contact.
GAP_CLIP_M = -0.5
#: Heat-map panels with at most this many cells get their collision counts written in.
MAX_LABELLED_CELLS = 150


def _edges(c: np.ndarray) -> np.ndarray:
    """Cell edges around the centres ``c`` (midpoints; half a step beyond the ends)."""
    c = np.asarray(c, dtype=float)
    if c.size == 1:
        return np.array([c[0] - 0.5, c[0] + 0.5])
    mid = 0.5 * (c[1:] + c[:-1])
    return np.concatenate([[2 * c[0] - mid[0]], mid, [2 * c[-1] - mid[-1]]])

#: Words and units of the keys one usually sweeps; other keys get the schema's text.
AXIS_LABELS = {
    "danger.lead_decel_mps2": "lead deceleration [m/s²]",
    "platoon.initial_gaps_m": "initial distance, CG to CG [m]",
    "platoon.initial_speeds_kph": "initial speed [km/h]",
    "tyre.friction_scale": "road friction scale [-]",
    "comm.arrival_rate_hz": "LTE arrival rate λ [1/s]",
    "comm.service_rate_hz": "LTE service rate μ [1/s]",
    "comm.penetration": "share of equipped followers [-]",
    "comm.loss_prob": "packet loss probability [-]",
    "comm.reaction_time_s": "driver reaction time [s]",
    "comm.slice_latency_max_s": "largest slice latency [s]",
    "controller.time_headway_s": "time headway [s]",
    "controller.sample_time_s": "controller sample time [s]",
    "acc.time_gap_s": "ACC time gap [s]",
}
_UNITS = {"m/s^2": "m/s²", "": "-"}


def axis_label(key: str) -> str:
    """A swept key (``section.key`` or ``section.key[i]``) in words with its unit.

    From :data:`AXIS_LABELS`, else from the scenario schema's description and unit,
    else the key itself.  ``platoon.initial_speeds_kph[1]`` reads "initial speed of
    vehicle 1 [km/h]".
    """
    path, _, idx = key.partition("[")
    idx = idx.rstrip("]")
    label = AXIS_LABELS.get(path)
    if label is None:
        label = _schema_label(path) or key
    if idx:
        what = "vehicle" if "speed" in path else "gap"
        words, _, unit = label.rpartition(" [")
        label = f"{words} of {what} {idx} [{unit}" if words else f"{label} ({what} {idx})"
    return label


def _schema_label(path: str) -> str | None:
    import dataclasses

    from v2xsafety.scenario import load_scenario

    try:
        sec, name = path.split(".")
        params = getattr(load_scenario(None), sec)
        meta = {f.name: f.metadata for f in dataclasses.fields(params)}[name]
    except (ValueError, AttributeError, KeyError, TypeError):
        return None
    doc = meta.get("doc") or name
    unit = _UNITS.get(meta.get("unit", ""), meta.get("unit", ""))
    return f"{doc} [{unit}]"


def sweep_figures(res: SweepResult, out_dir: Path) -> list[Path]:
    """Heat maps (two swept keys) or curves (one key) of the main statistics."""
    if len(res.axes) not in (1, 2):
        return []
    schemes = list(dict.fromkeys(res.columns["scheme"]))
    runs = sorted(set(res.columns["n_runs"]))
    runs_text = ", ".join(f"{r:,}" for r in runs)
    paths: list[Path] = []
    for stat, (label, scale) in STATS.items():
        draw = _curves if len(res.axes) == 1 else _heat_maps
        fig, title = draw(res, stat, label, scale, schemes, runs_text)
        fig.suptitle(title)
        paths += save_figure(fig, out_dir / f"sweep_{stat}")
    return paths


def _curves(res: SweepResult, stat: str, label: str, scale: float, schemes, runs_text: str):
    """One swept key: ``stat`` against it, a curve per scheme; the figure and its title."""
    fig, ax = plt.subplots(figsize=(6.5, 4.2), layout="constrained")
    x = np.asarray(res.axes[0].values)
    for s in schemes:
        style = scheme_style(s)
        ax.plot(x, scale * res.grid(stat, s), lw=1.2, **style)
        if stat == "collision_probability":
            lo = res.grid("collision_probability_ci95_low", s)
            hi = res.grid("collision_probability_ci95_high", s)
            ax.fill_between(x, lo, hi, color=style["color"], alpha=0.15, lw=0)
    if stat == "min_gap_m_mean":
        ax.axhline(0.0, color="k", lw=0.8)
    ax.set_xlabel(axis_label(res.axes[0].key))
    ax.set_ylabel(label)
    ax.grid(alpha=0.3)
    ax.legend()
    title = f"sweep: {label}, {runs_text} runs per point"
    if stat == "collision_probability":
        title += " (band: Clopper-Pearson 95 %)"
    return fig, title


def _heat_maps(res: SweepResult, stat: str, label: str, scale: float, schemes, runs_text: str):
    """Two swept keys: a heat map of ``stat`` per scheme; the figure and its title."""
    fig, axes = plt.subplots(
        1, len(schemes), figsize=(4.4 * len(schemes), 4.2), sharey=True, squeeze=False,
        layout="constrained",
    )  # fmt: skip
    axes = axes[0]
    grids = {s: scale * res.grid(stat, s) for s in schemes}
    vals = np.concatenate([g.ravel() for g in grids.values()])
    vmin, vmax = float(np.nanmin(vals)), float(np.nanmax(vals))
    cbar_label, extend = label, "neither"
    if stat == "collision_probability":
        vmin, vmax = 0.0, max(vmax, 1e-3)
    if stat == "min_gap_m_mean" and vmin < GAP_CLIP_M:
        # a deep overlap after contact would stretch the scale over the safe cells
        vmin, extend = GAP_CLIP_M, "min"
        cbar_label = f"{label}\n(below {GAP_CLIP_M:g} m, after contact: clipped)"
    x, y = np.asarray(res.axes[1].values), np.asarray(res.axes[0].values)
    unresolved = False
    for ax, s in zip(axes, schemes, strict=True):
        im = ax.pcolormesh(x, y, grids[s], shading="nearest", vmin=vmin, vmax=vmax,
                           cmap="viridis")  # fmt: skip
        if stat == "collision_probability":
            unresolved |= _mark_collision_cells(ax, res, s, x, y, grids[s])
        ax.set_title(s)
        ax.set_xlabel(axis_label(res.axes[1].key))
    axes[0].set_ylabel(axis_label(res.axes[0].key))
    fig.colorbar(im, ax=list(axes), label=cbar_label, extend=extend)
    title = f"sweep: {label}, {runs_text} runs per cell"
    if stat == "collision_probability":
        th = " or ".join(f"{p:g}" for p in P_THRESHOLDS)
        title += (f"\nhatched: 95 % Clopper-Pearson interval straddles {th} (too few "
                  "runs to tell); numbers: collided runs / runs" if unresolved
                  else f"\nevery cell's 95 % interval clear of {th}")  # fmt: skip
    return fig, title


def _mark_collision_cells(ax, res: SweepResult, s: str, x, y, grid) -> bool:
    """Hatch the cells whose 95 % interval straddles a threshold and, on small grids,
    write collided runs / runs in each; whether any cell is hatched (unresolved)."""
    lo = res.grid("collision_probability_ci95_low", s)
    hi = res.grid("collision_probability_ci95_high", s)
    mask = np.zeros(lo.shape, dtype=bool)
    for p in P_THRESHOLDS:
        mask |= (lo < p) & (hi > p)
    if mask.any():  # hatched: not resolved (not a collision mark)
        xe, ye = _edges(x), _edges(y)
        for yi, xi in zip(*np.nonzero(mask), strict=True):
            ax.add_patch(Rectangle(
                (xe[xi], ye[yi]), xe[xi + 1] - xe[xi], ye[yi + 1] - ye[yi],
                fill=False, hatch="///", edgecolor="0.8", lw=0.0))  # fmt: skip
    if mask.size <= MAX_LABELLED_CELLS:
        n_r = res.grid("n_runs", s)
        k = np.rint(grid * n_r).astype(int)
        for (yi, xi), kk in np.ndenumerate(k):
            ax.text(x[xi], y[yi], f"{kk}/{int(n_r[yi, xi])}", ha="center",
                    va="center", fontsize=7, color="white",
                    path_effects=[pe.withStroke(linewidth=1.5, foreground="k")])  # fmt: skip
    return bool(mask.any())
