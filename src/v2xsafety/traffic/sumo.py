"""Cell load from a SUMO highway: vehicles in range of the LTE base station over time.

SUMO (Eclipse SUMO, through ``libsumo``) drives a straight one-way highway of
``traffic.lanes`` lanes with Poisson departures of ``traffic.flow_veh_per_h``
vehicles per hour (desired speeds ``speed_limit * N(1, speed_factor_sd)``,
truncated to [0.2, 2]); a point of interest at the base station (``bs_position_m``
along the road, ``bs_offset_m`` beside its edge) counts the vehicles within
``bs_range_m`` at every step. The regular traffic offered to the base station's FIFO
queue (paper Sec. 3.2) is then

.. math::

    \\lambda(t) = \\lambda_{bg} + r\\, n(t)                                  \\qquad (8.1)

with r = ``packet_rate_hz`` per vehicle and :math:`\\lambda_{bg}` =
``background_rate_hz``. By Little's law the mean count is the flow times the time a
vehicle spends in the cell, :math:`E[n] = q \\cdot 2\\sqrt{R^2 - y^2} / \\bar v`
(y the base station's distance from the vehicles' lane, :math:`\\bar v` their mean
speed), which the tests check.

The network and routes are generated here (no ``netconvert`` needed); SUMO runs
headless with ``--seed`` derived from ``sim.seed``, so the trace depends only on the
scenario. libsumo holds one simulation per process: calls are serialised by a lock
and results are cached per (traffic section, seed).
"""

from __future__ import annotations

import contextlib
import functools
import io
import tempfile
import threading
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from v2xsafety.errors import InputError
from v2xsafety.traffic.params import TrafficParams

__all__ = ["CellLoad", "cell_load", "highway_net_xml", "routes_xml", "LANE_WIDTH_M"]

LANE_WIDTH_M = 3.2  # [m] SUMO's default lane width
_LOCK = threading.Lock()


@dataclass(frozen=True)
class CellLoad:
    """Vehicles in the cell and the arrival rate of regular traffic over time.

    Attributes
    ----------
    time_s : ndarray, shape (K,)
        End of each SUMO step [s], warm-up included.
    vehicles_in_range : ndarray of int, shape (K,)
        n(t): vehicles within ``bs_range_m`` of the base station.
    arrival_rate_hz : ndarray, shape (K,)
        lambda(t) of eq. (8.1) [1/s].
    mean_speed_in_range_mps : ndarray, shape (K,)
        Mean speed of the vehicles in the cell (NaN when empty) [m/s].
    pending : int
        Vehicles SUMO could not insert by the end (demand above the road's capacity).
    warmup_steps : int
        Leading steps that belong to the warm-up.
    """

    time_s: np.ndarray
    vehicles_in_range: np.ndarray
    arrival_rate_hz: np.ndarray
    mean_speed_in_range_mps: np.ndarray
    pending: int
    warmup_steps: int

    @property
    def steady(self) -> slice:
        """Index range after the warm-up."""
        return slice(self.warmup_steps, None)

    def to_table(self) -> dict[str, np.ndarray]:
        return {
            "time_s": self.time_s,
            "vehicles_in_range": self.vehicles_in_range,
            "arrival_rate_hz": self.arrival_rate_hz,
            "mean_speed_in_range_mps": self.mean_speed_in_range_mps,
            "warmup": np.arange(self.time_s.size) < self.warmup_steps,
        }


def highway_net_xml(lanes: int, length_m: float, speed_mps: float) -> str:
    """A SUMO network: one straight edge "road" from x = 0 to x = length_m.

    Lane k's centre line is at y = -(lanes - k - 0.5) * LANE_WIDTH_M (lane 0 outermost),
    the layout netconvert writes for a single edge between two dead-end nodes.

    Parameters
    ----------
    lanes : int
        Number of lanes.
    length_m : float
        Edge length [m].
    speed_mps : float
        Lane speed limit [m/s].

    Returns
    -------
    str
        The ``.net.xml`` document.
    """
    w = LANE_WIDTH_M
    lane_xml = "\n".join(
        f'        <lane id="road_{k}" index="{k}" speed="{speed_mps:.2f}" '
        f'length="{length_m:.2f}" shape="0.00,{-(lanes - k - 0.5) * w:.2f} '
        f'{length_m:.2f},{-(lanes - k - 0.5) * w:.2f}"/>'
        for k in range(lanes)
    )
    inc = " ".join(f"road_{k}" for k in range(lanes))
    return f"""<?xml version="1.0" encoding="UTF-8"?>
<net version="1.20" junctionCornerDetail="5" limitTurnSpeed="5.50">
    <location netOffset="0.00,0.00" convBoundary="0.00,0.00,{length_m:.2f},0.00" \
origBoundary="0.00,0.00,{length_m:.2f},0.00" projParameter="!"/>
    <edge id="road" from="W" to="E" priority="-1">
{lane_xml}
    </edge>
    <junction id="E" type="dead_end" x="{length_m:.2f}" y="0.00" incLanes="{inc}" \
intLanes="" shape="{length_m:.2f},{-lanes * w:.2f} {length_m:.2f},0.00"/>
    <junction id="W" type="dead_end" x="0.00" y="0.00" incLanes="" intLanes="" \
shape="0.00,0.00 0.00,{-lanes * w:.2f}"/>
</net>
"""


