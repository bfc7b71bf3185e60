"""Python shell of the scenario engine: validate, draw randomness, build arrays, run, wrap.

:func:`simulate_platoon` orchestrates one batch, top down: the parts (``_with_scheme``,
``_with_law``, ``_law_batch``), the warning's way (:mod:`v2xsafety.experiments.warning`),
the engine's arrays and run (``_run_engine``: ``_initial_state``, ``_engine_config``,
:func:`~v2xsafety.experiments.engine.run_kernel`), the derived metrics, and the result
(:class:`~v2xsafety.experiments.result.PlatoonResult`).

>>> from v2xsafety.scenario import load_scenario
>>> from v2xsafety.experiments import simulate_platoon
>>> res = simulate_platoon(load_scenario("scenarios/case2.toml"), scheme="SV2I")  # doctest: +SKIP
>>> res.follower_table()["collision"]  # doctest: +SKIP
"""

from __future__ import annotations

import warnings

import numpy as np

from v2xsafety.comm.models import DeliveryModel
from v2xsafety.constants import KPH
from v2xsafety.control.consensus import adjacency, require_stable
from v2xsafety.control.laws import get_law
from v2xsafety.control.laws.base import N_MEM, N_OBS, O_MEM, ControlLaw
from v2xsafety.errors import InputError
from v2xsafety.experiments.engine import (
    C_ALWAYS,
    C_AMAX,
    C_BONLY,
    C_CONTACT,
    C_D,
    C_DT,
    C_EVERY,
    C_H,
    C_IMPV,
    C_LGAIN,
    C_LHOLD,
    C_LKIND,
    C_LSTART,
    C_NCTRL,
    C_NOISE,
    C_REST,
    C_SUB,
    KERNEL_METRICS,
    NCFG,
    init_rows,
    run_kernel,
)
from v2xsafety.experiments.result import PlatoonResult
from v2xsafety.experiments.warning import (
    EventSteps,
    event_steps,
    resolve_model,
    warning_delivery,
)
from v2xsafety.rng import STREAM_DANGER, uniforms
from v2xsafety.scenario import parts
from v2xsafety.scenario.lead import lead_program
from v2xsafety.scenario.schema import Scenario
from v2xsafety.vehicle import kernels as vk
from v2xsafety.vehicle.braking import (
    pack_platoon_vehicles,
    vehicle_lateral_reserve,
    vehicle_lengths,
)

__all__ = [
    "PlatoonResult",
    "simulate_platoon",
    "danger_times",
    "EquilibriumWarning",
    "HorizonWarning",
    "initial_requests",
]


def _law_rows(law_row: np.ndarray, n_runs: int, rows: np.ndarray | None, name: str) -> np.ndarray:
    if rows is None:
        return np.tile(law_row, (n_runs, 1))
    rows = np.ascontiguousarray(rows, dtype=float)
    if rows.ndim != 2 or rows.shape[0] != n_runs or not np.all(np.isfinite(rows)):
        raise InputError(
            f"{name} has shape {rows.shape}: expected ({n_runs}, L) finite values, one row per run"
        )
    return rows


def initial_requests(sc: Scenario, law=None, law_row=None, W=None) -> np.ndarray:
    """Each follower's request right after a warning at t = 0 [m/s^2], shape (N - 1,).

    The scenario's law evaluated once on the initial state with theta = 1 (its memory
    cells at 0): how far the platoon starts from the law's equilibrium, where it asks 0.
    """
    from v2xsafety.control.laws.base import N_OBS, O_GAP, O_LEN, O_P, O_V, O_VE, O_X
    from v2xsafety.control.spacing import spacing_errors_array
    from v2xsafety.experiments.engine.callback import call_law

    law = sc.law_part() if law is None else law
    law_row = parts.law_row(sc) if law_row is None else law_row
    n = sc.platoon.n_vehicles
    W = adjacency(n, sc.controller.topology) if W is None else W
    v = np.asarray(sc.platoon.initial_speeds_kph, dtype=float) * KPH
    x = np.concatenate([[0.0], -np.cumsum(np.asarray(sc.cg_gaps_m(), dtype=float))])
    lengths = vehicle_lengths(sc)
    obs = np.zeros((n, N_OBS))
    obs[:, O_X], obs[:, O_V], obs[:, O_LEN] = x, v, lengths
    obs[0, O_GAP] = np.inf
    obs[1:, O_GAP] = x[:-1] - x[1:] - 0.5 * (lengths[:-1] + lengths[1:])
    obs[:, O_P], obs[:, O_VE] = spacing_errors_array(
        x, v, sc.controller.standstill_spacing_m, sc.controller.time_headway_s
    )
    # through the law's C callback, which the engine's run compiles (or loads) anyway: its
    # dispatcher would compile the law a second time (callback.call_law)
    return np.array([call_law(law.kernel, i, obs, W, 1.0, law_row) for i in range(1, n)])


