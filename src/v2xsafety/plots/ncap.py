"""Figures of a standard AEB test matrix (``v2xsafety ncap --out DIR``)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from v2xsafety.plots.figures import plt, save_figure

__all__ = ["ncap_figures", "sweep_figure"]


def _condition(r: dict) -> str:
    if r["test"] == "CCRb":
        return f"{r['headway_m']:g} m\n-{r['target_decel_mps2']:g} m/s²"
    load = f"\n{r['load']}" if r.get("load") else ""
    base = f"target\n{r['target_speed_kph']:g} km/h" if r["test"] == "CCRm" else "stationary"
    return base + load


def _grid(test: str, rows: list[dict]):
    """The VUT speeds, the conditions and whether the axes swap (fewer speeds than
    conditions: the speeds run along x)."""
    speeds = sorted({r["vut_speed_kph"] for r in rows})
    conds = list(dict.fromkeys(_condition(r) for r in rows))
    if test == "CCRm" and len(conds) > 1 and not any(r.get("load") for r in rows):
        conds = ["target\n(catalogue)"]  # the target speed follows the VUT's: one column
    return speeds, conds, len(speeds) < len(conds)


def _cell_text(r: dict, v: float) -> str:
    """'ok', or the impact speed with its colour band initial (and P(avoid) if random)."""
    txt = "ok" if r["avoided"] else f"{v:.0f}" + (
        f" {r['colour'][0].upper()}" if r.get("colour") else "")  # fmt: skip
    if 0 < r["p_avoid"] < 1:
        txt += f"\np={r['p_avoid']:.2f}"
    return txt


def _panel(ax, system: str, rows: list[dict], speeds, conds, swap: bool, vmax: float):
    """One system's heat map of graded impact speeds, each cell labelled."""
    n_y, n_x = (len(conds), len(speeds)) if swap else (len(speeds), len(conds))
    z = np.full((n_y, n_x), np.nan)
    for r in rows:
        c = 0 if len(conds) == 1 else conds.index(_condition(r))
        j = speeds.index(r["vut_speed_kph"])
        y, x = (c, j) if swap else (j, c)
        v = r["graded_impact_kph"]
        z[y, x] = v
        ax.text(x, y, _cell_text(r, v), ha="center", va="center", fontsize=7,
                color="black" if v < 0.6 * vmax else "white")  # fmt: skip
    im = ax.imshow(z, origin="lower", aspect="auto", cmap="magma_r", vmin=0.0, vmax=vmax)
    xl, yl = ([f"{v:g}" for v in speeds], conds) if swap else (conds, [f"{v:g}" for v in speeds])
    ax.set_xticks(range(n_x), xl, fontsize=7)
    ax.set_yticks(range(n_y), yl, fontsize=7)
    ax.set_title(system, fontsize=9)
    if swap:
        ax.set_xlabel("VUT speed [km/h]", fontsize=8)
    return im


def _test_figure(result, test: str, rows: list[dict], vmax: float):
    """The figure of one test: one panel per system, a shared colour bar."""
    speeds, conds, swap = _grid(test, rows)
    n_y, n_x = (len(conds), len(speeds)) if swap else (len(speeds), len(conds))
    systems = result.systems
    w = min(max(2.2, 0.9 * n_x + 1.0) * len(systems) + 1.2, 16.0)
    h = min(max(2.8, 0.34 * n_y + 1.6), 10.0)
    fig, axes = plt.subplots(
        1, len(systems), figsize=(w, h), squeeze=False, sharey=True,
        layout="constrained",
    )  # fmt: skip
    im = None
    for ax, s in zip(axes[0], systems, strict=True):
        im = _panel(ax, s, [r for r in rows if r["system"] == s], speeds, conds, swap, vmax)
    if not swap:
        axes[0][0].set_ylabel("VUT speed [km/h]")
    graded = "VUT" if rows[0]["graded_speed"] == "vut" else "relative"
    fig.suptitle(
        f"{result.protocol} {test}: {graded} impact speed [km/h], worst of "
        f"{result.n_phases} sensor phase(s) (ok = avoided)",
        fontsize=10,
    )
    if im is not None:
        fig.colorbar(im, ax=list(axes[0]), shrink=0.8, label="impact speed [km/h]")
    return fig


