"""The lateral grip a braking tyre keeps: eq. (1.13), the combined-slip weighting G_y,kappa.

References:

* Pacejka, *Tire and Vehicle Dynamics*, 3rd ed. (2012), Sec. 4.3.2: the Magic Formula's
  combined-slip weighting function of the lateral force (MF-Tyre 5.2 / PAC2002).
* Default coefficients: the PAC2002 example tyre of the MSC ADAMS/Tire handbook, as
  published with the CommonRoad vehicle models (Althoff, Koschi, Manzinger, "CommonRoad:
  Vehicle Models", 2020): RBY1 7.1433, RBY2 9.1916, RBY3 -0.027856, RCY1 1.0719,
  REY1 -0.27572, RHY1 5.7448e-6.
* Why cars have ABS: a locked wheel transmits almost no cornering force, so a braking car
  with locked wheels cannot be steered (Bosch Automotive Handbook, "Antilock braking system").
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from tests.helpers import assert_input_error, run_main
from v2xsafety.errors import InputError
from v2xsafety.experiments.metrics import follower_metrics
from v2xsafety.vehicle import TyreParams
from v2xsafety.vehicle.combined_slip import lateral_reduction, lateral_reserve, slip_for_reserve


def test_closed_form_for_unit_shape_and_no_curvature():
    """C = 1, E = 0, no shift: G = cos(atan(B kappa)) = 1 / sqrt(1 + B^2 kappa^2), with
    B = r_By1 cos(atan(r_By2 (alpha - r_By3))) = r_By1 / sqrt(1 + r_By2^2 (alpha - r_By3)^2)."""
    t = TyreParams(r_cy1=1.0, r_ey1=0.0, r_hy1=0.0, r_by1=8.0, r_by2=5.0, r_by3=0.01)
    alpha = math.radians(3.0)
    b = 8.0 / math.sqrt(1.0 + 25.0 * (alpha - 0.01) ** 2)
    k = np.linspace(-1.0, 1.0, 201)
    np.testing.assert_allclose(
        lateral_reduction(k, alpha, t), 1.0 / np.sqrt(1.0 + (b * k) ** 2), rtol=0, atol=1e-13
    )


def test_default_tyre_values():
    """Unity without slip; a locked wheel keeps almost no cornering force (the reason for
    ABS); at the slips of the paper's cases: about 90 % near 7 % slip (SV2I), about half at
    the ABS's 22 % (NC)."""
    assert lateral_reserve(0.0) == 1.0
    assert lateral_reserve(1.0) < 0.05
    assert 0.85 <= lateral_reserve(0.07) <= 0.95
    assert 0.40 <= lateral_reserve(0.22) <= 0.60
    # a larger slip angle weakens the reduction (r_By2 > 0): B falls with alpha
    wide = TyreParams(reserve_slip_angle_deg=6.0)
    assert lateral_reserve(0.22, wide) > lateral_reserve(0.22)


def _valid_tyre(**kw):
    try:
        return TyreParams(**kw)
    except InputError:
        return None


# every combination the validation accepts (a G_0 below 0.9 is an input error)
_tyres = st.builds(
    _valid_tyre,
    r_by1=st.floats(1e-3, 100.0),
    r_by2=st.floats(0.0, 100.0),
    r_by3=st.floats(-0.5, 0.5),
    r_cy1=st.floats(1e-3, 2.0),
    r_ey1=st.floats(-10.0, 1.0),
    r_hy1=st.floats(-0.1, 0.1),
    reserve_slip_angle_deg=st.floats(0.01, 20.0),
).filter(lambda t: t is not None)


@settings(max_examples=200, deadline=None)
@given(tyre=_tyres, s1=st.floats(0.0, 1.0), s2=st.floats(0.0, 1.0))
def test_reserve_falls_with_braking_slip(tyre, s1, s2):
    """Physical invariant: more braking slip never leaves more lateral grip; G in [0, 1]."""
    lo, hi = sorted((s1, s2))
    g_lo, g_hi = float(lateral_reserve(lo, tyre)), float(lateral_reserve(hi, tyre))
    assert 0.0 <= g_hi <= g_lo + 1e-12 <= 1.0 + 1e-12


@settings(max_examples=300, deadline=None)
@given(tyre=_tyres, s=st.floats(0.01, 1.0), a1=st.floats(0.2, 15.0), a2=st.floats(0.2, 15.0))
def test_reserve_grows_with_slip_angle(tyre, s, a1, a2):
    """For alpha above the shift r_By3 the slope B falls with alpha, so at a given slip a
    larger slip angle keeps a larger share of its (larger) pure-slip force. Exact without
    the slip shift r_Hy1 (with it, the normalisation G_0 also moves with B, by ~1e-6 at
    r_Hy1 = 0.01, which hypothesis finds)."""
    lo, hi = sorted((a1, a2))
    tyre = tyre.replace(r_hy1=0.0)
    assume(math.radians(lo) >= tyre.r_by3)
    g_lo = float(lateral_reserve(s, tyre.replace(reserve_slip_angle_deg=lo)))
    g_hi = float(lateral_reserve(s, tyre.replace(reserve_slip_angle_deg=hi)))
    assert g_hi >= g_lo - 1e-12


def test_slip_for_reserve_inverts():
    for r in (0.95, 0.8, 0.5, 0.2):
        s = slip_for_reserve(r)
        assert float(lateral_reserve(s)) == pytest.approx(r, abs=1e-9)
    with pytest.raises(InputError, match="lateral reserve"):
        slip_for_reserve(1.0)
    with pytest.raises(InputError, match=r"allowed \("):
        slip_for_reserve(0.0)


def test_trace_metric_is_the_least_reserve_over_the_stop():
    """follower_metrics evaluates eq. (1.13) at every sample; the engine at the peak slip.
    On a constructed trace with a slip peak at 0.2 both give G(-0.2), and samples below
    1 m/s (a locked wheel at the end) are not counted."""
    t = np.arange(0.0, 3.0, 0.01)
    v = np.maximum(20.0 - 8.0 * t, 0.0)
    x = np.cumsum(v) * 0.01
    slip = -0.2 * np.exp(-(((t - 1.0) / 0.2) ** 2))
    slip[v < 1.0] = -1.0
    m = follower_metrics(
        t, x + 100.0, v, x, v, np.gradient(v, t), length_m=4.7, slip_front=slip, slip_rear=slip / 2
    )
    assert m["lateral_reserve_front"] == pytest.approx(float(lateral_reserve(0.2)), abs=1e-9)
    assert m["lateral_reserve_rear"] == pytest.approx(float(lateral_reserve(0.1)), abs=1e-9)


def test_bad_coefficient_is_a_clear_error():
    p = run_main("run", "scenarios/case1.toml", "--set", "tyre.r_ey1=2")
    assert_input_error(p, "r_ey1", "1")
    # each in range, together a zero-slip weighting G_0 <= 0 (the reserve would flip)
    bad = ["--set", "tyre.r_by1=100", "--set", "tyre.r_hy1=0.1", "--set", "tyre.r_cy1=2"]
    assert_input_error(run_main("brake", *bad), "r_hy1", "G_0 >= 0.9")