def _equilibrium_warning(sc: Scenario, law, law_row: np.ndarray, W: np.ndarray) -> None:
    """One line on stderr when the law's first request after a warning exceeds the limit.

    Evaluated on the initial state with theta = 1 (:func:`initial_requests`): a platoon
    that starts far from its spacing policy's equilibrium (a 40 m gap under the paper's law
    asks +38 m/s^2), where the result is decided by ``controller.max_accel_mps2`` and the
    powertrain, not the law.
    """
    amax = sc.controller.max_accel_mps2
    asks = initial_requests(sc, law, law_row, W)
    worst = int(np.argmax(asks))
    once = (law.name, worst, round(asks[worst], 3), amax)
    if asks[worst] > amax and once not in _WARNED:
        _WARNED.add(once)
        warnings.warn(
            f"the platoon starts far from the spacing policy's equilibrium: controller.law = "
            f"{law.name!r} asks vehicle {worst + 1} for {asks[worst]:+.3g} m/s^2 right after a "
            f"warning, more than controller.max_accel_mps2 = {amax:g} lets it reach: the "
            "acceleration limits, not the law, shape its first response (start at rest with "
            "platoon.start = 'equilibrium'; see controller.brake_only_after_warning)",
            EquilibriumWarning,
            stacklevel=3,
        )


_WARNED: set[tuple] = set()  # warn once per process and situation (sweeps repeat them)


def _moving_warning(stopped: np.ndarray, horizon_s: float) -> None:
    """One line naming the vehicles still moving at the horizon (their stop metrics: NaN)."""
    moving = stopped < 0.5
    if not moving.any():
        return
    veh = np.nonzero(moving.any(axis=0))[0]
    once = (tuple(veh.tolist()), horizon_s)
    if once in _WARNED:
        return
    _WARNED.add(once)
    runs = int(moving.any(axis=1).sum())
    names = ", ".join(str(int(v)) for v in veh[:10]) + (", ..." if veh.size > 10 else "")
    warnings.warn(
        f"vehicle{'s' if veh.size > 1 else ''} {names} still "
        f"move{'' if veh.size > 1 else 's'} at sim.horizon_s = "
        f"{horizon_s:g} s in {runs} of {stopped.shape[0]} runs: their stopping_distance_m and "
        "stop_time_s are null and min_gap_m covers only the horizon (lengthen sim.horizon_s; a "
        "law that closes on its standstill gap asymptotically, as acc while warned, stands "
        "still only much later: docs/model.md, 'Laws compare by simulated time')",
        HorizonWarning,
        stacklevel=3,
    )


class HorizonWarning(UserWarning):
    """Some vehicle still moves when the simulated horizon ends."""


class EquilibriumWarning(UserWarning):
    """The scenario starts far from the spacing policy's equilibrium."""


def _vehicle_rows(sc: Scenario) -> tuple[np.ndarray, np.ndarray]:
    """Packed parameter rows (U, NP), one per distinct vehicle, and each vehicle's row."""
    vp, vrow = pack_platoon_vehicles(sc)
    vp = np.ascontiguousarray(vp)
    vp[:, vk.P_ACCEL_CAP] = sc.controller.max_accel_mps2  # ISO 15622 ceiling, eq. (1.8)
    return vp, vrow


def danger_times(scenario: Scenario, run_ids: np.ndarray) -> np.ndarray:
    """Time of the (first) danger of every run [s].

    scripted: ``danger.time_s``.  bernoulli: at each controller step a danger
    occurs with probability ``p = rate_per_s * T_s`` (the Bernoulli process of
    Sec. 2.2); the first occurrence is drawn exactly by inverting the geometric
    distribution of its step, ``k = ceil(log U / log(1 - p))``, from one draw per
    run.  ``inf`` when no danger occurs within the horizon.
    """
    d = scenario.danger
    if d.mode == "scripted":
        return np.full(run_ids.shape[0], d.time_s)
    ts = scenario.controller.sample_time_s
    p = min(d.rate_per_s * ts, 1.0)
    u = uniforms(scenario.sim.seed, run_ids, 0, STREAM_DANGER)
    k = np.ceil(np.log(u) / np.log1p(-p)) if p < 1.0 else np.ones_like(u)
    t = (k - 1.0) * ts
    return np.where(t <= scenario.sim.horizon_s, t, np.inf)


