"""The Sec. 4 bound against simulation, drawn (:mod:`v2xsafety.analysis.validation`)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from v2xsafety.comm.models import scheme_colour, scheme_names
from v2xsafety.errors import InputError
from v2xsafety.plots.figures import plt, save_figure

__all__ = ["bound_figure"]


def bound_figure(result: dict[str, Any], out_dir: str | Path) -> list[Path]:
    """Scatter of analytic vs simulated standstill gap (PNG + PDF) in ``out_dir``.

    ``result``: what :func:`v2xsafety.analysis.validation.bound_vs_simulation` returns.
    """
    r = result["rows"]
    free = ~r["collision"].astype(bool)
    if not free.any():
        raise InputError(
            "bound-vs-simulation figure: no collision-free run with a danger inside "
            "sim.horizon_s to plot (check danger.mode, danger.rate_per_s and the gaps)"
        )
    fig, axes = plt.subplots(1, 2, figsize=(10, 4.2))
    for ax, key, title in (
        (axes[0], "envelope_m", "envelope at the simulated peak slip"),
        (axes[1], "bound_m", "corrected eq. (final_relative_distance)"),
    ):
        is_random = r["random"].astype(bool)
        for s in [s for s in scheme_names() if s in set(r["scheme"].tolist())]:
            for src, member, mk in (("scenario", ~is_random, "o"), ("random", is_random, ".")):
                sel = free & (r["scheme"] == s) & member
                if sel.any():
                    ax.scatter(r["final_gap_m"][sel], r[key][sel], s=18 if mk == "o" else 10,
                               marker=mk, color=scheme_colour(s), label=f"{s} ({src})")  # fmt: skip
        lo = float(min(r["final_gap_m"][free].min(), r[key][free].min(), 0.0))
        hi = float(max(r["final_gap_m"][free].max(), r[key][free].max()))
        ax.plot([lo, hi], [lo, hi], "k--", lw=1, label="analytic = simulated")
        ax.set_xlabel("simulated standstill gap [m]")
        ax.set_ylabel("analytic standstill gap [m]")
        ax.set_title(title, fontsize=10)
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=7, loc="upper left")
    return save_figure(fig, Path(out_dir) / "bound_vs_simulation")
