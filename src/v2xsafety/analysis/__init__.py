"""Performance analysis and tuning of paper Sec. 4 (docs/model.md, section 5).

* :mod:`~v2xsafety.analysis.formulas` -- each Sec. 4 equation, literal and corrected;
* :mod:`~v2xsafety.analysis.bounds` -- the bounds of a scenario per scheme;
* :mod:`~v2xsafety.analysis.tuning` -- analytic and simulation-in-the-loop tuning of
  Delta c^p, Delta c^v under a slip limit;
* :mod:`~v2xsafety.analysis.validation` -- the bound against simulation.

Submodules are imported on use, so this package stays light.
"""
