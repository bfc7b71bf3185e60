"""The contract of a control law, the part that turns what a vehicle observes into the
acceleration it requests (docs/model.md, section "Control laws as parts").

A law is one module with

* its frozen parameters: a :class:`~v2xsafety.params.Params` section of the scenario
  (its TOML table is named after the law: ``[consensus]``, ``[acc]``, ``[cacc]``), or none;
* ``pack(params, ctx) -> row``: those parameters as one float64 row (SI units), from the
  law's own section ``params`` (None without one) and what the engine hands it, ``ctx``
  (:class:`~v2xsafety.context.EngineContext`: sample time, number of vehicles, seed).
  A law never sees the whole scenario; nor do its ``spacing(params)`` (or
  ``spacing(params, controller)``, which also gets the engine's settings ``[controller]``),
  ``warning_response(params)`` and ``linearization(params, ctx, controller, W, theta)``;
* one small numba kernel ``kernel(i, obs, W, theta_i, row) -> u`` [m/s^2] computing the
  requested acceleration of follower ``i`` from

  ``obs`` (N, N_OBS)
      what every vehicle of the string is seen doing at this controller step, one row
      per vehicle (lead first), columns ``O_*`` below: its own row ``obs[i]``, its
      predecessor's ``obs[i - 1]`` and the leader's ``obs[0]``;
  ``W`` (N, N)
      the neighbour graph of ``controller.topology`` (``W[i, j] = 1`` if j is in N_i);
  ``theta_i``
      the trigger of eq. (3) (1 from the warning's reception until standstill, else 0);
  ``row``
      the law's packed parameters.

  It must be ``numba.njit``-compiled (``cache=True`` where it lives in a file), pure
  apart from its own memory cells ``obs[i, O_MEM:]`` (below), and allocation-free.  The
  engine applies the vehicle's limits to its output in one place
  (:func:`v2xsafety.experiments.engine.limit_request`).

A law publishes what it decided and when as named *events* (``events``, e.g. aeb's
``("fcw", "brake")``) and the module's ``event_times(obs, i, out)`` reads them from its
memory cells: nothing outside the law's module reads its memory layout.

``acts_before_informed`` says when the law drives the follower.  False (the paper's
reading, docs/assumptions.md): the law runs before the danger and from the moment the
follower is informed of it (the warning, or its reaction to the brake lights); in between
the follower holds its speed, not yet knowing of the danger.  True: a sensor-based law
(ACC, CACC) that sees its predecessor all the time and runs at every step.
"""

from __future__ import annotations

import inspect
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from v2xsafety.errors import InputError

if TYPE_CHECKING:
    from v2xsafety.context import EngineContext
    from v2xsafety.params import Params

__all__ = [
    "ControlLaw",
    "SpacingPolicy",
    "positional_arity",
    "O_X",
    "O_V",
    "O_A",
    "O_U",
    "O_P",
    "O_VE",
    "O_GAP",
    "O_LEN",
    "O_T",
    "O_MEM",
    "N_MEM",
    "N_OBS",
]

# ------------------------------------------------------------------ observation columns
O_X = 0  #: position of the centre of gravity [m]
O_V = 1  #: speed [m/s]
O_A = 2  #: measured acceleration (last integration step) [m/s^2]
O_U = 3  #: acceleration the vehicle's controller requested at the previous step, before
#: noise and after the limits [m/s^2]; shared over V2V (CACC feed-forward); 0 at start
O_P = 4  #: position error p^i against the spacing policy of [controller], eq. (1) [m]
O_VE = 5  #: speed error v^i = v_i - v_0, eq. (1) [m/s]
O_GAP = 6  #: bumper-to-bumper gap to the predecessor [m]; inf for the lead
O_LEN = 7  #: body length [m]
O_T = 8  #: time of this controller step since the start of the simulation [s]
O_MEM = 9  #: first of N_MEM cells of the law's own memory (see below)
N_MEM = 16  #: number of memory cells per vehicle
N_OBS = O_MEM + N_MEM

