"""The platoon of one run over time (``v2xsafety run --figure DIR``).

Three panels sharing the time axis: the bumper-to-bumper gap of every follower to its
predecessor, the speed and the measured acceleration of every vehicle, each vehicle in
its own colour.  The danger's detection is a grey line; the warning's arrival at each
follower is a marker in its colour on every panel (a follower that never receives it is
listed as such).  Drawn from run 0, the run whose trace ``run`` keeps; the figure says so.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from v2xsafety.plots.figures import plt, save_figure

__all__ = ["run_figure"]


def _colours(n: int) -> list:
    cmap = plt.get_cmap("viridis")
    return [cmap(0.9 * i / max(n - 1, 1)) for i in range(n)]


def run_figure(res, out_dir: str | Path, *, n_runs: int | None = None) -> list[Path]:
    """Gap, speed and acceleration of every vehicle over time, PNG + PDF in ``out_dir``.

    Parameters
    ----------
    res : PlatoonResult
        A result with the trace of run 0 (``n_trace >= 1``).
    out_dir : str or Path
        Existing output directory.
    n_runs : int, optional
        Runs of the command, said in the figure's note (default: the result's).

    Returns
    -------
    list of Path
        ``run.png`` and ``run.pdf``.
    """
    from v2xsafety.vehicle.braking import vehicle_lengths

    out = Path(out_dir)
    sc = res.scenario
    n = sc.platoon.n_vehicles
    t = res.time_s
    traces = [res.vehicle_trace(i) for i in range(n)]
    lengths = vehicle_lengths(sc)
    colours = _colours(n)
    t_danger = float(res.extras["danger_time_s"][0])
    warned = np.asarray(res.extras["warned"][0], dtype=bool)  # followers 1..n-1
    delay = res.metrics["warning_delay_s"][0]

    fig, (ax_gap, ax_v, ax_a) = plt.subplots(3, 1, figsize=(9.5, 9.0), sharex=True)
    _plot_vehicles((ax_gap, ax_v, ax_a), t, traces, lengths, colours)
    unwarned = []
    if np.isfinite(t_danger):
        unwarned = _mark_warnings((ax_gap, ax_v, ax_a), t, traces, lengths, colours,
                                  t_danger, warned, delay)  # fmt: skip
    _labels((ax_gap, ax_v, ax_a), unwarned)
    _title_and_note(fig, res, n_runs)
    return save_figure(fig, out / "run")


def _labels(axes, unwarned: list[int]) -> None:
    """The zero-gap line, the legends (the danger and warning marks, the unwarned
    followers) beside the axes, the axis labels."""
    ax_gap, ax_v, ax_a = axes
    ax_gap.axhline(0.0, color="tab:red", lw=1.0)
    ax_gap.plot([], [], color="0.5", ls=":", label="danger detected by the lead")
    ax_gap.plot([], [], marker="v", ms=8, color="0.7", mec="k", mew=0.6, ls="none",
                label="warning received")  # fmt: skip
    if unwarned:
        which = ", ".join(str(m) for m in unwarned)
        word = "follower" if len(unwarned) == 1 else "followers"
        ax_gap.plot([], [], ls="none", label=f"not warned: {word} {which}")
    ax_gap.set_ylabel("gap, bumper to bumper [m]")
    ax_v.set_ylabel("speed [km/h]")
    ax_a.set_ylabel("measured acceleration [m/s$^2$]")
    ax_a.set_xlabel("time [s]")
    for ax in axes:
        ax.grid(alpha=0.3)
        ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8, frameon=False)


def _title_and_note(fig, res, n_runs: int | None) -> None:
    """The title (scenario, scheme, law) and the note naming the run drawn."""
    sc = res.scenario
    runs = int(res.run_ids.shape[0]) if n_runs is None else int(n_runs)
    fig.suptitle(
        f"{sc.name} [{res.scheme}], controller.law = {sc.controller.law!r}: "
        f"every vehicle over time"
    )
    note = f"run {int(res.run_ids[0])} (seed {sc.sim.seed})"
    if runs > 1:
        note += f", one of {runs} runs: the summary covers them all"
    fig.text(0.01, 0.0, note, fontsize=8, ha="left", va="top", color="0.3")


def _plot_vehicles(axes, t, traces, lengths, colours) -> None:
    """Each vehicle's speed and acceleration, and each follower's gap, over time."""
    ax_gap, ax_v, ax_a = axes
    for i, tr in enumerate(traces):
        name = "lead" if i == 0 else f"follower {i}"
        ax_v.plot(t, 3.6 * tr["speed_mps"], color=colours[i], lw=1.2, label=name)
        ax_a.plot(t, tr["accel_mps2"], color=colours[i], lw=1.0, label=name)
        if i > 0:
            x_pred = traces[i - 1]["position_m"]
            gap = x_pred - tr["position_m"] - 0.5 * (lengths[i - 1] + lengths[i])
            ax_gap.plot(t, gap, color=colours[i], lw=1.2, label=f"{name} to its predecessor")


def _mark_warnings(axes, t, traces, lengths, colours, t_danger, warned, delay) -> list[int]:
    """The danger's instant on every panel and a mark where each follower received the
    warning; the followers never warned."""
    ax_gap, ax_v, ax_a = axes
    for ax in axes:
        ax.axvline(t_danger, color="0.5", lw=1.0, ls=":")
    unwarned = []
    for m in range(1, len(traces)):
        if not warned[m - 1] or not np.isfinite(delay[m]):
            unwarned.append(m)
            continue
        ta = t_danger + float(delay[m])
        k = min(int(np.searchsorted(t, ta)), t.size - 1)
        x_pred = traces[m - 1]["position_m"][k]
        gap_k = x_pred - traces[m]["position_m"][k] - 0.5 * (lengths[m - 1] + lengths[m])
        for ax, y in ((ax_gap, gap_k), (ax_v, 3.6 * traces[m]["speed_mps"][k]),
                      (ax_a, traces[m]["accel_mps2"][k])):  # fmt: skip
            ax.plot([ta], [y], marker="v", ms=8, color=colours[m], mec="k", mew=0.6,
                    ls="none", zorder=5)  # fmt: skip
    return unwarned
