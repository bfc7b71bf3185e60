"""Whether a sweep point starts far from its control law's equilibrium, and the one-line
warning that says so."""

from __future__ import annotations

import numpy as np

from v2xsafety.scenario import Scenario

__all__ = ["FAR_GAP_FRACTION", "start_request", "start_gap_error", "equilibrium_note"]


#: A point starts far from equilibrium when some follower's gap is off the law's desired gap
#: by more than this fraction of it (or the law asks more than the acceleration ceiling).
FAR_GAP_FRACTION = 0.5


def start_request(sc: Scenario) -> tuple[int, float]:
    """The follower whose law asks most right after a warning at t = 0, and that request.

    The law evaluated on the initial state with theta = 1 (as ``run`` does for its
    one-line warning, :func:`v2xsafety.experiments.platoon.initial_requests`).

    Returns
    -------
    tuple of (int, float)
        Vehicle index (1 = first follower) and its requested acceleration [m/s^2].
    """
    from v2xsafety.experiments.platoon import initial_requests

    asks = initial_requests(sc)
    worst = int(np.argmax(asks))
    return worst + 1, float(asks[worst])


def start_gap_error(sc: Scenario) -> tuple[int, float]:
    """The follower whose initial gap is farthest from its law's desired gap, and how far.

    Returns
    -------
    tuple of (int, float)
        Vehicle index and ``|gap - desired| / desired`` [-] (in the law's own measure, CG
        or bumper); (0, 0.0) for a law without a spacing policy.
    """
    from v2xsafety.constants import KPH
    from v2xsafety.scenario.parts import law_spacing_policy

    policy = law_spacing_policy(sc)
    if policy is None:
        return 0, 0.0
    cg = sc.cg_gaps_m()
    worst, err = 0, 0.0
    for k, v in enumerate(sc.platoon.initial_speeds_kph[1:]):
        gap = cg[k]
        if policy.reference == "bumper":
            gap -= 0.5 * (sc._length(k) + sc._length(k + 1))
        want = policy.gap_m(v * KPH)
        e = abs(gap - want) / max(want, 1e-9)
        if e > err:
            worst, err = k + 1, e
    return worst, float(err)


def equilibrium_note(far: list[tuple[str, str]], n_points: int) -> str:
    """The one-line warning of a sweep whose points start far from equilibrium.

    ``far``: (point, why) of each such point.
    """
    return (
        f"{len(far)} of {n_points} sweep points start far from the control law's "
        f"equilibrium (e.g. {far[0][0]}: {far[0][1]}): there the acceleration limits and the "
        "start transient, not the scheme, decide the result; start at rest with --set "
        "platoon.start=equilibrium (and sweep platoon.gap_factor for the distance from it)"
    )


def _far_reason(sc: Scenario) -> str | None:
    """Why the point ``sc`` starts far from equilibrium, or None."""
    veh, ask = start_request(sc)
    amax = sc.controller.max_accel_mps2
    if ask > amax:
        return (
            f"vehicle {veh} asks {ask:+.3g} m/s^2 right after a warning, more than "
            f"controller.max_accel_mps2 = {amax:g}"
        )
    veh, err = start_gap_error(sc)
    if err > FAR_GAP_FRACTION:
        return f"vehicle {veh} starts {100 * err:.0f} % off its law's desired gap"
    return None
