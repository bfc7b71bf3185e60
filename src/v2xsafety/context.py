"""What the engine hands a part besides its own section: the :class:`EngineContext`.

A part (a control law, a delivery model) receives its own typed section and this
context, never the whole scenario (issue 22; docs/model.md, "Layers of the package"); the
lead's behaviour is data of the scenario layer (``[lead]``,
:mod:`v2xsafety.scenario.lead`), built from its own section in the same way.  The
scenario builds the context (:meth:`v2xsafety.scenario.Scenario.engine_context`); a test
or a user builds one directly.
"""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["EngineContext"]


@dataclass(frozen=True)
class EngineContext:
    """The engine's settings a part may need.

    Attributes
    ----------
    sample_time_s : float
        Controller sample time T_s [s] (``controller.sample_time_s``).
    dt_s : float
        Integration time step of the vehicle dynamics [s] (``sim.dt_s``).
    n_vehicles : int
        Vehicles of the string, the lead included (``platoon.initial_speeds_kph``).
    seed : int
        Seed of every random draw, in [0, 2^63) (``sim.seed``).
    horizon_s : float
        Simulated duration [s] (``sim.horizon_s``).
    """

    sample_time_s: float = 0.01
    dt_s: float = 0.001
    n_vehicles: int = 2
    seed: int = 0
    horizon_s: float = 15.0
