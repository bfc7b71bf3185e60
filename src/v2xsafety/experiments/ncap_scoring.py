"""The protocols' scoring: moved to :mod:`v2xsafety.experiments.ncap.scoring`.

This module keeps the former import path working; new code imports from
``v2xsafety.experiments.ncap.scoring``.
"""

from v2xsafety.experiments.ncap.scoring import (  # noqa: F401
    _BANDS,
    BANDS_2023,
    COLOURS,
    GENERAL_REQUIREMENT_KPH_2026,
    POINTS_2023,
    SCENARIO_POINTS_2023,
    TOTALS_2026,
    WEIGHTS,
    __all__,
    _colour_package,
    _group_score_package,
    colour_2023,
    colour_2026,
    extended_band,
    general_requirement_2026,
    group_score_2023,
    group_score_2026,
    rating_package,
    score_rows,
)
