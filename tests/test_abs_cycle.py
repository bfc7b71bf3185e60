"""The Bosch ABS control cycle, ``abs.cycle = "bosch"`` (issue 14; docs/model.md (1.10b)).

Windows and their sources (the same as for the default slip ABS, tests/test_vehicle.py):

* dry, 100 -> 0 km/h with ABS: ADAC braking tests of 500+ cars, 31.3-47.8 m, and within
  15 % of their mean 36.4 m;
* wet, 80.5 km/h (the speed of the wet-grip tyre tests, 35.7-46.5 m): the preset within
  [0.8 x 35.7, 46.5] m, and with friction_scale 0.7 / 0.8 inside 35.7-46.5 m;
* snow, 100 km/h: no published window is used by the existing tests; ours (an assumption,
  docs/assumptions.md) is 0.95 to 1 / 0.85 times v0^2 / (2 mu_peak g): no shorter than the
  tyre's peak allows (5 % margin for drag and rolling resistance), and at least 85 % of the
  peak used on average (the criterion tests/test_vehicle.py applies to the mean friction);
  and within 5 % of the slip ABS.  (Locked wheels stop in 129.2 m here, shorter than either
  ABS: the snow preset keeps 95 % of its peak at lock.)

Cycling frequency: control cycles of the front axle (releases that start a cycle, from
the build-up or the stepped re-increase) per second of ABS activity (v > 5 m/s) within
4-10 Hz, at dt = 1 ms and 0.2 ms.  Source read: BMW's ASC/ABS system description (TIS,
ASC5M51) "depending on the road surface, approx. 5 to 12 control cycles take place per
second"; the 4-10 Hz band
tested is our assumption (the brief's "typical" range), which our cycle meets on all three
surfaces.  Convergence: stopping distance at dt = 1 ms vs 0.2 ms within 1.5 % (measured
<= 0.91 %).
"""

from __future__ import annotations

import numpy as np
import pytest

from v2xsafety.errors import InputError
from v2xsafety.scenario import load_scenario
from v2xsafety.vehicle import AbsParams, pack_vehicle_params, simulate_braking
from v2xsafety.vehicle import kernels as k
from v2xsafety.vehicle.braking import magic_formula_np

V100 = 100.0 / 3.6
LOAD_TRANSFERS = ("pitch", "quasi_static")
BOSCH = "abs.cycle=bosch"


def scen(*overrides: str):
    return load_scenario(None, list(overrides))


def stop(sc, kph=100.0, **kw):
    return simulate_braking(sc, [kph], **kw)


# ------------------------------------------------------------- "slip": unchanged bit for bit

# recorded on branch abs before the Bosch cycle (commit 39afcd5, main at the time):
# (overrides, speed, decel request, distance, time, max |slip| front, rear, ABS-active time)
SLIP_RECORDED = [
    ((), 100.0, None, 41.46423876441625, 2.94, 0.262356015772317, 0.24948030578694064, 2.766),
    (("tyre.surface=wet",), 100.0, None, 49.790875347299, 3.579, 0.13795507282574168,
     0.12022122728353594, 3.3810000000000002),
    (("tyre.surface=snow",), 100.0, None, 135.16969163545932, 9.784, 0.5771723499938652,
     0.45873123847601355, 9.395),
    (("vehicle.load_transfer=quasi_static",), 100.0, None, 40.91153685140068, 2.92,
     0.24997227189014615, 0.2720172472326723, 2.753),
    (("tyre.surface=wet", "vehicle.load_transfer=quasi_static"), 80.0, None, 32.03117935894725,
     2.879, 0.13485931229063505, 0.13486250196607594, 2.685),
    ((), 100.0, 6.0, 65.66841023136406, 4.678, 0.04174178801834372, 0.03447136192531469, 0.0),
    (("tyre.surface=ice",), 60.0, None, 127.26737750879852, 15.609, 0.8271477145016674,
     0.6047257113120661, 14.615),
]  # fmt: skip


