"""Autonomous emergency braking of the vehicle under test, ``controller.law = "aeb"``.

A longitudinal model of a production-style AEB function with its forward collision
warning (FCW) and the driver it warns, for the standard AEB tests
(:mod:`v2xsafety.experiments.ncap`).  Parameters in ``[aeb]``
(:class:`AebParams`); docs/model.md, "Standard AEB tests", and docs/assumptions.md,
"AEB function", give the reasoning behind every default.

The forward sensor
    sees the predecessor when the bumper-to-bumper gap is at most ``sensor_range_m``
    (the field of view reduced to a range in a longitudinal model: lateral overlap and
    azimuth do not enter).  It samples the gap g and the closing speed
    ``dv = v_i - v_{i-1}`` every ``sensor_period_s`` and delivers each sample
    ``sensor_latency_s`` later (at the first controller step at or after it); in between
    the function works with the last delivered sample (sample and hold).  Time to
    collision ``TTC = g / dv`` for ``dv > 0``, else infinite.
The FCW
    warns the driver once the sampled TTC falls to ``fcw_ttc_s``; the driver then brakes
    ``driver_reaction_s`` later at ``driver_decel_mps2`` (requested deceleration).
    ``driver`` says who that is: ``"human"`` (default; also reacts to brake lights and
    looming, below), ``"robot"`` (the brake robot of the protocols' FCW tests: reacts to
    the FCW, or to the V2X warning shown as one, and to nothing else) or ``"none"`` (no
    driver braking: the protocols' AEB tests, Euro NCAP AEB C2C v4.3.1 sec. 8.4.5, UN
    R152 paras. 6.4/6.5).  The sensor's first sample is taken at ``t = sensor_phase_s``
    (its sampling phase), then every ``sensor_period_s``.
Staged automatic braking
    a partial stage at ``partial_decel_mps2`` from ``TTC <= partial_ttc_s`` and full braking
    (``FULL_BRAKE_MPS2``: whatever the brakes, ABS and tyres give) from
    ``TTC <= full_ttc_s``.  Stages only rise while the conflict lasts; when the sampled
    gap opens (``dv < 0``) behind a moving target, the function releases its brakes, the
    driver lifts off, and the vehicle holds its speed again.
The driver without a warning
    reacts, ``driver_reaction_s`` late, to the predecessor's brake lights (its previous
    request below ``-BRAKE_LIGHT_MPS2``) and, if ``driver_looming_ttc_s > 0``, to a target
    closing to that TTC (by eye: the true gap and speeds).  Default 0: the driver never
    reacts to a closing target without brake lights (module "Defaults" below).
The V2X warning (theta = 1 from its reception, any delivery model)
    ``warning_response = "brake"`` (default): the warning is shown to the driver as an
    FCW (the reaction time starts at its reception) and the function starts partial
    braking at once, without waiting for the sensor's TTC; the full stage still follows
    the sensor.  The partial stage also stands for the brake pre-fill: when full braking
    comes, the brake pressure rises from the partial level, not from zero (the vehicle
    model's first-order pressure lag, ``brakes.tau_p_s``).  ``"alert"``: the warning only
    alerts the driver; ``"ignore"``: no effect.  A warning never lowers a request: the
    vehicle requests the strongest of the stages, the driver and the warning.

Before the vehicle first brakes it holds its test speed, as the driving robot holds the
vehicle under test at the test speed in the protocols (within their speed tolerance)
until the system intervenes: the request is ``hold_gain_per_s * (v_set - v)``, never
negative (a speed above v_set coasts, it is not braked), ``v_set`` the speed at the
law's first call (t = 0, the test speed).  Without it the powertrain's lag
(``vehicle.powertrain_tau_s``) left the vehicle about 0.13 km/h below its test speed, so that a car
with no system hit just under a colour band's edge and scored (issue 21 review).  After
the first braking request (function, driver or warning) the hold ends, as the robot
releases the throttle at the intervention.  The law is sensor-based
(``acts_before_informed``): it runs at every controller step.

State: the law keeps its sensor buffer and latches in its memory cells
``obs[i, O_MEM:]`` (:mod:`v2xsafety.control.laws.base`), which the engine starts at 0 and
never touches; column offsets ``K_*`` below, private to this module.  The law publishes
two events, :data:`EVENTS` = ``("fcw", "brake")``: the time of the first FCW (or the
warning shown as one) and of the first braking request (function or driver), read with
:func:`event_times`; :mod:`v2xsafety.experiments.ncap` replays the law over a run's
trace and reads them so.

Defaults (cited in docs/assumptions.md, "AEB function")
    * staging (warning, then partial braking, then full braking when the collision is
      unavoidable) follows Bosch's public description of its automatic emergency braking
      (bosch-mobility.com, "Automatic emergency braking") and the staged TTC model of
      openPASS's AEB component (TTC threshold and deceleration per stage);
    * ``fcw_ttc_s = 2.6`` s: UN R152 (para. 5.2.1.1) asks for the collision warning at
      least 0.8 s before emergency braking starts; 2.6 = partial_ttc_s + 0.8 + a 0.2 s
      margin, which covers the sensor's sampling and latency (0.05 + 0.05 s) so that the
      lead stays above 0.8 s at any sampling phase (tested in tests/test_ncap_protocols.py);
    * ``partial_ttc_s = 1.6`` s at ``partial_decel_mps2 = 4`` m/s^2 and ``full_ttc_s = 0.9`` s:
      our choice within these constraints (R152 asks a braking demand of at least
      5 m/s^2 in the emergency phase, met by the full stage); not figures of one
      manufacturer;
    * ``driver_reaction_s = 1.2`` s: Green (2000, "How long does it take to stop?",
      Transportation Human Factors 2(3)) reports about 0.75 s for expected, about 1.25 s
      for unexpected and about 1.5 s for surprise events; a warned driver sits between;
    * ``driver_decel_mps2 = 6``, ``sensor_range_m = 150``, ``sensor_period_s = 0.05``,
      ``sensor_latency_s = 0.05``: assumptions of ours (typical of published radar data
      sheets and driver studies, not taken from one source), to be varied.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import numpy as np
from numba import njit

from v2xsafety.control.laws.base import O_GAP, O_MEM, O_T, O_U, O_V, ControlLaw
from v2xsafety.errors import InputError
from v2xsafety.params import Params, param
from v2xsafety.vehicle.kernels import FULL_BRAKE_MPS2

__all__ = [
    "LAW",
    "AebParams",
    "aeb_law",
    "event_times",
    "EVENTS",
    "pack",
    "CODE",
    "RESPONSES",
    "DRIVERS",
    "BRAKE_LIGHT_MPS2",
]

CODE = 3  #: index of the law in the package's cached dispatch
RESPONSES = ("ignore", "alert", "brake")  #: warning_response, packed as 0, 1, 2
BRAKE_LIGHT_MPS2 = 0.1  #: [m/s^2] a predecessor requesting more deceleration shows brake lights

#: the events the law publishes, in the order :func:`event_times` writes them
EVENTS = ("fcw", "brake")

# memory cells, offsets from O_MEM (private: read the events with event_times)
K_NEXT = 0  #: time of the sensor's next sample [s]
K_PEND = 1  #: 1 while a sample waits for delivery
K_DUE = 2  #: delivery time of the pending sample [s]
K_PGAP, K_PDV = 3, 4  #: pending sample: gap [m], closing speed [m/s]
K_VALID = 5  #: 1 once a sample was delivered
K_HGAP, K_HDV = 6, 7  #: delivered (held) sample: gap [m], closing speed [m/s]
K_ALERT = 8  #: 1 while the driver is alerted (FCW, warning, brake lights, looming)
K_TALERT = 9  #: time the driver was alerted [s]
K_STAGE = 10  #: automatic braking stage: 0 none, 1 partial, 2 full
K_FCW = 11  #: 1 once the FCW (or the warning shown as one) was issued
K_TFCW = 12  #: time of the first FCW [s]
K_BRAKED = 13  #: 1 once the vehicle requested braking (function or driver)
K_TBRAKE = 14  #: time of the first braking request [s]
K_INIT = 15  #: 0 before the first call; then 1 + the held set speed v_set [m/s]

# packed row
R_ENABLED, R_RANGE, R_PERIOD, R_LATENCY = 1, 2, 3, 4
R_FCW, R_PTTC, R_PDEC, R_FTTC = 5, 6, 7, 8
R_RT, R_DDEC, R_LOOM, R_RESP = 9, 10, 11, 12
R_DRIVER, R_PHASE, R_HOLD = 13, 14, 15
DRIVERS = ("none", "robot", "human")  #: driver, packed as 0, 1, 2


@dataclass(frozen=True)
class AebParams(Params):
    """AEB function, its forward sensor, FCW and driver (``controller.law = "aeb"``)."""

    section: ClassVar[str] = "aeb"

    enabled: bool = param(True, "", "the automatic function (sensor, FCW, braking) is fitted")
    sensor_range_m: float = param(
        150.0, "m", "forward sensor: largest bumper gap at which it sees the target", gt=0.0,
        le=1000.0,
    )  # fmt: skip
    sensor_period_s: float = param(
        0.05, "s", "forward sensor: time between samples (update rate = 1 / period)", gt=0.0,
        le=1.0,
    )  # fmt: skip
    sensor_latency_s: float = param(
        0.05, "s", "forward sensor: delay from a sample to its use (at most sensor_period_s)",
        ge=0.0, le=1.0,
    )  # fmt: skip
    fcw_ttc_s: float = param(2.6, "s", "forward collision warning at this sampled TTC", ge=0.0,
                             le=10.0)  # fmt: skip
    partial_ttc_s: float = param(1.6, "s", "partial braking from this sampled TTC", ge=0.0,
                                 le=10.0)  # fmt: skip
    partial_decel_mps2: float = param(
        4.0, "m/s^2", "deceleration requested by the partial stage (and on a warning)", gt=0.0,
        le=15.0,
    )  # fmt: skip
    full_ttc_s: float = param(0.9, "s", "full braking from this sampled TTC", ge=0.0, le=10.0)
    driver_reaction_s: float = param(
        1.2, "s", "driver: from the alert (FCW, warning, brake lights) to braking", ge=0.0,
        le=5.0,
    )  # fmt: skip
    driver_decel_mps2: float = param(
        6.0, "m/s^2", "driver: deceleration requested when braking", gt=0.0, le=15.0
    )
    driver_looming_ttc_s: float = param(
        0.0, "s", "driver: alerted by a closing target at this TTC without brake lights "
        "(0: never)", ge=0.0, le=10.0,
    )  # fmt: skip
    driver: str = param(
        "human", "", "who brakes besides the function: human (reacts to the FCW, the warning, "
        "brake lights and, if set, looming), robot (a test robot: reacts to the FCW or the "
        "warning shown as one, nothing else) or none (no driver braking: an AEB test)",
        choices=DRIVERS,
    )  # fmt: skip
    sensor_phase_s: float = param(
        0.0, "s", "forward sensor: time of its first sample after t = 0 (the sampling "
        "phase, below sensor_period_s)", ge=0.0, le=1.0,
    )  # fmt: skip
    hold_gain_per_s: float = param(
        2.0, "1/s", "speed hold before the first braking (the driving robot): request "
        "gain * (v_set - v), v_set the speed at t = 0 (0: request 0, no hold)", ge=0.0,
        le=20.0,
    )  # fmt: skip
    warning_response: str = param(
        "brake", "", "on the V2X warning: brake (FCW and partial braking), alert (FCW only) "
        "or ignore", choices=RESPONSES,
    )  # fmt: skip

    def _check(self) -> None:
        if not self.sensor_phase_s < self.sensor_period_s:
            raise InputError(
                f"aeb.sensor_phase_s = {self.sensor_phase_s!r} is out of range: allowed "
                f"[0, aeb.sensor_period_s = {self.sensor_period_s!r}) s"
            )
        if self.sensor_latency_s > self.sensor_period_s:
            raise InputError(
                f"aeb.sensor_latency_s = {self.sensor_latency_s!r} is out of range: allowed "
                f"[0, aeb.sensor_period_s = {self.sensor_period_s!r}] s (one sample in flight)"
            )
        # fcw_ttc_s = 0: no FCW fitted (an AEB-only system, as `ncap` documents it)
        fcw_ok = self.fcw_ttc_s == 0.0 or self.fcw_ttc_s >= self.partial_ttc_s
        if not (fcw_ok and self.partial_ttc_s >= self.full_ttc_s):
            raise InputError(
                f"aeb.fcw_ttc_s = {self.fcw_ttc_s!r}, aeb.partial_ttc_s = "
                f"{self.partial_ttc_s!r}, aeb.full_ttc_s = {self.full_ttc_s!r}: they must not "
                "increase (warning first, then partial, then full braking; fcw_ttc_s = 0: no FCW)"
            )


@njit(cache=True, inline="always")
def _deliver(mem, t):
    """The pending sensor sample becomes the held one once its delivery time has come
    (``mem``: the vehicle's memory cells, ``obs[i, O_MEM:]``)."""
    if mem[K_PEND] != 0.0 and t >= mem[K_DUE] - 1e-9:
        mem[K_PEND] = 0.0
        mem[K_VALID] = 1.0
        mem[K_HGAP] = mem[K_PGAP]
        mem[K_HDV] = mem[K_PDV]


@njit(cache=True, inline="always")
def aeb_law(i, obs, W, theta_i, row):
    """Requested acceleration of the AEB vehicle ``i`` [m/s^2] (module docstring).

    ``row`` = (code, enabled, range [m], period [s], latency [s], fcw TTC [s], partial
    TTC [s], partial decel [m/s^2], full TTC [s], driver reaction [s], driver decel
    [m/s^2], driver looming TTC [s], warning response 0/1/2, driver 0/1/2 (none, robot,
    human), sensor phase [s], speed-hold gain [1/s]).  Keeps its state in
    ``obs[i, O_MEM + K_*]``.
    """
    mem = obs[i, O_MEM:]  # the vehicle's memory cells (one row view: less to compile)
    t = obs[i, O_T]
    gap = obs[i, O_GAP]
    dv = obs[i, O_V] - obs[i - 1, O_V]
    eps = 1e-9
    # --- forward sensor: its phase, then deliver what is due, sample, deliver if no latency ---
    if mem[K_INIT] == 0.0:
        mem[K_INIT] = 1.0 + obs[i, O_V]  # 1 + the set speed the hold keeps
        mem[K_NEXT] = t + row[R_PHASE]
    _deliver(mem, t)
    if t >= mem[K_NEXT] - eps:
        mem[K_PEND] = 1.0
        mem[K_DUE] = t + row[R_LATENCY]
        mem[K_PGAP] = gap
        mem[K_PDV] = dv
        mem[K_NEXT] = mem[K_NEXT] + row[R_PERIOD]
        if mem[K_NEXT] <= t + eps:  # a period below T_s
            mem[K_NEXT] = t + row[R_PERIOD]
        _deliver(mem, t)
    seen = mem[K_VALID] != 0.0 and mem[K_HGAP] <= row[R_RANGE]
    hdv = mem[K_HDV]
    ttc = np.inf
    if seen and hdv > 0.0:
        ttc = max(mem[K_HGAP], 0.0) / hdv
    # --- release: the gap opens behind a moving target ---
    if seen and hdv < 0.0 and obs[i - 1, O_V] > 0.5:
        mem[K_STAGE] = 0.0
        mem[K_ALERT] = 0.0
        return 0.0
    enabled = row[R_ENABLED] != 0.0
    resp = row[R_RESP]
    # --- FCW and the warning ---
    fcw_now = enabled and ttc <= row[R_FCW]
    warned = theta_i >= 0.5 and resp >= 1.0
    if (fcw_now or warned) and mem[K_FCW] == 0.0:
        mem[K_FCW] = 1.0
        mem[K_TFCW] = t
    # --- the driver's alert: FCW, warning (robot and human), brake lights, looming (human) ---
    drv = row[R_DRIVER]
    lights = obs[i - 1, O_U] < -BRAKE_LIGHT_MPS2
    looming = row[R_LOOM] > 0.0 and dv > 0.0 and max(gap, 0.0) <= row[R_LOOM] * dv
    if drv >= 2.0:
        alert = fcw_now or warned or lights or looming
    elif drv >= 1.0:
        alert = fcw_now or warned
    else:
        alert = False
    if alert and mem[K_ALERT] == 0.0:
        mem[K_ALERT] = 1.0
        mem[K_TALERT] = t
    # --- automatic stages (latched while the conflict lasts) ---
    stage = mem[K_STAGE]
    if enabled:
        if ttc <= row[R_FTTC]:
            stage = 2.0
        elif ttc <= row[R_PTTC] and stage < 1.0:
            stage = 1.0
    if theta_i >= 0.5 and resp >= 2.0 and stage < 1.0:
        stage = 1.0
    mem[K_STAGE] = stage
    u = 0.0
    if stage >= 2.0:
        u = FULL_BRAKE_MPS2
    elif stage >= 1.0:
        u = -row[R_PDEC]
    if mem[K_ALERT] != 0.0 and t >= mem[K_TALERT] + row[R_RT] - eps:
        u = min(u, -row[R_DDEC])
    if u < 0.0 and mem[K_BRAKED] == 0.0:
        mem[K_BRAKED] = 1.0
        mem[K_TBRAKE] = t
    if mem[K_BRAKED] == 0.0 and u == 0.0:  # the robot holds the test speed
        u = max(row[R_HOLD] * (mem[K_INIT] - 1.0 - obs[i, O_V]), 0.0)
    return u


@njit(cache=True)
def event_times(obs, i, out):
    """The times of the events :data:`EVENTS` of vehicle ``i`` so far [s].

    ``out[0]``: the first FCW (or the V2X warning shown as one); ``out[1]``: the first
    braking request (function or driver); NaN for an event that has not happened.  Read
    from the law's memory cells ``obs[i, O_MEM:]`` after :func:`aeb_law`'s call.
    """
    m = O_MEM
    out[0] = obs[i, m + K_TFCW] if obs[i, m + K_FCW] != 0.0 else np.nan
    out[1] = obs[i, m + K_TBRAKE] if obs[i, m + K_BRAKED] != 0.0 else np.nan


def pack(p: AebParams, ctx=None) -> np.ndarray:
    """The row of ``[aeb]`` in the layout of :func:`aeb_law` (code first; the engine
    context is not used)."""
    return np.array(
        [
            CODE,
            float(p.enabled),
            p.sensor_range_m,
            p.sensor_period_s,
            p.sensor_latency_s,
            p.fcw_ttc_s,
            p.partial_ttc_s,
            p.partial_decel_mps2,
            p.full_ttc_s,
            p.driver_reaction_s,
            p.driver_decel_mps2,
            p.driver_looming_ttc_s,
            float(RESPONSES.index(p.warning_response)),
            float(DRIVERS.index(p.driver)),
            p.sensor_phase_s,
            p.hold_gain_per_s,
        ],
        dtype=float,
    )


LAW = ControlLaw(
    name="aeb",
    kernel=aeb_law,
    pack=pack,
    params=AebParams,
    acts_before_informed=True,
    uses_trigger=True,
    description="AEB of the vehicle under test: sensor, FCW, driver, staged braking, the "
    "V2X warning; parameters in [aeb]",
    reference="Bosch AEB description; Euro NCAP AEB C2C v4.3.1; UN R152 (docs/assumptions.md)",
    builtin_code=CODE,
    events=EVENTS,
    event_times=event_times,
)