def routes_xml(tp: TrafficParams) -> str:
    """Route file: Poisson departures (``period="exp(q)"``) on the one edge.

    Parameters
    ----------
    tp : TrafficParams
        Flow [veh/h], speed limit [m/s], speed-factor spread and duration [s].

    Returns
    -------
    str
        The ``.rou.xml`` document (no flow when ``flow_veh_per_h`` is 0).
    """
    rate = tp.flow_veh_per_h / 3600.0
    flow = (
        f'    <flow id="f" type="car" route="r" begin="0" end="{tp.duration_s:.3f}" '
        f'period="exp({rate:.9g})" departLane="random" departSpeed="max"/>\n'
        if rate > 0
        else ""
    )
    return (
        "<routes>\n"
        f'    <vType id="car" maxSpeed="{max(70.0, 2 * tp.speed_limit_mps):.2f}" '
        f'speedFactor="normc(1,{tp.speed_factor_sd:.6g},0.2,2)"/>\n'
        '    <route id="r" edges="road"/>\n'
        f"{flow}"
        "</routes>\n"
    )


def _libsumo():
    try:
        # libsumo prints a two-line note on stdout at import when the installed pyarrow
        # differs from the one SUMO was built against; keep stdout clean for --json (the
        # combination is tested: Parquet I/O works before and after SUMO runs)
        with contextlib.redirect_stdout(io.StringIO()):
            import libsumo
    except ImportError as exc:  # pragma: no cover - depends on the installation
        raise InputError(
            "traffic.source = 'sumo' needs SUMO's Python binding libsumo: "
            "pip install 'v2xsafety[traffic]'"
        ) from exc
    return libsumo


def cell_load(tp: TrafficParams, seed: int = 0) -> CellLoad:
    """Run SUMO for ``tp`` and return the cell load (cached per parameters and seed).

    Parameters
    ----------
    tp : TrafficParams
        The validated ``[traffic]`` section (any ``source``).
    seed : int
        Scenario seed; SUMO gets ``seed mod 2^31``.
    """
    if not isinstance(tp, TrafficParams):
        raise InputError("tp must be a TrafficParams section")
    # the trace does not depend on where it is used: one cache entry whatever `source` is
    return _cell_load_cached(tp.replace(source="sumo"), int(seed) % 2**31)


@functools.lru_cache(maxsize=16)
def _cell_load_cached(tp: TrafficParams, sumo_seed: int) -> CellLoad:
    ls = _libsumo()
    n_steps = tp.n_steps
    counts = np.zeros(n_steps, dtype=np.int64)
    speeds = np.full(n_steps, np.nan)
    # the road occupies y in [-lanes * w, 0]; the station stands beside its right edge
    y_bs = -tp.lanes * LANE_WIDTH_M - tp.bs_offset_m
    with tempfile.TemporaryDirectory(prefix="v2xsafety-sumo-") as d, _LOCK:
        net = Path(d) / "highway.net.xml"
        rou = Path(d) / "highway.rou.xml"
        net.write_text(highway_net_xml(tp.lanes, tp.road_length_m, tp.speed_limit_mps))
        rou.write_text(routes_xml(tp))
        ls.start(
            [
                "sumo", "-n", str(net), "-r", str(rou),
                "--step-length", f"{tp.step_s:.9g}", "--end", f"{n_steps * tp.step_s:.9g}",
                "--seed", str(sumo_seed), "--no-step-log", "--no-warnings",
                "--duration-log.disable",
            ]
        )  # fmt: skip
        try:
            ls.poi.add("bs", tp.bs_position_m, y_bs, (255, 0, 0, 255))
            ls.poi.subscribeContext(
                "bs", ls.constants.CMD_GET_VEHICLE_VARIABLE, tp.bs_range_m,
                [ls.constants.VAR_SPEED],
            )  # fmt: skip
            for k in range(n_steps):
                ls.simulationStep()
                res = ls.poi.getContextSubscriptionResults("bs")
                counts[k] = len(res)
                if res:
                    speeds[k] = float(np.mean([v[ls.constants.VAR_SPEED] for v in res.values()]))
            pending = len(ls.simulation.getPendingVehicles())
        finally:
            ls.close()
    expected = tp.flow_veh_per_h / 3600.0 * tp.duration_s
    if pending > max(2.0, 0.01 * expected):
        warnings.warn(
            f"traffic: {pending} of about {expected:.0f} vehicles could not be inserted by "
            f"the end (traffic.flow_veh_per_h = {tp.flow_veh_per_h!r} exceeds what SUMO "
            f"inserts on {tp.lanes} lanes at step_s = {tp.step_s!r}, about 1800 veh/h per "
            "lane at 1 s): the cell load is understated; add lanes or lower step_s",
            stacklevel=2,
        )
    time_s = (np.arange(n_steps) + 1) * tp.step_s
    lam = tp.background_rate_hz + tp.packet_rate_hz * counts
    return CellLoad(time_s, counts, lam, speeds, pending, tp.warmup_steps)
