"""Cell load over time (``v2xsafety traffic --out``)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from v2xsafety.plots.figures import plt, save_figure

__all__ = ["cell_load_figure"]


def cell_load_figure(
    load, service_rate_hz: float, out_dir: str | Path, mean_in_system: np.ndarray | None = None
) -> list[Path]:
    """Vehicles in range and the arrival rate against mu, PNG + PDF in ``out_dir``.

    Parameters
    ----------
    load : CellLoad
        From :func:`v2xsafety.traffic.cell_load`.
    service_rate_hz : float
        The base station's service rate mu [1/s], drawn as the stability limit.
    out_dir : str or Path
        Output directory.
    mean_in_system : ndarray, optional
        E[N(t)] of the transient queue (docs/model.md (8.3)), drawn in a third panel.

    Returns
    -------
    list of Path
        ``cell_load.png`` and ``cell_load.pdf``.
    """
    rows = 2 if mean_in_system is None else 3
    fig, axes = plt.subplots(rows, 1, figsize=(8, 2.6 * rows), sharex=True)
    a1, a2 = axes[0], axes[1]
    t = load.time_s
    warm = t[load.warmup_steps - 1] if load.warmup_steps > 0 else 0.0
    a1.step(t, load.vehicles_in_range, where="post", color="tab:blue", lw=1)
    a1.set_ylabel("vehicles in the cell [-]")
    a2.step(t, load.arrival_rate_hz, where="post", color="tab:orange", lw=1, label="λ(t)")
    a2.axhline(service_rate_hz, color="k", ls="--", lw=1, label="service rate μ")
    lam = load.arrival_rate_hz[load.steady]
    if lam.size:
        a2.axhline(float(np.mean(lam)), color="tab:orange", ls=":", lw=1, label="mean λ")
    a2.set_ylabel("arrival rate [1/s]")
    if mean_in_system is not None:
        a3 = axes[2]
        a3.step(t, mean_in_system, where="post", color="tab:red", lw=1)
        a3.set_ylabel("mean packets in queue [-]")
    axes[-1].set_xlabel("time [s]")
    for ax in axes:
        ax.axvspan(0.0, warm, color="0.9", lw=0)
        ax.grid(alpha=0.3)
    a2.legend(fontsize=8, loc="lower right")
    a1.set_title("SUMO highway: load of the LTE base station (grey: warm-up)", fontsize=10)
    fig.tight_layout()
    return save_figure(fig, Path(out_dir) / "cell_load")
