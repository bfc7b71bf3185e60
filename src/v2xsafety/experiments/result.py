"""The result of a batch of platoon runs, with its tables and its summary.

:class:`PlatoonResult` holds what :func:`~v2xsafety.experiments.platoon.simulate_platoon`
measured (per-vehicle metrics, traces, the draws the warnings met) and turns it into the
output tables; its statistics are those of :mod:`v2xsafety.experiments.summary`, which
takes plain arrays and knows nothing of this type (so the two never import each other).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from v2xsafety.errors import InputError
from v2xsafety.experiments.engine import METRICS, TRACE_CHANNELS
from v2xsafety.experiments.summary import FollowerSummary, fmt_p, summarize_metrics
from v2xsafety.tables import nullable
from v2xsafety.vehicle.injury import platoon_injury_risk

if TYPE_CHECKING:
    from v2xsafety.scenario.schema import Scenario

__all__ = ["PlatoonResult"]


@dataclass
class PlatoonResult:
    """Output of :func:`simulate_platoon`.

    Attributes
    ----------
    scenario : Scenario
        The resolved scenario (scheme and law applied; an unregistered law handed in).
    run_ids : ndarray, shape (B,)
        Monte Carlo scenario indices of the runs.
    metrics : dict of str -> ndarray, shape (B, N)
        Per-vehicle metrics (see :data:`v2xsafety.experiments.engine.METRICS`);
        follower metrics are measured against the predecessor.
    time_s : ndarray, shape (S,)
        Sample times of the traces [s].
    traces : ndarray, shape (n_trace, N, S, len(TRACE_CHANNELS))
        Traces of the first ``n_trace`` runs.
    events : dict of str -> ndarray, shape (B, N)
        The events the control law publishes (``ControlLaw.events``, e.g. aeb's
        ``"fcw"`` and ``"brake"``): per run and vehicle the time of the first one [s],
        NaN when it did not happen; empty for a law that publishes none.
    """

    scenario: Scenario
    run_ids: np.ndarray
    metrics: dict[str, np.ndarray]
    time_s: np.ndarray
    traces: np.ndarray
    extras: dict[str, Any] = field(default_factory=dict)
    #: the delivery model's name when it differs from ``scenario.comm.scheme`` (a model
    #: handed to :func:`simulate_platoon` as an object, not registered under its name)
    model_name: str | None = None
    #: the control law's name when the law is not registered under it (a law handed to
    #: :func:`simulate_platoon` as an object); ``scenario.controller.law`` names it too,
    #: and the scenario holds it in ``handed_in``
    law_name: str | None = None
    #: the law's published events by name, (B, N) times [s] (NaN: none); see above
    events: dict[str, np.ndarray] = field(default_factory=dict)

    @property
    def scheme(self) -> str:
        """The delivery model that ran: ``comm.scheme``, or the unregistered model's name."""
        return self.scenario.comm.scheme if self.model_name is None else self.model_name

    @property
    def law(self) -> str:
        """The control law that ran (``scenario.controller.law``)."""
        return self.scenario.controller.law if self.law_name is None else self.law_name

    def follower_table(self) -> dict[str, np.ndarray]:
        """One row per (run, follower): columns run, vehicle, scheme, then the metrics.

        Then ``injury_risk_mais3``: P(MAIS 3+) of an occupant from the follower's largest
        impact delta-v (:mod:`v2xsafety.vehicle.injury`, NHTSA DOT HS 813 219), 0 without
        an impact, NaN with ``contact.enabled = false``.  Then, when known,
        ``arrival_rate_hz`` and ``queue_in_system`` (the LTE load) and
        ``warning_attempts``: the transmission attempts the received warning took (1 = the
        first, j + 1 after j DENM repetitions), 0 when the follower never received it.

        Float columns are NaN where a value did not happen or does not apply (each column's
        meaning in ``docs/outputs.md``); Parquet and CSV files store those as null
        (:func:`v2xsafety.tables.nullable`).
        """
        nb, n = self.metrics["collision"].shape
        runs = np.repeat(self.run_ids, n - 1)
        veh = np.tile(np.arange(1, n), nb)
        cols: dict[str, Any] = {"run": runs, "vehicle": veh, "scheme": [self.scheme] * len(veh)}
        for m in METRICS:
            col = self.metrics[m][:, 1:].reshape(-1)
            cols[m] = col.astype(bool) if m in ("collision", "stopped") else nullable(col)
        mt = self.metrics
        risk = platoon_injury_risk(mt["collision"], mt["impacts"], mt["max_impact_delta_v_mps"])
        cols["injury_risk_mais3"] = nullable(
            risk[:, 1:].reshape(-1) if self.scenario.contact.enabled else np.full(len(veh), np.nan)
        )
        lam = self.extras.get("arrival_rate_hz")
        if lam is not None and self.scenario.traffic.source != "constant":
            cols["arrival_rate_hz"] = np.repeat(lam, n - 1)  # the load the warning met
        n_q = self.extras.get("in_system")
        if n_q is not None:
            cols["queue_in_system"] = np.repeat(n_q, n - 1)  # packets it queued behind
        att = self.extras.get("warning_attempts")
        if att is not None:  # attempts the received warning took; 0 = never received
            cols["warning_attempts"] = np.asarray(att).reshape(-1)
        return cols

    def summary(self) -> tuple[FollowerSummary, ...]:
        """Statistics per follower with 95 % intervals (:mod:`v2xsafety.experiments.summary`).

        Returns
        -------
        tuple of FollowerSummary
            One per follower (vehicles 1..N-1): ``n_runs``, ``n_collisions``,
            ``p_collision`` with its Clopper-Pearson ``p_collision_ci95``, and the
            distributions (mean, Student-t ``ci95``, p05/p50/p95) of ``impact_speed_mps``
            (collided runs) [m/s], ``min_gap_m`` [m], ``peak_slip`` and
            ``lateral_reserve`` [-]; ``.to_dict()`` gives a plain dict.
        """
        n = self.metrics["collision"].shape[1]
        return tuple(summarize_metrics(self.metrics, v) for v in range(1, n))

    def to_pandas(self):
        """:meth:`follower_table` as a pandas DataFrame, one row per (run, follower)."""
        try:
            import pandas as pd
        except ImportError:  # pragma: no cover - pandas is an optional dependency
            raise ImportError("PlatoonResult.to_pandas needs pandas: pip install pandas") from None
        return pd.DataFrame(self.follower_table())

    def __repr__(self) -> str:
        """Two lines: scenario, scheme, runs, vehicles; follower 1's P(coll) with its CI."""
        nb, n = self.metrics["collision"].shape
        s = summarize_metrics(self.metrics, 1)
        lo, hi = s.p_collision_ci95
        return (
            f"PlatoonResult(scenario={self.scenario.name!r}, scheme={self.scheme!r}, "
            f"runs={nb}, vehicles={n})\n"
            f"  follower 1: P(coll) = {fmt_p(s.p_collision)} ({s.n_collisions} of {nb}), "
            f"95 % CI [{fmt_p(lo)}, {fmt_p(hi)}] (Clopper-Pearson)"
        )

    def trace_table(self, run: int = 0) -> dict[str, np.ndarray]:
        """Long-format trace of one traced run: time_s, vehicle, then every channel.

        ``full_braking`` (bool) marks the samples where the vehicle requests full braking
        (whatever the brakes, ABS and tyres give); ``requested_accel_mps2`` is null there
        and only there, a finite request [m/s^2] elsewhere.  ``abs_front``/``abs_rear`` are
        the ABS phase codes; ``fz_front_n``/``fz_rear_n`` the axle loads [N] and
        ``pitch_rad`` the body's pitch angle [rad, nose down], eq. (1.3)/(1.3b).  Every
        column in ``docs/outputs.md``.
        """
        if not 0 <= run < self.traces.shape[0] or not np.isfinite(self.traces[run]).any():
            raise InputError(
                f"run {run} has no trace: traced runs are 0..{self.traces.shape[0] - 1}"
            )
        _, n, s, _ = self.traces.shape
        cols: dict[str, Any] = {
            "time_s": np.tile(self.time_s, n),
            "vehicle": np.repeat(np.arange(n), s),
        }
        for c, name in enumerate(TRACE_CHANNELS):
            cols[name] = _channel(name, self.traces[run, :, :, c].reshape(-1))
        return cols

    def vehicle_trace(self, vehicle: int, run: int = 0) -> dict[str, np.ndarray]:
        """Trace of one vehicle of one traced run, channel name -> array over ``time_s``."""
        return {
            name: _channel(name, self.traces[run, vehicle, :, c])
            for c, name in enumerate(TRACE_CHANNELS)
        }


def _channel(name: str, values: np.ndarray) -> np.ndarray:
    """A trace channel as output: ``full_braking`` as bool, the others nullable floats."""
    if name == "full_braking":
        return values == 1.0
    return nullable(values)
