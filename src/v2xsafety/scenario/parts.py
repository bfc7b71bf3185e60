"""Where a scenario meets its parts: each part gets its own section and data, nothing more.

The parts (control laws, delivery models, the lead's profile) live below the scenario
layer and never import it.  What a part needs from the rest of the scenario is computed
here, by the scenario layer, and handed in as data:

* :func:`cell_load`: the traffic load a warning meets (a SUMO count or the transient
  queue's law), computed by :mod:`v2xsafety.traffic` and handed to the delivery model as
  a :class:`~v2xsafety.comm.models.base.CellLoad`; with ``traffic.source = "constant"``
  the traffic layer is not entered;
* :func:`expected_delay_s`: the model's closed-form first-follower delay from its
  ``[comm]`` section and that load;
* :func:`law_row`, :func:`law_spacing_policy`, :func:`law_warning_response`: the
  registry's typed helpers (:mod:`v2xsafety.control.laws`) given the law's own section,
  ``[controller]`` and the engine context of the scenario (a law registered with the
  interface before issue 22 gets the whole scenario, as it did).
"""

from __future__ import annotations

import inspect
import warnings

import numpy as np

from v2xsafety.comm.models.base import CellLoad, DeliveryModel
from v2xsafety.control.laws.base import ControlLaw
from v2xsafety.control.params import DeprecatedInterfaceWarning
from v2xsafety.errors import InputError

__all__ = [
    "cell_load",
    "expected_delay_s",
    "law_row",
    "law_spacing_policy",
    "law_warning_response",
]


def _law(scenario, law: ControlLaw | str | None) -> ControlLaw:
    from v2xsafety.control.laws import get_law

    if isinstance(law, ControlLaw):
        return law
    if law is None and hasattr(scenario, "law_part"):  # a handed-in law, else registered
        return scenario.law_part()
    return get_law(scenario.controller.law if law is None else law)


def law_row(scenario, law: ControlLaw | str | None = None) -> np.ndarray:
    """The packed row of ``law`` (default ``controller.law``; a name or the part itself)
    from its own section of ``scenario`` and the scenario's engine context
    (:func:`v2xsafety.control.laws.pack_law_row`)."""
    from v2xsafety.control.laws import _checked_row, pack_law_row

    law = _law(scenario, law)
    if law.legacy:
        return _checked_row(law, law.row(scenario))
    return pack_law_row(law, law.own_params(scenario), scenario.engine_context())


def law_spacing_policy(scenario, law: ControlLaw | str | None = None):
    """The spacing policy of ``law`` (default ``controller.law``) for ``scenario``'s
    sections (:func:`v2xsafety.control.laws.spacing_policy_of`), None without one."""
    from v2xsafety.control.laws import spacing_policy_of

    law = _law(scenario, law)
    if law.legacy:
        return law.spacing_policy(scenario)
    return spacing_policy_of(law, law.own_params(scenario), scenario.section_params("controller"))


def law_warning_response(scenario, law: ControlLaw | str | None = None) -> str | None:
    """What a received warning does to ``law`` (default ``controller.law``), read from its
    own section of ``scenario`` (:func:`v2xsafety.control.laws.warning_response_of`)."""
    from v2xsafety.control.laws import _response_in, warning_response_of

    law = _law(scenario, law)
    if law.legacy:
        return _response_in(scenario, law)
    return warning_response_of(law, law.own_params(scenario))


def cell_load(scenario) -> CellLoad | None:
    """The traffic load of ``scenario``'s cell as data (None: ``traffic.source = "constant"``).

    ``queue_dynamics = "transient"``: E[N(t)] of the M(t)/M/1 law (model.md (8.3)) over the
    steps after ``traffic.warmup_steps``; else the per-step arrival rates of the SUMO count
    (:func:`v2xsafety.traffic.coupling.trace_arrival_rates`).
    """
    tr = scenario.traffic
    if tr.source == "constant":
        return None
    from v2xsafety.traffic.coupling import queue_draws, trace_arrival_rates

    if tr.queue_dynamics == "transient":
        law = queue_draws(tr, scenario.comm, scenario.sim.seed, np.arange(0)).law  # no runs
        return CellLoad(mean_in_system=law.mean_in_system[tr.warmup_steps :])
    return CellLoad(arrival_rate_hz=trace_arrival_rates(tr, scenario.comm, scenario.sim.seed))


def expected_delay_s(scenario, model: DeliveryModel | str | None = None) -> float | None:
    """Closed-form first-follower delay of ``model`` (default ``comm.scheme``) [s], or None.

    Calls :meth:`DeliveryModel.expected_delay_s` with the ``[comm]`` section and, for a
    model that meets the traffic load (``meets_traffic_load``), :func:`cell_load`.  A
    user model overriding the method with the signature before issue 22,
    ``expected_delay_s(scenario)`` (the parameter named ``scenario`` or ``sc``), gets the
    scenario, with a DeprecatedInterfaceWarning; a one-parameter override of any other
    name than ``comm`` is an InputError.
    """
    model = scenario.delivery_part(model)
    method = model.expected_delay_s
    try:
        names = list(inspect.signature(method).parameters)
    except (TypeError, ValueError):
        names = ["comm", "load"]
    if len(names) == 1 and names[0] in ("scenario", "sc"):
        warnings.warn(
            f"delivery model {model.name!r}: expected_delay_s(scenario) is deprecated "
            "(issue 22): define expected_delay_s(comm, load=None), which receives the "
            "[comm] section and the traffic load as data (README, 'The house as parts')",
            DeprecatedInterfaceWarning,
            stacklevel=2,
        )
        return method(scenario)
    if len(names) == 1 and names[0] != "comm":
        raise InputError(f"delivery model {model.name!r}: expected_delay_s takes (comm, load=None)")
    load = cell_load(scenario) if model.meets_traffic_load else None
    if len(names) == 1:
        return method(scenario.comm)
    return method(scenario.comm, load)
