"""The contract of a warning-delivery model (one part of :mod:`v2xsafety.comm.models`).

A model answers one question: per Monte Carlo run and follower, *when* does the
follower receive the infrastructure warning, counted from the lead's detection of
the danger?  Everything every model shares is applied afterwards, once, by
:func:`v2xsafety.comm.delivery.sample_delivery`:

* ``comm.base_station_in_range = false``: no follower is warned;
* ``comm.perfect_handover = false``: each warned follower misses the broadcast with
  probability ``comm.handover_miss_prob`` (stream ``STREAM_HANDOVER``);
* the fallback along the string: follower m starts to act at
  ``t_m = min(warned_m, t_{m-1} + RT_m)`` (``t_{m-1} + RT_m`` when unwarned), its own
  reaction to its predecessor's brake status over V2V (paper Sec. 3.1).

So NC is the model that never warns, and a model must not add reaction times itself.

A model sees only its own parameters: the ``[comm]`` section it is handed (the
settings every model shares and those of the built-ins), and, if it declares one, its
own section (``params``, a TOML table of its own as ``[acc]`` is for the ACC law), bound
to it by the scenario (:meth:`DeliveryModel.bind`,
:meth:`v2xsafety.scenario.Scenario.delivery_part`).  It never sees the whole scenario:
what the traffic layer computes (the cell's load) is handed in as data
(:class:`CellLoad`).
"""

from __future__ import annotations

import abc
import dataclasses
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from v2xsafety.errors import InputError

if TYPE_CHECKING:
    from v2xsafety.comm.params import CommParams
    from v2xsafety.params import Params

__all__ = ["DeliveryModel", "DelayComponent", "CellLoad", "radio_legs"]


@dataclass(frozen=True)
class CellLoad:
    """The regular traffic the warning meets at the base station, as data.

    Computed beforehand by the traffic layer (:mod:`v2xsafety.traffic`) and handed to a
    model's :meth:`DeliveryModel.expected_delay_s`; ``None`` fields: no such load (the
    constant ``comm.arrival_rate_hz``).

    Attributes
    ----------
    arrival_rate_hz : numpy.ndarray of float64 or None
        Arrival rate lambda of each step of a SUMO count [1/s] (a stationary queue per
        step).
    mean_in_system : numpy.ndarray of float64 or None
        E[N(t)] of the transient M(t)/M/1 queue over its steady steps (model.md (8.3)).
    """

    arrival_rate_hz: np.ndarray | None = None
    mean_in_system: np.ndarray | None = None


@dataclass(frozen=True)
class DelayComponent:
    """One additive part of a model's warning delay (what ``latency`` reports apart).

    Attributes
    ----------
    name : str
        Its key in ``latency --json`` ``components``, with its unit, e.g. ``"tau_ul_s"``.
    doc : str
        One line: what it is and which ``comm.*`` fields set it.
    field : str or None
        The ``comm`` field holding a constant component's value [s]; None for the drawn
        part (at most one per model), whose samples are the model's delay minus the
        constants.
    """

    name: str
    doc: str
    field: str | None = None


def radio_legs(name: str, doc: str) -> tuple[DelayComponent, ...]:
    """The components of a model whose drawn part ``name`` sits between the constant
    uplink (``comm.tau_ul_s``) and downlink (``comm.tau_dl_s``) legs, in that order."""
    return (
        DelayComponent("tau_ul_s", "uplink latency comm.tau_ul_s (constant)", "tau_ul_s"),
        DelayComponent(name, doc),
        DelayComponent("tau_dl_s", "downlink latency comm.tau_dl_s (constant)", "tau_dl_s"),
    )