def simulate_platoon(
    scenario: Scenario,
    *,
    scheme: str | DeliveryModel | None = None,
    law: str | ControlLaw | None = None,
    n_runs: int = 1,
    first_run: int = 0,
    n_trace: int = 1,
    gain_rows: np.ndarray | None = None,
    law_rows: np.ndarray | None = None,
    warn: bool = True,
) -> PlatoonResult:
    """Simulate the platoon of ``scenario`` for ``n_runs`` Monte Carlo runs.

    The warning's way (danger, cell load, delivery model, reception steps) is that of
    :mod:`v2xsafety.experiments.warning`; the model is asked once per batch.

    Parameters
    ----------
    scenario : Scenario
        Validated scenario; ``sim.seed`` seeds every draw.
    scheme : str or DeliveryModel, optional
        Overrides ``comm.scheme``: a registered name (any letter case) or the model
        itself (as :func:`scipy.integrate.solve_ivp` takes a method's name or class).
        A model not registered under its name needs no registration: the result's
        ``scenario`` keeps its ``comm.scheme`` and :attr:`PlatoonResult.scheme` names
        the model.
    law : str or ControlLaw, optional
        Overrides ``controller.law`` likewise: a registered name or the law itself
        (:class:`v2xsafety.control.laws.base.ControlLaw`).  An unregistered law is
        handed in to the result's scenario (``Scenario.handed_in``), whose
        ``controller.law`` then names it, and :attr:`PlatoonResult.law_name` too; it
        packs its row with its own ``pack`` from its own section of the scenario (its
        params class's defaults when the scenario has none).
    n_runs : int
        Number of runs B.  Run ``first_run + b`` depends only on the seed and its
        index, never on ``n_runs`` or on the thread count.
    first_run : int
        Index of the first run.
    n_trace : int
        Keep traces of the first ``n_trace`` runs (every ``sim.trace_every`` steps).
    gain_rows : ndarray, shape (n_runs, 6), optional
        Per-run SI gains (cp, cv, cp0, cv0, delta_cp, delta_cv) of the consensus law
        replacing the scenario's, e.g. to sweep the add-on gains in one batch (their
        stability is the caller's responsibility).
    law_rows : ndarray, shape (n_runs, L), optional
        Per-run packed rows of any law (``ControlLaw.pack`` layout), replacing the
        scenario's; not with ``gain_rows``.
    warn : bool
        Emit the one-line warnings about the scenario (a start far from the spacing
        equilibrium, vehicles still moving at the horizon); searches that run many
        candidate scenarios (tuning, budget) pass False.
    """
    sc, model, private = _with_scheme(scenario, scheme)
    sc, law, private_law = _with_law(sc, law)
    run_ids = _run_ids(sc, n_runs, first_run)
    n = sc.platoon.n_vehicles
    W = adjacency(n, sc.controller.topology)
    if law.name == "consensus":  # the closed loop (2) is the consensus law's
        require_stable(sc.section_params("consensus"), sc.controller, n)
    law_row = parts.law_row(sc, law)  # its own section, registered or not
    law_batch = _law_batch(law, law_row, run_ids, gain_rows, law_rows)
    if warn:
        _equilibrium_warning(sc, law, law_row, W)
    # randomness: danger times and warning delays, keyed by (seed, run, vehicle)
    t_danger = danger_times(sc, run_ids)
    delivery, lam, n_q = warning_delivery(sc, run_ids, n - 1, model)
    steps = event_steps(t_danger, delivery, sc.controller.sample_time_s)
    n_trace = int(min(max(n_trace, 0), n_runs))
    metrics, trace, events = _run_engine(sc, law, law_batch, W, steps, run_ids, n_trace)
    if warn:
        _moving_warning(metrics["stopped"], sc.sim.horizon_s)
    _add_derived_metrics(sc, metrics, steps.has_danger, delivery)
    return PlatoonResult(
        scenario=sc,
        run_ids=run_ids,
        metrics=metrics,
        time_s=np.arange(trace.shape[2]) * sc.sim.dt_s * sc.sim.trace_every,
        traces=trace[:n_trace],
        extras={
            "danger_time_s": t_danger,
            "warned": delivery.warned,
            "warning_attempts": delivery.attempts,
            "arrival_rate_hz": lam,  # the load the warnings met (None: not a queue's)
            "in_system": n_q,
        },
        model_name=model.name if private else None,
        law_name=law.name if private_law else None,
        events=events,
    )