@pytest.mark.parametrize("explicit", [False, True])
@pytest.mark.parametrize("case", SLIP_RECORDED, ids=lambda c: f"{'+'.join(c[0]) or 'dry'}-{c[1]}")
def test_slip_cycle_is_unchanged_bit_for_bit(case, explicit):
    ov, kph, dec, dist, t, sf, sr, t_abs = case
    sc = scen(*ov, *(("abs.cycle=slip",) if explicit else ()))
    m = stop(sc, kph, decel_request=dec).metrics
    got = (m["stopping_distance_m"][0], m["stopping_time_s"][0], m["max_slip_front"][0],
           m["max_slip_rear"][0], m["abs_active_s"][0])  # fmt: skip
    assert got == (dist, t, sf, sr, t_abs)


# ------------------------------------------------------------------ "bosch": the windows


@pytest.mark.parametrize("lt", LOAD_TRANSFERS)
def test_bosch_dry_stop_within_adac_range(lt):
    s = stop(scen(BOSCH, f"vehicle.load_transfer={lt}")).metrics["stopping_distance_m"][0]
    assert 31.3 <= s <= 47.8, s
    assert abs(s - 36.4) / 36.4 < 0.15, s


@pytest.mark.parametrize("lt", LOAD_TRANSFERS)
@pytest.mark.parametrize("scale,lo,hi", [(1.0, 0.8 * 35.7, 46.5), (0.8, 35.7, 46.5),
                                         (0.7, 35.7, 46.5)])  # fmt: skip
def test_bosch_wet_stop_within_the_tyre_test_window(lt, scale, lo, hi):
    sc = scen(BOSCH, "tyre.surface=wet", f"tyre.friction_scale={scale}",
              f"vehicle.load_transfer={lt}")  # fmt: skip
    s = stop(sc, 80.5).metrics["stopping_distance_m"][0]
    assert lo <= s <= hi, s


@pytest.mark.parametrize("lt", LOAD_TRANSFERS)
def test_bosch_snow_stop_near_the_tyre_peak(lt):
    sc = scen(BOSCH, "tyre.surface=snow", f"vehicle.load_transfer={lt}")
    s = stop(sc).metrics["stopping_distance_m"][0]
    d = sc.tyre.coefficients[2]
    ideal = V100**2 / (2.0 * d * k.G)
    assert 0.95 * ideal <= s <= ideal / 0.85, (s, ideal)
    # and close to the slip ABS (135.17 m with the pitch mode, 134.76 m quasi-static)
    s_slip = stop(scen("tyre.surface=snow", f"vehicle.load_transfer={lt}"))
    assert abs(s / s_slip.metrics["stopping_distance_m"][0] - 1.0) < 0.05


# ------------------------------------------------- "bosch": no lock, the cycle, its frequency


def _front_cycle(sc, kph=100.0, dt=None):
    res = stop(sc, kph, trace=True, trace_every=1, dt=dt)
    tr = res.trace
    dt = tr["time_s"][1] - tr["time_s"][0]
    ph = tr["abs_front"]
    act = (ph != k.ABS_OFF) & (tr["v_mps"] > 5.0)
    # a cycle starts with a release from the build-up (phase 1, 2) or the stepped
    # re-increase (phase 7); a further release out of the hold of phase 4 (low friction:
    # the wheel did not reach +a) belongs to the same cycle
    starts = (ph[1:] == k.ABS_RELEASE) & np.isin(ph[:-1], (k.ABS_OFF, k.ABS_HOLD, k.ABS_STEP))
    return res, tr, act, np.sum(starts & act[1:]) / (act.sum() * dt)


