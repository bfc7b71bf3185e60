"""Outcome against the warning delay, with the budget marked (``v2xsafety budget --figure``)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from v2xsafety.io import write_table
from v2xsafety.plots.figures import plt, save_figure

__all__ = ["budget_figure"]


def _x_limit(budget) -> float | None:
    """The shown delay range's upper end [ms]: twice the largest budget or first unsafe
    delay (at most the scanned range); None: the whole range."""
    crit = [b.critical_delay_s for b in budget.followers]
    slip_crit = [b.critical_delay_s for b in budget.slip] if budget.slip else []
    marks = [c for c in crit + slip_crit if c is not None]
    firsts = [b.first_unsafe_s for b in budget.followers if b.first_unsafe_s is not None]
    return 1e3 * min(budget.max_delay_s, 2.0 * max(marks + firsts)) if marks + firsts else None


def _curves(budget, ax_gap, ax_slip) -> None:
    """Per follower: minimum gap and peak slip against the delay, its budgets marked
    (solid: no collision; dashed: the slip limit)."""
    d_ms = budget.delays_s * 1e3
    n_f = budget.min_gap_m.shape[1]
    crit = [b.critical_delay_s for b in budget.followers]
    slip_crit = [b.critical_delay_s for b in budget.slip] if budget.slip else []
    cmap = plt.get_cmap("viridis")
    for j in range(n_f):
        colour = cmap(j / max(n_f - 1, 1)) if n_f > 1 else "tab:blue"
        label = f"follower {j + 1}"
        ax_gap.plot(d_ms, budget.min_gap_m[:, j], ".-", color=colour, ms=3, lw=1, label=label)
        ax_slip.plot(d_ms, 100 * budget.peak_slip[:, j], ".-", color=colour, ms=3, lw=1)
        for ax in (ax_gap, ax_slip):
            if crit[j] is not None:
                ax.axvline(1e3 * crit[j], color=colour, ls="-", lw=1.2, alpha=0.8)
            if slip_crit and slip_crit[j] is not None:
                ax.axvline(1e3 * slip_crit[j], color=colour, ls="--", lw=1.2, alpha=0.8)


def _limits_and_legends(budget, ax_gap, ax_slip) -> None:
    """The collision and slip limit lines, the legends beside the axes, the labels."""
    ax_gap.axhline(0.0, color="tab:red", lw=1.0, label="collision (gap 0)")
    if budget.max_slip is not None:
        ax_slip.axhline(100 * budget.max_slip, color="tab:red", lw=1.0, ls="--", label="slip limit")
        ax_slip.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8, frameon=False)
    # the legend entries of the budget lines
    ax_gap.plot([], [], color="0.3", ls="-", label="budget: no collision")
    if budget.slip:
        ax_gap.plot([], [], color="0.3", ls="--", label="budget: slip limit")
    # beside the axes, never over the curves (issue 24: it covered followers 1-3 where
    # their budgets lie)
    ax_gap.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8, frameon=False)
    ax_gap.set_ylabel("minimum gap, bumper to bumper [m]")
    ax_slip.set_ylabel("peak braking slip, front or rear [%]")
    ax_slip.set_xlabel("warning delay after the lead's detection [ms]")
    ts_ms = 1e3 * budget.sample_time_s
    ax_gap.set_title(
        f"{budget.scenario.name}: outcome against the warning delay (controller step {ts_ms:g} ms)",
        fontsize=10,
    )


def _zoom(budget, ax_gap, ax_slip, x_hi: float | None) -> None:
    """Show delays up to ``x_hi`` [ms], the gap axis fitted to the gaps shown."""
    if x_hi is None:
        return
    d_ms = budget.delays_s * 1e3
    ax_slip.set_xlim(0.0, x_hi)
    shown = d_ms <= x_hi
    if shown.any():
        g = budget.min_gap_m[shown]
        g = g[np.isfinite(g)]
        if g.size:
            pad = 0.05 * (g.max() - g.min() + 1e-9)
            ax_gap.set_ylim(min(g.min(), 0.0) - pad, g.max() + pad)


def _table(budget) -> dict[str, np.ndarray]:
    """One row per scanned delay and follower."""
    n_f = budget.min_gap_m.shape[1]
    return {
        "delay_s": np.repeat(budget.delays_s, n_f),
        "step": np.repeat(budget.steps, n_f),
        "vehicle": np.tile(np.arange(1, n_f + 1), len(budget.delays_s)),
        "collision": budget.collision.reshape(-1),
        "min_gap_m": budget.min_gap_m.reshape(-1),
        "peak_slip": budget.peak_slip.reshape(-1),
    }


def budget_figure(budget, out_dir: str | Path) -> list[Path]:
    """Minimum gap and peak slip over the scanned delays, PNG + PDF + CSV in ``out_dir``.

    Parameters
    ----------
    budget : LatencyBudget
        The result of :func:`v2xsafety.analysis.budget.latency_budget`.
    out_dir : str or Path
        Existing or creatable output directory.

    Returns
    -------
    list of Path
        ``latency_budget.png``, ``.pdf`` and ``.csv`` (one row per scanned delay and
        follower: delay [s], controller step, collision, minimum gap [m], peak slip).
    """
    out = Path(out_dir)
    x_hi = _x_limit(budget)
    fig, (ax_gap, ax_slip) = plt.subplots(2, 1, figsize=(9.0, 6.5), sharex=True)
    _curves(budget, ax_gap, ax_slip)
    _limits_and_legends(budget, ax_gap, ax_slip)
    _zoom(budget, ax_gap, ax_slip, x_hi)
    for ax in (ax_gap, ax_slip):
        ax.grid(alpha=0.3)
    files = save_figure(fig, out / "latency_budget")
    files.append(write_table(out / "latency_budget.csv", _table(budget)))
    return files
