"""SV2I (paper Sec. 3.3): the warning over a 5G emergency slice.

``tau_ul + tau_f + tau_dl`` with tau_f ~ U[comm.slice_latency_min_s,
comm.slice_latency_max_s], one draw per warning (counter 0 of
key(seed, run, SENDER, STREAM_SLICE)), shared by every follower: the base station
broadcasts the warning once.  Regular traffic does not enter the slice.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from v2xsafety.comm.models.base import DelayComponent, DeliveryModel, radio_legs
from v2xsafety.comm.queueing import SENDER
from v2xsafety.rng import STREAM_SLICE, key, uniform

__all__ = ["SV2I", "SliceDelivery"]


@njit(cache=True)
def _slice_delay(seed, run, legs, f_lo, f_hi):
    """Detection-to-reception delay through the slice [s]."""
    u = uniform(key(seed, run, SENDER, STREAM_SLICE), 0)
    return legs + f_lo + (f_hi - f_lo) * u


@njit(cache=True)
def _slice_warned(seed, runs, legs, f_lo, f_hi, out):
    for i in range(runs.shape[0]):
        t = _slice_delay(seed, runs[i], legs, f_lo, f_hi)
        for m in range(out.shape[1]):
            out[i, m] = t


class SliceDelivery(DeliveryModel):
    """The 5G slice: a uniform latency on top of the constant radio legs."""

    def draw_warned(self, comm, seed, runs, n_followers, *, arrival_rate_hz, in_system):
        """``tau_ul + tau_f + tau_dl`` [s] for every follower, shape (n_runs, n_followers)."""
        out = np.empty((runs.shape[0], int(n_followers)))
        _slice_warned(
            seed, runs, comm.tau_ul_s + comm.tau_dl_s, comm.slice_latency_min_s,
            comm.slice_latency_max_s, out,
        )  # fmt: skip
        return out

    def components(self) -> tuple[DelayComponent, ...]:
        """tau_ul + tau_f + tau_dl: the constant legs add to the slice latency."""
        return radio_legs(
            "tau_f_s",
            "slice latency ~ U[comm.slice_latency_min_s, comm.slice_latency_max_s]",
        )

    def expected_delay_s(self, comm, load=None) -> float:
        """``tau_ul + E[tau_f] + tau_dl`` with E[tau_f] = (min + max) / 2 [s]."""
        c = comm
        return c.tau_ul_s + c.tau_dl_s + 0.5 * (c.slice_latency_min_s + c.slice_latency_max_s)


SV2I = SliceDelivery(
    "SV2I",
    colour="tab:green",
    description="5G network slicing: tau_ul + tau_f + tau_dl, tau_f ~ U[min, max]",
)
