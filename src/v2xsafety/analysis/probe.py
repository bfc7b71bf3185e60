"""The budget's probe: the scenario as the budget simulates it, warned at set delays.

:func:`budget_scenario` sets aside what decides *whether* a warning is received (the
delay alone remains); :class:`FixedDelays`, named :data:`BUDGET_SCHEME`, warns every
follower of run b at exactly ``delays_s[b]`` and is handed to
:func:`~v2xsafety.experiments.simulate_platoon` as the part itself (never registered,
so never a user-visible scheme); :func:`simulate_delays` runs one batch of delays.
:func:`is_safe` is the outcome criterion the search and the causes share.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from v2xsafety.comm.models import DeliveryModel
from v2xsafety.errors import InputError

if TYPE_CHECKING:
    from v2xsafety.scenario.schema import Scenario

__all__ = [
    "BUDGET_SCHEME",
    "FixedDelays",
    "budget_scenario",
    "check_budget_parts",
    "is_safe",
    "is_unsafe",
    "simulate_delays",
]

#: Name of the budget's own delivery model (handed to ``simulate_platoon`` as the model
#: itself; never registered, so no ``comm.scheme`` takes it).
BUDGET_SCHEME = "_budget-fixed-delay"


@dataclass(frozen=True)
class FixedDelays(DeliveryModel):
    """Warns every follower of run b at exactly ``delays_s[b]`` [s] (the budget's probe).

    Attributes
    ----------
    delays_s : tuple of float
        Warning delay of run index 0, 1, ... [s], >= 0; the batch's runs must index it.
    """

    delays_s: tuple[float, ...] = ()

    def draw_warned(self, comm, seed, runs, n_followers, *, arrival_rate_hz, in_system):
        """``delays_s[run]`` for every follower, shape (n_runs, n_followers) [s]."""
        d = np.asarray(self.delays_s, dtype=float)[np.asarray(runs, dtype=np.int64)]
        return np.repeat(d[:, None], int(n_followers), axis=1)


def _probe(delays_s: np.ndarray) -> FixedDelays:
    """The probe of one batch: :class:`FixedDelays` named :data:`BUDGET_SCHEME`."""
    return FixedDelays(
        BUDGET_SCHEME,
        colour="tab:purple",
        description="latency budget probe: every follower warned at a set delay",
        delays_s=tuple(float(x) for x in delays_s),
    )


def check_budget_parts(scenario: Scenario) -> None:
    """Refuse a part of ``scenario`` the budget cannot analyse (issue 23).

    The budget simulates the scenario's own law, vehicles and lead program, and compares
    the delay of the scenario's delivery models with it, so every registered law, vehicle
    and delivery model is analysed as named.  It needs the warning to matter:

    * a law that responds to the road-side warning: one that runs only once informed
      (``acts_before_informed = False``), or declares the trigger (``uses_trigger``).  A
      sensor-based law without a response (ACC, CACC without a declared warning
      response) gives the same outcome at every delay: no budget to find.

    Raises
    ------
    InputError
        Naming the part and the analysis.
    """
    from v2xsafety.control.laws import get_law
    from v2xsafety.scenario.parts import law_warning_response

    law = get_law(scenario.controller.law)
    # deaf: runs on its sensors before it is informed and the warning changes nothing
    # (no trigger, or a declared response of "none", e.g. acc.warning_response = "none")
    deaf = not law.uses_trigger or law_warning_response(scenario, law) is None
    if law.acts_before_informed and deaf:
        raise InputError(
            f"controller.law = {law.name!r} cannot be analysed by budget: it does not respond "
            "to the road-side warning (a sensor-based law without a warning response), so "
            "its outcome is the same at every warning delay"
        )


def budget_scenario(scenario: Scenario) -> tuple[Scenario, list[str]]:
    """The scenario as the budget simulates it, and what was changed for it.

    The budget asks how late a received warning may be: the delay alone.  So the parts
    that decide *whether* it is received are set aside: ``comm.base_station_in_range =
    true``, ``comm.perfect_handover = true``, ``comm.loss_model = "none"`` and
    ``comm.penetration = 1`` (what they cost is reported apart, per cause, by
    :func:`exceed_probability`).  A lognormal reaction time (the drivers'
    fallback along the string, which still applies) is fixed at its median
    ``comm.reaction_time_s`` so that every candidate delay meets the same drivers; a
    ``danger.mode = "bernoulli"`` danger is scripted at ``danger.time_s``, since the
    delay is counted from the detection anyway.

    Parameters
    ----------
    scenario : Scenario
        The validated scenario.

    Returns
    -------
    (Scenario, list of str)
        The scenario to simulate and one note per change (empty when none).
    """
    c, notes = scenario.comm, []
    comm = {}
    if not c.base_station_in_range:
        comm["base_station_in_range"] = True
        notes.append("comm.base_station_in_range set to true: the budget assumes a warning")
    if not c.perfect_handover:
        comm["perfect_handover"] = True
        notes.append("comm.perfect_handover set to true: the budget assumes a received warning")
    if c.loss_model != "none":
        comm["loss_model"] = "none"
        notes.append(
            f"comm.loss_model = {c.loss_model!r} set to 'none': the budget isolates the delay "
            "(the lost warnings' share of failures is reported per scheme)"
        )
    if c.penetration < 1.0:
        comm["penetration"] = 1.0
        notes.append(
            f"comm.penetration = {c.penetration:g} set to 1: the budget isolates the delay "
            "(the uninformed followers' share of failures is reported per scheme)"
        )
    if c.reaction_time_model == "lognormal":
        comm["reaction_time_model"] = "fixed"
        notes.append(
            f"comm.reaction_time_model = 'lognormal' fixed at its median "
            f"comm.reaction_time_s = {c.reaction_time_s:g} s for the drivers' fallback"
        )
    sc = scenario.replace(comm=c.replace(**comm)) if comm else scenario
    if sc.danger.mode != "scripted":
        sc = sc.replace(danger=sc.danger.replace(mode="scripted"))
        notes.append(
            f"danger.mode = {scenario.danger.mode!r} scripted at danger.time_s = "
            f"{sc.danger.time_s:g} s (the delay is counted from the detection)"
        )
    if sc.controller.noise_variance_m2ps4 > 0.0:
        notes.append(
            "controller.noise_variance_m2ps4 > 0: each candidate delay is one noisy run, so "
            "the outcome need not be monotone in the delay"
        )
    return sc, notes


def simulate_delays(scenario: Scenario, delays_s) -> dict[str, np.ndarray]:
    """Simulate ``scenario`` once per delay, every follower warned at that delay.

    Parameters
    ----------
    scenario : Scenario
        The scenario to simulate as given (see :func:`budget_scenario` for the one the
        budget uses); the probe delivers its warnings instead of ``comm.scheme``.
    delays_s : array_like of float, shape (K,)
        Warning delays from the lead's detection [s], finite, >= 0.

    Returns
    -------
    dict of str -> numpy.ndarray, shape (K, n_followers)
        ``collision`` (bool), ``min_gap_m`` (least bumper-to-bumper gap to the
        predecessor [m]) and ``peak_slip`` (max of front and rear peak slip, 0..1) of
        followers 1..n_followers, one row per delay.
    """
    from v2xsafety.experiments.platoon import simulate_platoon

    d = np.ascontiguousarray(delays_s, dtype=float).reshape(-1)
    if d.size == 0 or not (np.all(np.isfinite(d)) and np.all(d >= 0.0)):
        raise InputError("delays_s is out of range: allowed one or more finite delays >= 0 s")
    # the probe is handed in as the part itself: no registry, no lock, any thread
    res = simulate_platoon(scenario, scheme=_probe(d), n_runs=d.size, n_trace=0, warn=False)
    m = res.metrics
    slip = np.fmax(m["max_slip_front"][:, 1:], m["max_slip_rear"][:, 1:])
    return {
        "collision": m["collision"][:, 1:] > 0.5,
        "min_gap_m": np.array(m["min_gap_m"][:, 1:]),
        "peak_slip": slip,
    }


def is_unsafe(coll: np.ndarray, slip: np.ndarray, max_slip: float | None) -> np.ndarray:
    return ~is_safe(coll, slip, max_slip)


def is_safe(coll: np.ndarray, slip: np.ndarray, max_slip: float | None) -> np.ndarray:
    ok = ~coll
    if max_slip is not None:
        ok &= ~(slip > max_slip)  # a NaN slip (never above SLIP_MIN_SPEED) is no excess
    return ok