@dataclass(frozen=True)
class DeliveryModel(abc.ABC):
    """A warning-delivery model: its identity and its draw of the warning's reception.

    Subclass it, implement :meth:`draw_warned` and register an instance with
    :func:`v2xsafety.comm.models.register_delivery_model`; its ``name`` then becomes a
    value of ``comm.scheme`` (any letter case) and of every ``--scheme`` option.

    Attributes
    ----------
    name : str
        The scheme's name, e.g. ``"V2I"``; unique in any letter case; the spelling
        given here is the canonical one stored in ``comm.scheme``.
    colour : str
        A matplotlib colour of the scheme in every figure.
    description : str
        One line, shown in ``--help`` and the docs.
    has_warning : bool
        False when the model never delivers an infrastructure warning (NC): the add-on
        stays off and the add-on gains play no part (Sec. 4 bounds, ``tune``).
    meets_traffic_load : bool
        True when the warning passes the LTE base station's FIFO queue (V2I): with
        ``traffic.source = "sumo"`` each run's warning then meets the SUMO load
        (``arrival_rate_hz`` and ``in_system`` of :meth:`draw_warned`).
    params : type of Params or None
        The model's own scenario section (its ``section`` class attribute names the TOML
        table and the ``--set`` prefix), or None (the built-ins: ``[comm]`` only).  A
        scenario then holds that section, with its defaults where not given, and binds it
        to the model (:meth:`bind`); :attr:`own` reads it in :meth:`draw_warned`.
    section : Params or None
        The bound section (set by :meth:`bind`; None when unbound).
    """

    name: str
    colour: str = "tab:gray"
    description: str = ""
    has_warning: bool = True
    meets_traffic_load: bool = False
    params: type[Params] | None = field(default=None, kw_only=True)
    section: Any = field(default=None, kw_only=True, compare=False, repr=False)

    def bind(self, section: Params) -> DeliveryModel:
        """A copy of the model holding ``section``, an instance of its :attr:`params`.

        Raises
        ------
        InputError
            The model declares no section, or ``section`` is not of its type.
        """
        if self.params is None or not isinstance(section, self.params):
            raise InputError(
                f"delivery model {self.name!r}: {type(section).__name__} is not its section "
                f"(params = {getattr(self.params, '__name__', None)})"
            )
        return dataclasses.replace(self, section=section)

    @property
    def own(self) -> Params:
        """The model's own section (bound by the scenario, :meth:`bind`).

        Raises
        ------
        InputError
            The model declares a section but none was bound: the values of the scenario's
            table would be ignored silently, so the model refuses to draw.
        """
        if self.params is None:
            raise InputError(f"delivery model {self.name!r} declares no section of its own")
        if self.section is None:
            raise InputError(
                f"delivery model {self.name!r} owns the section [{self.params.section}] but "
                "was not bound to a scenario's: pass Scenario.delivery_part() to the "
                "simulation, or bind(section) it"
            )
        return self.section

    @abc.abstractmethod
    def draw_warned(
        self,
        comm: CommParams,
        seed: np.uint64,
        runs: np.ndarray,
        n_followers: int,
        *,
        arrival_rate_hz: np.ndarray,
        in_system: np.ndarray | None,
    ) -> np.ndarray:
        """Reception time of the warning at every follower of every run [s].

        Parameters
        ----------
        comm : CommParams
            The validated ``[comm]`` section.
        seed : numpy.uint64
            Seed of every draw, in [0, 2^63).
        runs : numpy.ndarray of int64, shape (n_runs,)
            Monte Carlo run indices.  Row i must depend only on (seed, ``runs[i]``),
            never on the batch size or the order of the indices: draw with the keyed
            generator of :mod:`v2xsafety.rng`, ``key(seed, run, vehicle, stream)``
            (streams from ``STREAM_USER`` on are free for extensions).
        n_followers : int
            Followers behind the lead (vehicles 1..n_followers), >= 1.
        arrival_rate_hz : numpy.ndarray of float64, shape (n_runs,)
            Arrival rate of regular traffic each run's warning meets [1/s]
            (``comm.arrival_rate_hz`` unless a traffic load is given); models that do
            not meet the queue ignore it.
        in_system : numpy.ndarray of int64, shape (n_runs,), or None
            Packets in the queue each warning joins (the transient queue), if given.

        Returns
        -------
        numpy.ndarray of float64, shape (n_runs, n_followers)
            Seconds after the lead's detection, >= 0; ``inf`` where the follower never
            receives the warning.  No handover, range or reaction-time fallback:
            :func:`~v2xsafety.comm.delivery.sample_delivery` applies them.
        """

    def components(self) -> tuple[DelayComponent, ...]:
        """The additive parts of :meth:`draw_warned`'s delay, in the order they add up.

        The default is one drawn part, ``delay_s``, the whole delay.  Override it to say
        which constants add on top (``--help`` of ``latency``, docs/model.md and
        ``latency --json`` read it).
        """
        return (DelayComponent("delay_s", "the model's whole delay (drawn)"),)

    def components_text(self) -> str:
        """``"tau_ul_s + tau_f_s + tau_dl_s"``: the components as the sum they form."""
        return " + ".join(c.name for c in self.components())

    def configured(self, comm: CommParams) -> bool:
        """Whether ``comm`` gives what the model needs (TRACE: a trace file).

        Commands that run every registered model by default (``bounds``) skip a model that
        is not configured; asking for it by name still gives the model's own error.
        """
        return True

    def expected_delay_s(self, comm: CommParams, load: CellLoad | None = None) -> float | None:
        """Closed-form warning delay of the first follower used by the Sec. 4 bounds [s].

        Parameters
        ----------
        comm : CommParams
            The ``[comm]`` section.
        load : CellLoad, optional
            The traffic load the warning meets, computed by the traffic layer (None: the
            constant ``comm.arrival_rate_hz``); read by models that meet the queue.

        Returns
        -------
        float or None
            ``None`` (the default) when the model has none: the bounds then use the
            median of sampled first-follower delays (see
            :func:`v2xsafety.analysis.bounds.expected_delay`).

        Notes
        -----
        Before issue 22 this method took the whole scenario, ``expected_delay_s(scenario)``;
        an override with that one-argument signature still works through
        :func:`v2xsafety.scenario.parts.expected_delay_s`, with a DeprecationWarning.
        """
        return None
