"""The calibration study behind the shared setup of the paper's two cases (docs/assumptions.md).

For each initial CG-to-CG gap and lead deceleration on a grid, both cases run under NC,
V2I and SV2I (40 Monte Carlo runs each) and the paper's Sec. 5 findings are checked; the
script prints, per grid point, the findings that fail. Usage:
``.venv/bin/python tools/calibrate_setup.py`` (about 2 minutes on 2 cores).
"""

from __future__ import annotations

import itertools

import numpy as np

from v2xsafety.experiments.paper import case_scenario
from v2xsafety.experiments.platoon import simulate_platoon

GAPS_M = (16, 20, 24, 28, 32, 36, 40)
LEAD_DECELS_MPS2 = (4, 5, 6, 7)
RUNS = 40


def _stats(case: str, scheme: str, gap: float, a_lead: float) -> dict[str, float]:
    sc = case_scenario(
        case, [f"platoon.initial_gaps_m=[{gap}]", f"danger.lead_decel_mps2={a_lead}"]
    )
    m = simulate_platoon(sc, scheme=scheme, n_runs=RUNS, n_trace=0).metrics
    coll = m["collision"][:, 1]
    return {
        "coll": float(coll.mean()),
        "tcol": float(np.nanmean(m["collision_time_s"][:, 1])) if coll.any() else float("nan"),
        "slip": float(np.maximum(m["max_slip_front"][:, 1], m["max_slip_rear"][:, 1]).mean()),
        "decel": float(m["max_decel_mps2"][:, 1].mean()),
    }


def main() -> None:
    for gap, a_lead in itertools.product(GAPS_M, LEAD_DECELS_MPS2):
        o = {
            (c, s): _stats(c, s, gap, a_lead)
            for c in ("case1", "case2")
            for s in ("NC", "V2I", "SV2I")
        }
        findings = {
            "case1 no collision": all(o[("case1", s)]["coll"] == 0 for s in ("NC", "V2I", "SV2I")),
            "case1 NC at the road's capacity": o[("case1", "NC")]["decel"] >= 9.5,
            "case1 slip NC > V2I > SV2I": o[("case1", "NC")]["slip"]
            > o[("case1", "V2I")]["slip"]
            > o[("case1", "SV2I")]["slip"],
            "case2 NC collides": o[("case2", "NC")]["coll"] == 1,
            "case2 V2I, SV2I safe": o[("case2", "V2I")]["coll"] <= 0.05
            and o[("case2", "SV2I")]["coll"] == 0,
            "case2 SV2I slip 5-9 %": 0.05 <= o[("case2", "SV2I")]["slip"] <= 0.09,
        }
        failed = [k for k, v in findings.items() if not v]
        print(
            f"gap {gap:3d} m, lead {a_lead} m/s^2, case2 NC collision at "
            f"{o[('case2', 'NC')]['tcol']:.2f} s: "
            + ("all hold" if not failed else "fail: " + "; ".join(failed))
        )


if __name__ == "__main__":
    main()
