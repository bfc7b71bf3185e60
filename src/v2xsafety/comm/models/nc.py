"""NC (paper Sec. 3.1): no infrastructure, so no warning.

Follower m reacts to the brake status of follower m - 1 after its own reaction time:
``t_m = t_{m-1} + RT_m`` with ``t_0 = 0`` (eq. (2.1) of docs/model.md).  That is the
fallback :func:`~v2xsafety.comm.delivery.sample_delivery` applies to every unwarned
follower, so the model itself only says "never warned".
"""

from __future__ import annotations

import numpy as np

from v2xsafety.comm.models.base import DelayComponent, DeliveryModel

__all__ = ["NC", "NoInfrastructure"]


class NoInfrastructure(DeliveryModel):
    """No warning reaches any follower (``warned_s`` is ``inf`` everywhere)."""

    def draw_warned(self, comm, seed, runs, n_followers, *, arrival_rate_hz, in_system):
        """All ``inf`` [s], shape (n_runs, n_followers): nobody is warned."""
        return np.full((np.asarray(runs).shape[0], int(n_followers)), np.inf)

    def components(self) -> tuple[DelayComponent, ...]:
        """No warning: the first follower acts after its reaction time (the fallback)."""
        return (
            DelayComponent(
                "reaction_time_s",
                "driver reaction time RT_1 (comm.reaction_time_*), the shared fallback",
            ),
        )

    def expected_delay_s(self, comm, load=None) -> float:
        """RT [s] (the median of an untruncated lognormal RT)."""
        return comm.reaction_time_s


NC = NoInfrastructure(
    "NC",
    colour="tab:red",
    description="no infrastructure: each driver reacts to its predecessor's brake lights",
    has_warning=False,
)