# The memory cells obs[i, O_MEM : O_MEM + N_MEM] are the one extension of the "pure" law
# contract: the engine starts them at 0 for every run and never writes them again, so a
# law may keep per-vehicle state there between its calls (a sensor's sample-and-hold, a
# latched stage, the time of a warning).  A law writes only its own row ``obs[i]``.  The
# built-in laws consensus and acc never read or write them; aeb does
# (:mod:`v2xsafety.control.laws.aeb`), and cacc for its V2V link when it is not ideal
# (:mod:`v2xsafety.control.laws.cacc`).


def positional_arity(fn: Callable[..., Any]) -> int | None:
    """Positional parameters of ``fn`` (None: it takes ``*args`` or has no signature).

    How a part's callable says which interface it implements (``pack(scenario)`` or
    ``pack(params, ctx)``, ``spacing(params)`` or ``spacing(params, controller)``, ...).
    """
    try:
        sig = inspect.signature(fn)
    except (TypeError, ValueError):
        return None
    kinds = [p.kind for p in sig.parameters.values()]
    if inspect.Parameter.VAR_POSITIONAL in kinds:
        return None
    return sum(
        k in (inspect.Parameter.POSITIONAL_ONLY, inspect.Parameter.POSITIONAL_OR_KEYWORD)
        for k in kinds
    )


@dataclass(frozen=True)
class SpacingPolicy:
    """The gap a law holds at rest: ``standstill_m + headway_s * v`` of the follower.

    Attributes
    ----------
    standstill_m : float
        Distance at standstill [m].
    headway_s : float
        Time headway [s].
    reference : {"cg", "bumper"}
        What the distance measures: centre of gravity to centre of gravity, or bumper to
        bumper (the predecessor's rear to the follower's front).
    """

    standstill_m: float
    headway_s: float
    reference: str = "cg"

    def gap_m(self, speed_mps: float) -> float:
        """The desired distance at the follower's speed [m], in ``reference``."""
        return self.standstill_m + self.headway_s * float(speed_mps)