def ncap_figures(result, out_dir: str | Path) -> list[Path]:
    """One heat map per test: one panel per system, the graded impact speed per cell.

    Rows are the VUT speeds and columns the conditions (CCRb: headway and deceleration;
    R152: the load condition); when a test has fewer speeds than conditions (the 2023
    CCRb: one speed, four conditions) the axes swap, so no panel becomes a strip.  The
    colour is the graded impact speed [km/h] (the worst sensor phase); avoided cells read
    "ok", others their speed and colour band initial.  The warned systems show the rule
    ``result.display_rule`` (the on-board FCW threshold's).  The figure title sits above
    the panel titles (constrained layout).

    Parameters
    ----------
    result : NcapResult
        :func:`v2xsafety.experiments.ncap.run_matrix`'s result.
    out_dir : str or Path
        Output directory (created if needed).

    Returns
    -------
    list of Path
        ``ncap_<protocol>_<test>.png`` and ``.pdf`` per test.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths: list[Path] = []
    rule = result.display_rule
    rows_all = [r for r in result.rows if r["v2x_rule"] in (None, rule)]
    vmax = max([r["graded_impact_kph"] for r in rows_all] + [1.0])
    for test in dict.fromkeys(r["test"] for r in rows_all):
        fig = _test_figure(result, test, [r for r in rows_all if r["test"] == test], vmax)
        paths += save_figure(fig, out / f"ncap_{result.protocol}_{test}")
    return paths


def sweep_figure(result, sweep: list[dict], out_dir: str | Path) -> list[Path]:
    """The V2X benefit against the danger threshold: one panel per test group.

    Left axis: mean graded impact speed removed by the warning [km/h] per warned system;
    the on-board FCW threshold (``aeb.fcw_ttc_s``) is among the thresholds.  CCRb's rule
    (the brake onset) has no threshold and is left out.

    Returns
    -------
    list of Path
        ``ncap_<protocol>_v2x_sweep.png`` and ``.pdf``.
    """
    out = Path(out_dir)
    tests = [t for t in dict.fromkeys(x["test"] for x in sweep) if t != "CCRb"]
    fig, axes = plt.subplots(1, max(len(tests), 1), figsize=(4.2 * max(len(tests), 1), 3.4),
                             squeeze=False, layout="constrained")  # fmt: skip
    for ax, test in zip(axes[0], tests, strict=False):
        for s in dict.fromkeys(x["system"] for x in sweep):
            pts = sorted((x["threshold"], x["benefit_kph"], x["avoided"], x["cells"])
                         for x in sweep if x["system"] == s and x["test"] == test)  # fmt: skip
            if not pts:
                continue
            thr, ben = [p[0] for p in pts], [p[1] for p in pts]
            # the AEB@FCW baseline: no V2X, partial braking from its own FCW threshold
            ax.plot(thr, ben, marker="s" if s == "AEB@FCW" else "o",
                    label=f"{s} (no V2X: partial braking at the FCW threshold)"
                    if s == "AEB@FCW" else s)  # fmt: skip
        onboard = [
            x["threshold"]
            for x in sweep
            if x["v2x_rule"] == result.display_rule and x["threshold"] is not None
        ]
        if onboard:
            ax.axvline(onboard[0], color="grey", ls="--", lw=1, label="on-board FCW threshold")
        ax.set_xlabel("danger threshold: true TTC [s]")
        ax.set_ylabel("impact speed removed [km/h]")
        ax.set_title(test, fontsize=9)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    fig.suptitle(f"{result.protocol}: V2X benefit against the road side's TTC threshold",
                 fontsize=10)  # fmt: skip
    return save_figure(fig, out / f"ncap_{result.protocol}_v2x_sweep")
