"""Magnitude plots of the spacing-error responses (``v2xsafety stability --figure``)."""

from __future__ import annotations

import textwrap
from pathlib import Path

import numpy as np

from v2xsafety.control import linear as L
from v2xsafety.control.consensus import adjacency
from v2xsafety.control.string_stability import warned_law_note
from v2xsafety.io import write_table
from v2xsafety.plots.figures import plt, save_figure
from v2xsafety.scenario.parts import law_warning_response

__all__ = ["string_stability_figure"]

_TITLES = {
    "held": "held loop (the engine's: ZOH at T_s, drive lag)",
    "continuous": "continuous loop, ideal actuators (eq. (2))",
}


def string_stability_figure(scenario, n_vehicles: int, out_dir: str | Path) -> list[Path]:
    """|G_i(jω)| per follower for θ = 0 and θ = 1, held and continuous loops.

    Parameters
    ----------
    scenario : Scenario
        Its law (``controller.law``), vehicles and controller (docs/model.md section 7).
    n_vehicles : int
        Vehicles in the string, the lead included.
    out_dir : str or Path
        Existing or creatable output directory.

    Returns
    -------
    list of Path
        ``string_stability.png``/``.pdf`` (held loop, up to Nyquist π/T_s),
        ``string_stability_continuous.png``/``.pdf`` and ``string_stability.csv``
        (ω [rad/s], |G_i| [s^2] per loop, θ and follower; NaN above Nyquist).
    """
    c = scenario.controller
    n = int(n_vehicles)
    W = adjacency(n, c.topology)
    veh = L.vehicle_lags(scenario, n)
    ts = c.sample_time_s
    nyq = np.pi / ts
    # the analysis' frequencies (control/string_stability.py): from 1e-3 rad/s to 1e3 rad/s
    # or Nyquist, whichever is higher; the held loop's columns are NaN above Nyquist
    w = np.logspace(-3.0, np.log10(max(1e3, nyq)), 1201)
    table: dict[str, np.ndarray] = {"omega_rad_s": w}
    files: list[Path] = []
    for loop in ("held", "continuous"):
        fig, axes = plt.subplots(1, 2, figsize=(10, 4.2), sharey=True)
        for ax, theta, title in ((axes[0], 0.0, "base gains (θ = 0)"),
                                 (axes[1], 1.0, "with the add-on (θ = 1)")):  # fmt: skip
            note = warned_law_note(scenario) if theta else None
            if note is not None and law_warning_response(scenario) is not None:
                _note_panel(ax, note, w)
                continue
            lin = L.law_linearization(scenario, n, W, theta, veh.speed_mps)
            ok = w <= nyq if loop == "held" else np.ones(w.size, dtype=bool)
            G = np.full((w.size, n - 1), np.nan)
            G[ok] = np.abs(L.Loop(lin, veh, c.time_headway_s, loop, ts).response(w[ok])["e"])
            _gain_panel(ax, w, G, title)
            for i in range(n - 1):
                table[f"{loop}_theta{int(theta)}_follower{i + 1}_abs_G_s2"] = G[:, i]
        axes[0].set_ylabel(r"$|G_i|$: spacing error per lead acceleration [m/(m/s²)]")
        axes[0].legend(fontsize=7)
        fig.suptitle(
            f"{_TITLES[loop]}: law {lin.name}, {c.topology}, time gap {lin.time_gap_s:g} s, "
            f"T_s = {ts:g} s",
            fontsize=10,
        )
        fig.tight_layout()
        stem = "string_stability" if loop == "held" else "string_stability_continuous"
        files += save_figure(fig, Path(out_dir) / stem)
    files.append(write_table(Path(out_dir) / "string_stability.csv", table))
    return files


def _note_panel(ax, note: str, w: np.ndarray) -> None:
    """A panel that says why the warned law has no linearisation to draw."""
    ax.text(0.5, 0.5, textwrap.fill(note, 40), transform=ax.transAxes,
            ha="center", va="center", fontsize=9)  # fmt: skip
    ax.set_title("warned (θ = 1)", fontsize=10)
    ax.set_xscale("log")
    ax.set_xlim(w[0], w[-1])
    ax.set_xlabel("frequency ω [rad/s]")


def _gain_panel(ax, w: np.ndarray, G: np.ndarray, title: str) -> None:
    """|G_i(jω)| of every follower (columns of ``G``) against ω, log-log."""
    cmap = plt.get_cmap("viridis")
    n_f = G.shape[1]
    for i in range(n_f):
        ax.loglog(w, G[:, i], color=cmap(i / max(n_f - 1, 1)), label=f"follower {i + 1}")
    ax.set_xlabel("frequency ω [rad/s]")
    ax.set_title(title, fontsize=10)
    ax.grid(alpha=0.3, which="both")