@dataclass(frozen=True)
class ControlLaw:
    """A registered control law (see the module docstring for the contract).

    Attributes
    ----------
    name : str
        The value of ``controller.law`` that selects it (case-insensitive).
    kernel : numba dispatcher
        ``kernel(i, obs, W, theta_i, row) -> float``, the requested acceleration [m/s^2].
    pack : callable
        ``pack(params, ctx) -> ndarray`` of float64, the law's parameter row from its own
        section (``params``, None without one) and the engine context (``legacy``:
        ``pack(scenario)``).
    params : type of Params or None
        Its scenario section (TOML table ``[name]``: ``[consensus]``, ``[acc]``, ...), or
        None.
    acts_before_informed : bool
        True for sensor-based laws that run at every step (module docstring).
    uses_trigger : bool
        Whether ``theta_i`` changes the law (the event-triggered add-on).
    description : str
        One line for ``--help`` and ``--describe``.
    reference : str
        The published source of the law.
    builtin_code : int
        Index in the package's cached dispatch (-1 for user laws, which run in a kernel
        compiled for them on first use in each process).
    linearization : callable, "numeric" or None
        How ``stability`` linearises the law (:mod:`v2xsafety.control.linear`): a
        function ``f(params, ctx, controller, W, theta)`` of the law's own section, the
        engine context (its ``n_vehicles`` the analysed string's), the engine's settings
        ``[controller]``, the neighbour matrix and the trigger, returning
        ``d u_i / d obs[j, c]`` (shape (N, N, N_OBS)) or that and the law's time gap
        (``f(scenario, n_vehicles, W, theta)``, the interface before issue 22, still runs,
        deprecated); ``"numeric"`` for central differences of the kernel about the
        cruise; None: none declared (the built-ins' closed forms live in
        :data:`v2xsafety.control.linear.BUILTIN`).
    spacing : callable or None
        ``spacing(params) -> SpacingPolicy``, or ``spacing(params, controller)`` for a
        law whose policy is the engine's (consensus): the gap the law holds at rest (used
        by ``platoon.start = "equilibrium"``); None for a law without one (aeb).
    warning_response : callable or None
        ``warning_response(params) -> str | None``: one line saying what a received
        road-side warning (theta = 1) does to the law, None when it does nothing.  When
        not given it is read from the law's section (a ``warning_response`` field, "none"
        or "ignore" meaning nothing): :func:`v2xsafety.control.laws.warning_response_of`.
    run_column : int
        Column of the packed row that the engine fills with each run's Monte Carlo index
        (a law drawing its own random numbers keys them with it); -1: none.
    events : tuple of str
        Names of the events the law publishes (aeb: ``("fcw", "brake")``), in the order
        ``event_times`` writes them.
    event_times : numba dispatcher or None
        ``event_times(obs, i, out)``: writes into ``out[k]`` the time [s] of event
        ``events[k]`` of vehicle ``i`` so far (NaN: not yet), read from the law's own
        memory cells; njit-compiled, callable from a kernel.
    legacy : bool
        True for a law registered with the interface before issue 22: ``pack``,
        ``spacing`` and ``warning_response`` then take the whole scenario (deprecated).
    """

    name: str
    kernel: Any
    pack: Callable[..., np.ndarray]
    params: type[Params] | None = None
    acts_before_informed: bool = False
    uses_trigger: bool = False
    description: str = ""
    reference: str = ""
    builtin_code: int = -1
    linearization: Any = None
    spacing: Callable[[Any], SpacingPolicy] | None = None
    warning_response: Callable[[Any], str | None] | None = None
    run_column: int = -1
    events: tuple[str, ...] = ()
    event_times: Any = None
    legacy: bool = False

    # -- the law against one scenario: its own section and the engine context only ----
    def own_params(self, scenario: Any) -> Params | None:
        """The law's own section of ``scenario`` (None when it has none).

        A law handed in unregistered whose section the scenario lacks gets its params
        class's defaults (the scenario holds the section of every registered or
        handed-in law, and any other given with ``replace(name=section)``).
        """
        if self.params is None:
            return None
        name = self.params.section
        if name in getattr(scenario, "section_names", (name,)):
            return scenario.section_params(name)
        return self.params()

    def row(self, scenario: Any) -> np.ndarray:
        """The packed row for ``scenario``: ``pack(own section, engine context)``.

        ``scenario`` is anything with ``section_params(name)`` and ``engine_context()``
        (a :class:`v2xsafety.scenario.Scenario`); the law's ``pack`` sees neither.
        """
        if self.legacy:
            out = self.pack(scenario)
        else:
            out = self.pack(self.own_params(scenario), scenario.engine_context())
        return np.ascontiguousarray(out, dtype=float).reshape(-1)

    def row_of(self, params: Params | None, ctx: EngineContext) -> np.ndarray:
        """The packed row from the law's section and an engine context (no scenario)."""
        if self.legacy:
            raise InputError(
                f"control law {self.name!r} was registered with pack(scenario) (the "
                "interface before issue 22): it needs a scenario, use row(scenario)"
            )
        return np.ascontiguousarray(self.pack(params, ctx), dtype=float).reshape(-1)

    def spacing_policy(self, scenario: Any) -> SpacingPolicy | None:
        """The spacing policy for ``scenario``'s section (None: the law declares none)."""
        if self.spacing is None:
            return None
        if self.legacy:
            return self.spacing(scenario)
        if positional_arity(self.spacing) == 2:  # the law follows the engine's policy
            return self.spacing(self.own_params(scenario), scenario.section_params("controller"))
        return self.spacing(self.own_params(scenario))

    def event_index(self, name: str) -> int:
        """Position of event ``name`` in :attr:`events` (InputError listing them)."""
        if name not in self.events:
            raise InputError(
                f"control law {self.name!r} publishes no event {name!r}: it has "
                f"{', '.join(self.events) or 'none'}"
            )
        return self.events.index(name)
