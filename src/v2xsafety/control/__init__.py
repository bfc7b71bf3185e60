"""Consensus control with the event-triggered add-on (paper Sec. 2, eqs. (1)-(5)).

Attributes load lazily: importing the package does not load the numba kernels.
"""

from v2xsafety._lazy import attach

__getattr__, __dir__, __all__ = attach(
    __name__,
    {
        "consensus": [
            "ClosedLoop",
            "G",
            "Gains",
            "StabilityWarning",
            "adjacency",
            "check_stability",
            "closed_loop",
            "closed_loop_matrices",
            "consensus_input",
            "weighted_laplacian",
            "zoh_discretize",
        ],
        "params": ["ControllerParams", "ConsensusParams", "TOPOLOGIES"],
        "spacing": ["spacing_errors", "spacing_errors_array"],
        "trigger": ["trigger"],
    },
)