@pytest.mark.parametrize("lt", LOAD_TRANSFERS)
@pytest.mark.parametrize("surface", ["dry", "wet", "snow"])
def test_bosch_cycles_at_abs_frequencies_without_locking(surface, lt):
    sc = scen(BOSCH, f"tyre.surface={surface}", f"vehicle.load_transfer={lt}")
    res, tr, act, hz = _front_cycle(sc)
    assert act.sum() * sc.sim.dt_s > 1.0  # the ABS acts for most of the stop
    assert 4.0 <= hz <= 10.0, hz
    assert res.metrics["wheel_locked_s"][0] == 0.0
    # largest |slip| (v > 1 m/s): < 0.5 as for the slip ABS on dry and wet; on snow (peak
    # slip 0.31) < 0.6, the slip ABS itself reaching 0.58 there
    top = 0.6 if surface == "snow" else 0.5
    assert res.metrics["max_slip_front"][0] < top
    assert res.metrics["max_slip_rear"][0] < top
    # every phase of the cycle occurs: build-up, hold on -a, release, the holds after it,
    # the increase above +A and the stepped re-increase
    seen = set(np.unique(tr["abs_front"][tr["v_mps"] > 5.0]).tolist())
    assert {k.ABS_RELEASE, k.ABS_HOLD_LOW, k.ABS_STEP} <= seen, seen
    # the friction used stays near the peak: mean mu >= 85 % of it (as for the slip ABS)
    coef = sc.tyre.coefficients
    mu = magic_formula_np(-tr["slip_front"][act], *coef)[0]
    assert np.mean(mu) >= 0.85 * coef[2], np.mean(mu)


def test_bosch_phases_follow_the_state_machine():
    """Transitions seen in a dry stop are the edges of (1.10b), and the stepped re-increase
    alternates pulses (torque rising) with holds (torque kept)."""
    sc = scen(BOSCH)
    _res, tr, _act, _hz = _front_cycle(sc)
    ph = tr["abs_front"].astype(int)
    allowed = {
        (k.ABS_OFF, k.ABS_HOLD), (k.ABS_OFF, k.ABS_RELEASE), (k.ABS_HOLD, k.ABS_RELEASE),
        (k.ABS_HOLD, k.ABS_OFF), (k.ABS_RELEASE, k.ABS_HOLD_LOW),
        (k.ABS_HOLD_LOW, k.ABS_APPLY), (k.ABS_HOLD_LOW, k.ABS_HOLD_HIGH),
        (k.ABS_HOLD_LOW, k.ABS_RELEASE), (k.ABS_HOLD_LOW, k.ABS_STEP),
        (k.ABS_HOLD_HIGH, k.ABS_APPLY), (k.ABS_HOLD_HIGH, k.ABS_STEP),
        (k.ABS_APPLY, k.ABS_HOLD_HIGH), (k.ABS_APPLY, k.ABS_OFF),
        (k.ABS_STEP, k.ABS_RELEASE), (k.ABS_STEP, k.ABS_OFF),
    }  # fmt: skip
    # leaving the ABS (below the cut-off) may happen from any phase: checked while moving
    moving = tr["v_mps"][1:] > sc.abs.cutoff_speed_mps + 0.5
    edges_moving = {
        (a, b) for a, b, mv in zip(ph[:-1], ph[1:], moving, strict=True) if a != b and mv
    }
    assert edges_moving <= allowed, edges_moving - allowed
    assert edges_moving & {(k.ABS_STEP, k.ABS_RELEASE)}  # phase 8: release on -a
    tq = tr["brake_torque_front_nm"]
    dtq = np.diff(tq)
    in_step = (ph[1:] == k.ABS_STEP) & (ph[:-1] == k.ABS_STEP)
    assert np.any(dtq[in_step] > 0.0) and np.any(dtq[in_step] == 0.0)
    # the pulses' torque rise is the step rate
    rate = AbsParams().step_rate_nmps * sc.sim.dt_s
    assert np.max(dtq[in_step]) == pytest.approx(rate, rel=1e-9)


