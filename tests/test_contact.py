"""Contact between vehicles, eq. (C.2): momentum, restitution, no overlap, pile-ups."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from v2xsafety.experiments import simulate_platoon
from v2xsafety.experiments.paper import case_scenario
from v2xsafety.vehicle import kernels as vk
from v2xsafety.vehicle.contact import resolve_contacts


def _pair(x0, v0, x1, v1):
    state = np.zeros((2, vk.NS))
    state[:, vk.S_X] = [x0, x1]
    state[:, vk.S_V] = [v0, v1]
    return state


@settings(max_examples=200, deadline=None)
@given(
    m0=st.floats(800.0, 40000.0),
    m1=st.floats(800.0, 40000.0),
    v0=st.floats(0.0, 40.0),
    closing=st.floats(0.01, 30.0),
    overlap=st.floats(1e-6, 0.05),
    e=st.floats(0.0, 1.0),
)
def test_impact_conserves_momentum_and_restitutes(m0, m1, v0, closing, overlap, e):
    """(C.2): m0 dv0 + m1 dv1 = 0 (relative 1e-12), separation speed e u, no overlap left,
    whenever the striking vehicle does not bounce backwards."""
    v1 = v0 + closing
    length = 4.0
    state = _pair(0.0, v0, 0.0, v1)
    state[1, vk.S_X] = -length + overlap  # the follower `overlap` metres into its lead
    mass = np.array([m0, m1])
    p_before = m0 * v0 + m1 * v1
    x_cm = (m0 * state[0, vk.S_X] + m1 * state[1, vk.S_X]) / (m0 + m1)
    n_imp, dv = np.zeros(2), np.zeros(2)
    resolve_contacts(state, 0, 2, np.array([0.0, length]), mass, e, 0.1, n_imp, dv)
    v0n, v1n = state[0, vk.S_V], state[1, vk.S_V]
    if v1 - (1 + e) * m0 / (m0 + m1) * closing >= 0.0:  # no bounce backwards
        assert m0 * v0n + m1 * v1n == pytest.approx(p_before, rel=1e-12)
        assert v0n - v1n == pytest.approx(e * closing, rel=1e-9, abs=1e-12)
    assert state[0, vk.S_X] - state[1, vk.S_X] - length >= -1e-9
    x_cm_new = (m0 * state[0, vk.S_X] + m1 * state[1, vk.S_X]) / (m0 + m1)
    assert x_cm_new == pytest.approx(x_cm, abs=1e-9)
    # counted above the count speed, compared as the kernel sees the closing speed: the
    # difference of the two speeds (v0 = 1, closing = 0.1 gives 0.10000000000000009)
    assert n_imp.tolist() == ([1.0, 1.0] if v1 - v0 > 0.1 else [0.0, 0.0])


def _pileup(n=10, contact=True):
    speeds = ", ".join(["80"] * n)
    gaps = ", ".join(["9.0"] * (n - 1))
    ov = [f"platoon.initial_speeds_kph=[{speeds}]", f"platoon.initial_gaps_m=[{gaps}]",
          "danger.lead_decel_mps2=9", "sim.trace_every=1", "sim.horizon_s=10",
          f"contact.enabled={'true' if contact else 'false'}"]  # fmt: skip
    return simulate_platoon(case_scenario("case2", ov), scheme="NC")


def test_ten_vehicle_pileup_never_overlaps():
    """NC, 9 m CG-to-CG gaps at 80 km/h, lead braking at 9 m/s^2: a chain collision. With
    contact no pair overlaps by more than 1e-6 m at any integration step; without, they
    pass through each other by metres."""
    res = _pileup()
    length = res.scenario.vehicle.length_m
    x = np.stack([res.vehicle_trace(i)["position_m"] for i in range(10)])
    gaps = x[:-1] - x[1:] - length
    assert np.nanmin(gaps) >= -1e-6  # the stated tolerance: 1 micrometre
    assert res.metrics["collision"][0, 1:].sum() >= 3  # a real pile-up
    assert res.metrics["impacts"][0].sum() >= 6
    hit = res.metrics["impacts"][0] > 0
    assert np.all(res.metrics["max_impact_delta_v_mps"][0, hit] > 0)
    through = _pileup(contact=False)
    assert np.nanmin(through.metrics["min_gap_m"][0, 1:]) < -1.0


def test_total_momentum_is_conserved_through_an_impact_step():
    """Across the step of the first impact, the string's momentum changes only by the
    external (tyre, drag) forces of that step: the impulse itself adds nothing."""
    res = _pileup(n=3)
    sc = res.scenario
    m = sc.vehicle.mass_kg
    v = np.stack([res.vehicle_trace(i)["speed_mps"] for i in range(3)])
    a = np.stack([res.vehicle_trace(i)["accel_mps2"] for i in range(3)])
    k = int(np.searchsorted(res.time_s, np.nanmin(res.metrics["collision_time_s"][0, 1:])))
    dt = sc.sim.dt_s
    dp = m * (v[:, k].sum() - v[:, k - 1].sum())
    # the tyre/drag part of the step: the measured accelerations (before the impulse)
    external = m * a[:, k].sum() * dt
    assert dp == pytest.approx(external, abs=m * 1e-6)
