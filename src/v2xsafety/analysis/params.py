"""Scenario section ``analysis``: targets of the Sec. 4 bounds and of the gain tuning.

The section is defined with the scenario's own sections
(:class:`v2xsafety.scenario.schema.AnalysisParams`), so that the scenario layer does not
import the analysis layer above it; this module keeps the name where it was.
"""

from __future__ import annotations

from v2xsafety.scenario.schema import AnalysisParams

__all__ = ["AnalysisParams"]