def _with_scheme(
    scenario: Scenario, scheme: str | DeliveryModel | None
) -> tuple[Scenario, DeliveryModel, bool]:
    """The scenario with ``scheme`` applied, its delivery model, and whether that model
    is private (not registered under its name: ``comm.scheme`` is then left as it is)."""
    if scheme is None:  # a handed-in model of the scenario's, else the registry's
        return scenario, scenario.delivery_part(), False
    model, registered = resolve_model(scheme)
    if not registered:
        return scenario, model, True
    return scenario.replace(comm=scenario.comm.replace(scheme=model.name)), model, False


def _with_law(
    scenario: Scenario, law: str | ControlLaw | None
) -> tuple[Scenario, ControlLaw, bool]:
    """The scenario with ``law`` applied, the law itself, and whether it is unregistered.

    An unregistered law is handed in to the scenario (``Scenario.handed_in``, first, so
    that it wins over a registered law of the same name), whose ``controller.law`` then
    names it.
    """
    if law is None:
        law = scenario.law_part()
    elif not isinstance(law, ControlLaw):
        law = get_law(law)
    try:
        registered = get_law(law.name) is law
    except InputError:
        registered = False
    if scenario.law_part() is law:
        return scenario, law, not registered
    ctrl = scenario.controller.replace(law=law.name)
    if registered:
        return scenario.replace(controller=ctrl), law, False
    handed = (law, *(p for p in scenario.handed_in if p is not law))
    return scenario.replace(controller=ctrl, handed_in=handed), law, True


def _run_ids(sc: Scenario, n_runs: int, first_run: int) -> np.ndarray:
    """The batch's run indices, ``first_run`` .. ``first_run + n_runs - 1``."""
    if n_runs < 1:
        raise InputError(f"n_runs = {n_runs} is out of range: allowed [1, inf)")
    if first_run < 0:
        raise InputError(f"first_run = {first_run} is out of range: allowed [0, inf)")
    if sc.platoon.n_vehicles < 2:
        raise InputError("platoon.initial_speeds_kph has 1 entry: at least 2 vehicles needed")
    return np.arange(first_run, first_run + n_runs, dtype=np.int64)


def _law_batch(
    law: ControlLaw,
    law_row: np.ndarray,
    run_ids: np.ndarray,
    gain_rows: np.ndarray | None,
    law_rows: np.ndarray | None,
) -> np.ndarray:
    """One packed law row per run: the scenario's, ``law_rows``, or consensus gains."""
    n_runs = run_ids.shape[0]
    if gain_rows is not None:
        if law.name != "consensus" or law_rows is not None:
            raise InputError("gain_rows is for controller.law = 'consensus' without law_rows")
        g = np.ascontiguousarray(gain_rows, dtype=float)
        if g.shape != (n_runs, 6) or not np.all(np.isfinite(g)):
            raise InputError(f"gain_rows has shape {g.shape}: expected ({n_runs}, 6) finite gains")
        law_rows = np.column_stack([np.full(n_runs, law_row[0]), g])
    batch = _law_rows(law_row, n_runs, law_rows, "law_rows")
    if 0 <= law.run_column < batch.shape[1]:  # a law keying its own random draws
        batch = batch.copy()
        batch[:, law.run_column] = run_ids
    return batch


