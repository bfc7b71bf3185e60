"""Magnitude plot of the spacing-error responses (``v2xsafety stability --figure``)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from v2xsafety.control.consensus import Gains, adjacency
from v2xsafety.control.string_stability import spacing_error_response
from v2xsafety.io import write_table
from v2xsafety.plots.figures import plt, save_figure

__all__ = ["string_stability_figure"]


def string_stability_figure(controller, n_vehicles: int, out_dir: str | Path) -> list[Path]:
    """|G_i(jω)| per follower for θ = 0 and θ = 1, PNG + PDF + CSV in ``out_dir``.

    Parameters
    ----------
    controller : ControllerParams
        Gains, topology and headway.
    n_vehicles : int
        Vehicles in the string, the lead included.
    out_dir : str or Path
        Existing or creatable output directory.

    Returns
    -------
    list of Path
        ``string_stability.png``, ``.pdf`` and ``.csv`` (ω [rad/s], |G_i| [s^2]).
    """
    gains = Gains.from_params(controller)
    W = adjacency(int(n_vehicles), controller.topology)
    w = np.logspace(-2.0, 2.0, 600)
    fig, axes = plt.subplots(1, 2, figsize=(10, 4.2), sharey=True)
    table: dict[str, np.ndarray] = {"omega_rad_s": w}
    cmap = plt.get_cmap("viridis")
    for ax, theta, title in ((axes[0], 0.0, "base gains (θ = 0)"),
                             (axes[1], 1.0, "with the add-on (θ = 1)")):  # fmt: skip
        G = np.abs(spacing_error_response(gains, W, w, theta, controller.time_headway_s))
        m = G.shape[1]
        for i in range(m):
            ax.loglog(w, G[:, i], color=cmap(i / max(m - 1, 1)), label=f"follower {i + 1}")
            table[f"theta{int(theta)}_follower{i + 1}_abs_G_s2"] = G[:, i]
        ax.set_xlabel("frequency ω [rad/s]")
        ax.set_title(title, fontsize=10)
        ax.grid(alpha=0.3, which="both")
    axes[0].set_ylabel(r"$|G_i(j\omega)|$: spacing error per lead acceleration [m/(m/s²)]")
    axes[0].legend(fontsize=7)
    fig.suptitle(
        f"{controller.topology}, h = {controller.time_headway_s:g} s, gains per "
        f"{controller.gain_unit}",
        fontsize=10,
    )
    fig.tight_layout()
    files = save_figure(fig, Path(out_dir) / "string_stability")
    files.append(write_table(Path(out_dir) / "string_stability.csv", table))
    return files
