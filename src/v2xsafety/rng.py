"""Counter-based random numbers: every draw is a pure function of its coordinates.

A draw is identified by ``(seed, scenario, vehicle, stream, counter)``; its value
is a SplitMix64 hash of those coordinates (Steele, Lea & Flood, "Fast splittable
pseudorandom number generators", OOPSLA 2014).  Because no generator state is
carried from one draw to the next, a result depends only on the seed and the
draw's coordinates: not on batch size, thread count, worker or the order in
which scenarios are run.  The kernels below are usable from other numba kernels.

Streams separate the purposes of the draws, so adding draws of one kind never
shifts another kind.
"""

from __future__ import annotations

import numpy as np
from numba import njit

__all__ = [
    "STREAM_REACTION",
    "STREAM_QUEUE",
    "STREAM_SLICE",
    "STREAM_NOISE",
    "STREAM_DANGER",
    "STREAM_HANDOVER",
    "STREAM_TRAFFIC",
    "STREAM_IMPORTANCE",
    "STREAM_TRACE",
    "STREAM_LOSS",
    "STREAM_PENETRATION",
    "STREAM_USER",
    "key",
    "uniform",
    "exponential",
    "normal",
    "uniforms",
]

STREAM_REACTION = 1  # NC driver reaction time
STREAM_QUEUE = 2  # LTE queue: background traffic and service
STREAM_SLICE = 3  # 5G slice latency tau_f
STREAM_NOISE = 4  # acceleration noise rho^i
STREAM_DANGER = 5  # Bernoulli danger occurrences
STREAM_HANDOVER = 6  # a follower misses the broadcast during a handover
STREAM_TRAFFIC = 7  # the instant of the traffic trace a run meets (traffic.source = sumo)
STREAM_IMPORTANCE = 12  # the tilted warning delay of importance sampling (experiments.rare)
STREAM_TRACE = 8  # the measured delay a run's warning draws from comm.trace_file (TRACE)
STREAM_LOSS = 9  # packet loss of each attempt: uplink (vehicle 0), downlink (follower m)
STREAM_PENETRATION = 10  # whether follower m is equipped to receive the warning
STREAM_USER = 16  # first stream free for extensions

_GOLDEN = np.uint64(0x9E3779B97F4A7C15)
_M1 = np.uint64(0xBF58476D1CE4E5B9)
_M2 = np.uint64(0x94D049BB133111EB)
_S30 = np.uint64(30)
_S27 = np.uint64(27)
_S31 = np.uint64(31)
_S11 = np.uint64(11)
_TWO_M53 = 1.0 / 9007199254740992.0


@njit(cache=True)
def _mix(z):
    z = np.uint64(z)
    z = (z ^ (z >> _S30)) * _M1
    z = (z ^ (z >> _S27)) * _M2
    return z ^ (z >> _S31)


# Inlined at numba's IR level into each caller: its callers pass every mix of integer
# types and literal stream constants, each a compilation of its own otherwise (four to
# five per run, bench_compile.py); the callers' copies all call the one _mix(uint64).
@njit(cache=True, inline="always")
def key(seed, scenario, vehicle, stream):
    """Key of the draw sequence of one (seed, scenario, vehicle, stream); a uint64."""
    h = _mix(np.uint64(seed) + _GOLDEN)
    h = _mix(h ^ (np.uint64(scenario) + _GOLDEN))
    h = _mix(h ^ (np.uint64(vehicle) + _GOLDEN))
    return _mix(h ^ (np.uint64(stream) + _GOLDEN))


@njit(cache=True)
def uniform(k, counter):
    """The ``counter``-th uniform draw in the open interval (0, 1) of key ``k``."""
    z = _mix(np.uint64(k) + (np.uint64(counter) + np.uint64(1)) * _GOLDEN)
    return (np.float64(z >> _S11) + 0.5) * _TWO_M53


@njit(cache=True)
def exponential(k, counter, rate):
    """An Exp(rate) draw (mean 1/rate) by inversion of the ``counter``-th uniform."""
    return -np.log(uniform(k, counter)) / rate


@njit(cache=True)
def normal(k, counter):
    """A standard normal draw (Box-Muller on uniforms 2*counter and 2*counter + 1)."""
    u1 = uniform(k, np.uint64(2) * np.uint64(counter))
    u2 = uniform(k, np.uint64(2) * np.uint64(counter) + np.uint64(1))
    return np.sqrt(-2.0 * np.log(u1)) * np.cos(2.0 * np.pi * u2)


@njit(cache=True)
def _uniforms(seed, scenarios, vehicle, stream, counter, out):
    for n in range(scenarios.shape[0]):
        out[n] = uniform(key(seed, scenarios[n], vehicle, stream), counter)


def uniforms(seed: int, scenarios: np.ndarray, vehicle: int, stream: int, counter: int = 0):
    """Vectorised :func:`uniform`: one draw per scenario index (NumPy array of int)."""
    sc = np.ascontiguousarray(scenarios, dtype=np.int64)
    out = np.empty(sc.shape[0])
    _uniforms(np.uint64(seed), sc, np.int64(vehicle), np.int64(stream), np.int64(counter), out)
    return out