def test_bosch_partial_stop_never_modulates():
    """A 6 m/s^2 stop on dry road (below the road's limit) never wakes the cycle and is the
    slip ABS's stop bit for bit (the reverted first-cycle hold left such stops in APPLY)."""
    b = stop(scen(BOSCH), decel_request=6.0, trace=True, trace_every=1)
    s = stop(scen(), decel_request=6.0)
    assert b.metrics["stopping_distance_m"][0] == s.metrics["stopping_distance_m"][0]
    assert b.metrics["abs_active_s"][0] == 0.0
    assert np.all(b.trace["abs_front"] == k.ABS_OFF) and np.all(b.trace["abs_rear"] == k.ABS_OFF)


# ------------------------------------------------------------------------ "bosch": numerics


@pytest.mark.parametrize("lt", LOAD_TRANSFERS)
@pytest.mark.parametrize("surface,kph", [("dry", 100.0), ("wet", 80.5), ("wet", 100.0),
                                         ("snow", 100.0)])  # fmt: skip
def test_bosch_converges_in_dt(surface, kph, lt):
    sc = scen(BOSCH, f"tyre.surface={surface}", f"vehicle.load_transfer={lt}")
    s1 = stop(sc, kph, dt=0.001).metrics["stopping_distance_m"][0]
    s2 = stop(sc, kph, dt=0.0002).metrics["stopping_distance_m"][0]
    assert abs(s1 - s2) / s2 < 0.015, (s1, s2)


@pytest.mark.parametrize("lt", LOAD_TRANSFERS)
@pytest.mark.parametrize("surface", ["dry", "wet", "snow"])
def test_bosch_frequency_converges_in_dt(surface, lt):
    """At dt = 0.2 ms the cycle stays in 4-10 Hz, within 30 % of the 1 ms frequency (measured:
    up to 25 %, dry quasi-static 6.5 vs 5.2 Hz; a dry stop has only 12-16 cycles, and where
    a phase boundary falls on the step grid moves whole cycles)."""
    sc = scen(BOSCH, f"tyre.surface={surface}", f"vehicle.load_transfer={lt}")
    hz1 = _front_cycle(sc, dt=0.001)[3]
    hz2 = _front_cycle(sc, dt=0.0002)[3]
    assert 4.0 <= hz2 <= 10.0 and abs(hz1 - hz2) / hz2 < 0.3, (hz1, hz2)


# ---------------------------------------------------------------------- layout, validation


def test_packed_columns():
    assert k.P_TAB > k.P_HOLD_LOW and k.P_EXACT_P == k.P_TAB + 2 * (k.N_TAB + 1)
    assert len(k.STATE_NAMES) == k.NS and k.STATE_NAMES[k.S_AW_F] == "wheel_accel_front_mps2"
    ab = AbsParams(cycle="bosch")
    row = pack_vehicle_params(scen(BOSCH))
    kp = row[k.P_KAPPA_PEAK]
    assert row[k.P_ABS_BOSCH] == 1.0 and pack_vehicle_params(scen())[k.P_ABS_BOSCH] == 0.0
    assert row[k.P_AW_MINUS] == ab.decel_threshold_mps2
    assert row[k.P_AW_PLUS] == ab.accel_threshold_mps2
    assert row[k.P_AW_PLUS_HI] == ab.accel_threshold_high_mps2
    assert row[k.P_SLIP_L1] == pytest.approx(ab.lambda1_slip_factor * kp)
    assert row[k.P_STEP_PERIOD] == pytest.approx(ab.step_on_s + ab.step_hold_s)


@pytest.mark.parametrize(
    "overrides,needle",
    [(("abs.cycle=pulse",), "cycle"),
     (("abs.accel_threshold_mps2=40", "abs.accel_threshold_high_mps2=30"),
      "accel_threshold_mps2"),
     (("abs.decel_threshold_mps2=0",), "decel_threshold_mps2"),
     (("abs.step_on_s=0",), "step_on_s")],
)  # fmt: skip
def test_bad_values_are_refused_naming_the_field(overrides, needle):
    with pytest.raises(InputError, match=needle):
        scen(*overrides)
