"""The protocols' scoring: moved to :mod:`v2xsafety.experiments.ncap.scoring`.

This module keeps the former import path working; new code imports from
``v2xsafety.experiments.ncap.scoring``.  Its public names are that module's ``__all__``
(so the two cannot drift apart), plus the private helpers the former module had.
"""

from v2xsafety.experiments.ncap.scoring import *  # noqa: F403
from v2xsafety.experiments.ncap.scoring import (  # noqa: F401
    _BANDS,
    __all__,
    _colour_package,
    _group_score_package,
)
