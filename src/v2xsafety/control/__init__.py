"""Consensus control with the event-triggered add-on (paper Sec. 2, eqs. (1)-(5))."""

from v2xsafety.control.consensus import (
    G,
    Gains,
    StabilityWarning,
    adjacency,
    check_stability,
    closed_loop_matrices,
    consensus_input,
    weighted_laplacian,
    zoh_discretize,
)
from v2xsafety.control.params import ControllerParams

__all__ = [
    "G",
    "ControllerParams",
    "Gains",
    "StabilityWarning",
    "adjacency",
    "check_stability",
    "closed_loop_matrices",
    "consensus_input",
    "weighted_laplacian",
    "zoh_discretize",
]
