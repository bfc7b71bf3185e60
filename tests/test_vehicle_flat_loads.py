"""The axle loads of a block without the pitch mode (issue 20, item 1: the block step).

``vehicle.block.prepare_lanes`` marks a block whose lanes all use the quasi-static load
transfer (1.3) (``W_PITCHED`` 0), and the block step then takes ``_lanes_loads_flat``, the
loads loop without the pitch mode's arithmetic (1.3b) (its division per lane), whose
results such a block never keeps.  A lane must not see which loop stepped it: here every
quasi-static lane of a mixed block (pitch and quasi-static lanes, the full loop) and the
same lane in a quasi-static block (the flat loop) stay bit for bit equal over a whole
stop, through the ABS cycling, in both the full and the lite block step.
"""

from __future__ import annotations

import numpy as np
import pytest

from v2xsafety.vehicle import VehicleParams, pack_vehicle_params
from v2xsafety.vehicle import block as B
from v2xsafety.vehicle import kernels as k

BS = k.BS


def _block(vp, krow, v0):
    pl = np.zeros(k.NPL * BS)
    B.lane_params(pl, vp, krow)
    st = np.zeros(k.NS * BS)
    B.init_lanes(st, v0, pl)
    return st, pl


@pytest.mark.parametrize("lite", [False, True])
def test_a_quasi_static_lane_is_the_same_in_a_flat_and_in_a_pitched_block(lite):
    quasi = pack_vehicle_params(vehicle=VehicleParams(load_transfer="quasi_static"))
    pitch = pack_vehicle_params(vehicle=VehicleParams(load_transfer="pitch"))
    assert quasi[k.P_PITCH_ON] == 0.0 and pitch[k.P_PITCH_ON] == 1.0
    vp = np.ascontiguousarray(np.stack([quasi, pitch]))
    rng = np.random.default_rng(3)
    v0 = rng.uniform(5.0, 40.0, BS)
    a_req = np.where(rng.random(BS) < 0.7, -np.inf, -6.0)
    live = np.ones(BS, np.bool_)
    mixed = np.zeros(BS, np.int64)
    mixed[1::2] = 1  # odd lanes in the pitch mode
    flat = np.zeros(BS, np.int64)
    blocks = []
    for krow in (mixed, flat):
        st, pl = _block(vp, krow, v0)
        ws = np.full(k.NW * BS, np.nan)  # any contents: prepared, then written before read
        nmax = B.prepare_lanes(pl, ws, 0.001, live, np.int64(BS), False)
        blocks.append((st, pl, krow, ws, nmax))
    assert blocks[0][3][B.W_PITCHED * BS] == 1.0  # the mixed block takes the full loop
    assert blocks[1][3][B.W_PITCHED * BS] == 0.0  # the quasi-static one the flat loop
    step = B.step_prepared_lite if lite else B.step_prepared
    q = np.arange(0, BS, 2)  # the quasi-static lanes of the mixed block
    moved = 0.0
    for _ in range(4000):
        for st, pl, krow, ws, nmax in blocks:
            step(st, pl, vp, krow, a_req, live, ws, np.int64(BS), nmax, False, False)
        a, b = (blk[0].reshape(k.NS, BS)[:, q] for blk in blocks)
        np.testing.assert_array_equal(a.view(np.int64), b.view(np.int64))
        moved = max(moved, float(np.abs(blocks[0][0].reshape(k.NS, BS)[k.S_PITCH]).max()))
    st_flat = blocks[1][0].reshape(k.NS, BS)
    assert st_flat[k.S_V].max() < v0.max() - 20.0  # braked through most of the stop
    assert (st_flat[[k.S_ABS_F, k.S_ABS_R]] > 0).any() or st_flat[k.S_V].min() == 0.0
    assert moved > 0.0  # the pitched lanes of the mixed block did pitch
    assert not st_flat[[k.S_PITCH, k.S_PITCH_RATE]].any()  # no pitch where none is modelled