def _initial_state(sc: Scenario, n_runs: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """State rows (one per vehicle, run-major), parameter rows and each vehicle's row."""
    n = sc.platoon.n_vehicles
    vp, vrow = _vehicle_rows(sc)
    state = np.zeros((n_runs * n, vk.NS))
    speeds = np.asarray(sc.platoon.initial_speeds_kph) * KPH
    gaps = np.asarray(sc.cg_gaps_m())  # CG to CG, whatever platoon.initial_gap_reference
    x0 = np.concatenate([[0.0], -np.cumsum(gaps)])
    init_rows(state, np.tile(speeds, n_runs), np.tile(x0, n_runs), vp, vrow)
    return state, vp, vrow


def _engine_config(sc: Scenario, law: ControlLaw, lead) -> np.ndarray:
    """The engine's settings row (``C_*`` of :mod:`v2xsafety.experiments.engine`)."""
    ctrl = sc.controller
    cfg = np.zeros(NCFG)
    cfg[C_DT] = sc.sim.dt_s
    cfg[C_SUB] = sc.control_substeps
    cfg[C_NCTRL] = int(np.ceil(sc.sim.horizon_s / ctrl.sample_time_s - 1e-9))
    cfg[C_NOISE] = float(np.sqrt(ctrl.noise_variance_m2ps4))
    cfg[C_EVERY] = sc.sim.trace_every
    cfg[C_D] = ctrl.standstill_spacing_m
    cfg[C_H] = ctrl.time_headway_s
    cfg[C_AMAX] = ctrl.max_accel_mps2
    cfg[C_BONLY] = float(ctrl.brake_only_after_warning)
    cfg[C_ALWAYS] = float(law.acts_before_informed)
    cfg[C_LKIND] = lead.kind
    cfg[C_LGAIN] = lead.gain
    cfg[C_LHOLD] = lead.hold_after_s
    cfg[C_LSTART] = float(lead.from_start)
    cfg[C_CONTACT] = float(sc.contact.enabled)
    cfg[C_REST] = sc.contact.restitution
    cfg[C_IMPV] = sc.contact.count_speed_mps
    return cfg


def _run_engine(
    sc: Scenario,
    law: ControlLaw,
    law_batch: np.ndarray,
    W: np.ndarray,
    steps: EventSteps,
    run_ids: np.ndarray,
    n_trace: int,
) -> tuple[dict[str, np.ndarray], np.ndarray, dict[str, np.ndarray]]:
    """Build the arrays, run the kernel; the per-vehicle metrics by name, the traces and
    the law's published events by name (:func:`_law_events`)."""
    state, vp, vrow = _initial_state(sc, run_ids.shape[0])
    memory = np.zeros((run_ids.shape[0], sc.platoon.n_vehicles, N_MEM)) if law.events else None
    lead = lead_program(sc)
    metrics_arr, trace = run_kernel(
        state,
        vp,
        vrow,
        vehicle_lengths(sc),
        steps.timing,
        steps.danger,
        W,
        law_batch,
        _engine_config(sc, law, lead),
        lead.t_s,
        lead.values,
        sc.sim.seed,
        run_ids,
        n_trace,
        law_kernel=None if law.builtin_code >= 0 else law.kernel,
        memory=memory,
    )
    metrics = {m: metrics_arr[:, :, c] for c, m in enumerate(KERNEL_METRICS)}
    return metrics, trace, _law_events(law, memory)


def _law_events(law: ControlLaw, memory: np.ndarray | None) -> dict[str, np.ndarray]:
    """The law's published events of each run and vehicle, by name: ``event_times`` read
    from the law's memory cells each run ended with (``memory`` (B, N, N_MEM)), never
    from the cells' layout; (B, N) times [s], NaN where an event did not happen."""
    if memory is None:
        return {}
    nb, n = memory.shape[0], memory.shape[1]
    times = np.full((len(law.events), nb, n), np.nan)
    obs = np.zeros((n, N_OBS))
    ev = np.empty(len(law.events))
    for b in range(nb):
        obs[:, O_MEM:] = memory[b]
        for i in range(n):
            law.event_times(obs, i, ev)
            times[:, b, i] = ev
    return {name: times[k] for k, name in enumerate(law.events)}


def _add_derived_metrics(
    sc: Scenario, metrics: dict[str, np.ndarray], has_danger: np.ndarray, delivery
) -> None:
    """In place: each axle's lateral reserve (eq. 1.13) and the warning's own delay."""
    for axle in ("front", "rear"):  # each vehicle with its own tyre, eq. (1.13)
        slip = metrics[f"max_slip_{axle}"]
        metrics[f"lateral_reserve_{axle}"] = vehicle_lateral_reserve(sc, slip)
    delay = metrics["warning_delay_s"]
    delay[:, 0] = np.where(has_danger, 0.0, np.nan)
    # braking_start_s has when the follower acted; this the warning's own delay
    delay[:, 1:] = np.where(has_danger[:, None], delivery.warning_delay_s, np.nan)
