"""ABS that follows the wheel with any actuator, electronic brake-force distribution and
the wheel-speed limit (issue 23, items 4, 5 and 6; docs/model.md eqs. 1.8d, 1.9b, 1.10).

Tolerances: a faster actuator may lengthen an ABS stop by at most 2 % (the issue's bound);
the EBD cap holds to 1 % once the deceleration has settled (the hydraulic lag tau_p lets
the applied torque trail a falling cap); the wheel-speed limit holds to one step of
wheel spin-up (0.5 m/s).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from v2xsafety.errors import InputError
from v2xsafety.scenario import load_scenario
from v2xsafety.vehicle import kernels as k
from v2xsafety.vehicle import pack_vehicle_params, simulate_braking

ROOT = Path(__file__).resolve().parents[1]
FAST = ("brakes.tau_p_s=0.001", "brakes.max_torque_rate_nmps=1e7")
MID = ("brakes.tau_p_s=0.01", "brakes.max_torque_rate_nmps=1e6")


def scen(*overrides: str):
    return load_scenario(None, list(overrides))


def stop(*overrides: str, kph: float = 100.0) -> float:
    res = simulate_braking(scen(*overrides), kph)
    assert res.stopped[0]
    return float(res.metrics["stopping_distance_m"][0])


# --------------------------------------------------------------------- ABS and actuator


@pytest.mark.parametrize("cycle", ["slip", "bosch"])
@pytest.mark.parametrize("surface", ["dry", "wet", "snow", "ice"])
def test_faster_actuators_do_not_lengthen_abs_stops(cycle, surface):
    base = (f"abs.cycle={cycle}", f"tyre.surface={surface}")
    d0 = stop(*base)
    for act in (FAST, MID):
        d = stop(*base, *act)
        assert d <= 1.02 * d0, (act, d, d0)


def test_default_actuator_rows_are_the_old_ones():
    """Identity at the default actuator: the ABS releases at the actuator's own rate and the
    slip cycle has no release end on wheel acceleration (a_end = inf), so every pinned
    default result is unchanged (tests/test_reproduction_unchanged.py)."""
    for cycle in ("slip", "bosch"):
        row = pack_vehicle_params(scen(f"abs.cycle={cycle}"))
        assert row[k.P_ABS_REL_RATE] == row[k.P_TB_RATE] == 1.0e5
        assert row[k.P_ABS_A_END] == math.inf
        assert row[k.P_REAPPLY_RATE] == 1.0e4 and row[k.P_STEP_RATE] == 2.0e4
    fast = pack_vehicle_params(scen(*FAST))
    assert fast[k.P_ABS_REL_RATE] == 1.0e5 and fast[k.P_ABS_A_END] == 30.0
    slow = pack_vehicle_params(scen("brakes.max_torque_rate_nmps=5e3"))
    assert slow[k.P_ABS_REL_RATE] == slow[k.P_REAPPLY_RATE] == 5.0e3  # the actuator caps them


# ---------------------------------------------------------------------------------- EBD


def _trace(*overrides: str, decel: float | None = None, kph: float = 100.0):
    sc = scen("sim.trace_every=1", *overrides)
    res = simulate_braking(sc, kph, decel_request=decel, trace=True)
    return sc, res


def test_ebd_keeps_the_rear_axle_below_its_peak_under_the_measured_load():
    """Full braking, pitch mode, dry: the rear brake torque stays within (1 - margin) of the
    rear tyres' peak torque R_e D F_z,r at the axle's load of the step (1 % after the rise),
    so the rear slip stays below the peak slip; the fixed split drives it into the ABS."""
    sc, res = _trace("brakes.distribution=ebd")
    tr = res.trace
    d = sc.tyre.coefficients[2]
    cap = 0.9 * sc.vehicle.wheel_radius_m * d * tr["fz_rear_n"]
    late = tr["time_s"] > 0.3
    moving = tr["v_mps"] > 1.0
    assert np.all(tr["brake_torque_rear_nm"][late] <= 1.01 * cap[late] + 1e-9)
    kp = pack_vehicle_params(sc)[k.P_KAPPA_PEAK]
    assert np.max(-tr["slip_rear"][moving]) < kp
    assert np.all(tr["abs_rear"][moving] == k.ABS_OFF)
    fixed = simulate_braking(scen(), 100.0)
    assert fixed.metrics["max_slip_rear"][0] > kp


def test_ebd_partial_braking_meets_the_request():
    """Quasi-static, a 9 m/s^2 request: the fixed 80/20 split asks the rear for more than its
    peak less the margin; EBD caps it and moves the rest to the front, so the stop keeps
    the requested deceleration (MFDD within 1 % of the fixed split's)."""
    qs = "vehicle.load_transfer=quasi_static"
    _sc, ebd = _trace("brakes.distribution=ebd", qs, decel=9.0)
    _sc, fix = _trace(qs, decel=9.0)
    assert ebd.metrics["mfdd_mps2"][0] == pytest.approx(fix.metrics["mfdd_mps2"][0], rel=0.01)
    assert ebd.metrics["max_slip_rear"][0] < fix.metrics["max_slip_rear"][0]
    tr = ebd.trace
    steady = (tr["time_s"] > 0.5) & (tr["v_mps"] > 3.0)
    ratio = tr["brake_torque_front_nm"][steady] / tr["brake_torque_rear_nm"][steady]
    assert np.all(ratio > 0.8 / 0.2)  # the front carries more than its fixed share


def test_fixed_is_the_default_and_the_paper_cases_keep_it():
    assert scen().brakes.distribution == "fixed"
    for case in ("case1.toml", "case2.toml"):
        assert load_scenario(ROOT / "scenarios" / case).brakes.distribution == "fixed"
    assert pack_vehicle_params(scen())[k.P_EBD_ON] == 0.0


# --------------------------------------------------------------------- wheel-speed limit


def _spin(*overrides: str, seconds: float = 12.0) -> np.ndarray:
    vp = pack_vehicle_params(scen(*overrides))[None, :]
    dt = 1e-3
    n = int(seconds / dt)
    out = np.zeros((1, k.NM))
    buf = np.zeros((n + 2, k.NS + 1))
    m = k.brake_trace(vp, 1.0, 3.0, dt, n, 1, out, buf)  # a_req = +3 m/s^2: drive
    return vp[0, k.P_RE] * buf[:m, 1 + k.S_OMEGA_F]


def test_wheel_speed_limit_on_ice_without_traction_control():
    """Ice, traction control off, full drive from 1 m/s: the front wheel spun up to ~150 m/s
    of surface speed (the power limit alone); the rev limiter cuts the drive at 69.4 m/s."""
    off = ("tyre.surface=ice", "vehicle.traction_control=false")
    limited = _spin(*off)
    assert limited.max() <= 69.4 + 0.5 and limited.max() > 60.0
    free = _spin(*off, "vehicle.max_wheel_speed_mps=150")
    assert free.max() > 100.0  # the trap the limit closes
    lower = _spin(*off, "vehicle.max_wheel_speed_mps=20")
    assert lower.max() <= 20.5


def test_braking_takes_the_vehicles_own_sections():
    """simulate_braking needs no scenario: a VehicleSections gives the same stop, and its
    defaults are those of the ``[sim]`` section (so None brakes the default scenario)."""
    from v2xsafety.scenario.schema import SimParams
    from v2xsafety.vehicle.braking import DEFAULT_DT_S, DEFAULT_TRACE_EVERY

    assert (DEFAULT_DT_S, DEFAULT_TRACE_EVERY) == (SimParams().dt_s, SimParams().trace_every)
    sc = scen("tyre.surface=wet")
    a = simulate_braking(sc, [60.0, 100.0], trace=True)
    b = simulate_braking(sc.vehicle_sections(0), [60.0, 100.0], trace=True)
    for name in a.metrics:
        np.testing.assert_array_equal(a.metrics[name], b.metrics[name])
    np.testing.assert_array_equal(a.trace["v_mps"], b.trace["v_mps"])
    c, d = simulate_braking(None, 80.0), simulate_braking(scen(), 80.0)
    assert c.metrics["stopping_distance_m"] == d.metrics["stopping_distance_m"]
    with pytest.raises(InputError, match="VehicleSections"):
        simulate_braking(object(), 80.0)
