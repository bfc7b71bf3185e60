"""The calibration study behind the shared setup of the paper's two cases (docs/assumptions.md).

For each initial CG-to-CG gap, lead deceleration and time headway on a grid, both cases
run under NC, V2I and SV2I (NC is deterministic: one run; V2I and SV2I: ``--runs`` Monte
Carlo draws of the delay) and the paper's Sec. 5 findings are checked:

* C1 safe: no collision in Case 1 under any scheme;
* C1 NC saturates: the NC follower's measured deceleration reaches 9.5 m/s^2;
* C1 NC > V2I > SV2I: mean peak slip (both axles), strict;
* C2 NC collides;
* C2 cross 3-4 s: under NC the position trajectories (CG to CG) cross between 3 and 4 s
  (the paper: "intersects at about 3.5 s"); with ``--contact`` the bumpers touch between
  3 and 4 s instead (the reading "the trajectories of the bumpers");
* C2 V2I/SV2I safe: collision probability <= 5 % under V2I and 0 under SV2I;
* C2 SV2I slip 5-9 %: mean peak slip under SV2I (the paper: "around 7 %");
* C2 V2I < NC: mean peak slip.

It prints one line per grid point with the findings that fail, then how often each
finding fails. Usage (defaults: the grid recorded in docs/assumptions.md, about
3 minutes on 2 cores)::

    .venv/bin/python tools/calibrate_setup.py [--gaps 16,20,24] [--decels 5,6]
        [--headways 0,0.5] [--tau-p 0.05,0.2] [--contact] [--runs 20] [--csv study.csv]

``--tau-p`` adds the brake pressure build-up time constant (``brakes.tau_p_s``, which the
paper does not give) as a fourth axis of the grid.
"""

from __future__ import annotations

import argparse
import collections
import itertools

import numpy as np

from v2xsafety.experiments.paper import case_scenario
from v2xsafety.experiments.platoon import simulate_platoon
from v2xsafety.io import write_table

GAPS_M = (16, 18, 20, 22, 24, 26, 28, 32, 36, 40, 45, 50)
LEAD_DECELS_MPS2 = (4, 5, 6, 6.5, 7, 7.5, 8, 9)
HEADWAYS_S = (0.0, 0.25, 0.5, 0.75, 1.0)
SCHEMES = ("NC", "V2I", "SV2I")
FINDINGS = (
    "C1 safe",
    "C1 NC saturates",
    "C1 NC > V2I > SV2I",
    "C2 NC collides",
    "C2 cross 3-4 s",
    "C2 V2I/SV2I safe",
    "C2 SV2I slip 5-9 %",
    "C2 V2I < NC",
)


def _stats(case: str, scheme: str, overrides: list[str], runs: int) -> dict[str, float]:
    sc = case_scenario(case, overrides)
    m = simulate_platoon(sc, scheme=scheme, n_runs=1 if scheme == "NC" else runs, n_trace=0)
    m = m.metrics
    slip = np.maximum(m["max_slip_front"][:, 1], m["max_slip_rear"][:, 1])
    return {
        "p_coll": float(m["collision"][:, 1].mean()),
        "t_coll": float(m["collision_time_s"][0, 1]),
        "t_cross": float(m["crossing_time_s"][0, 1]),
        "slip": float(slip.mean()),
        "decel": float(m["max_decel_mps2"][0, 1]),
    }


def findings(o: dict[tuple[str, str], dict[str, float]], contact: bool = False) -> dict[str, bool]:
    """The Sec. 5 findings from per-(case, scheme) statistics.

    With ``contact`` the Case 2 NC timing is read on the bumper contact, not the CG crossing.
    """
    c1 = {s: o[("case1", s)] for s in SCHEMES}
    c2 = {s: o[("case2", s)] for s in SCHEMES}
    values = (
        all(c1[s]["p_coll"] == 0 for s in SCHEMES),
        c1["NC"]["decel"] >= 9.5,
        c1["NC"]["slip"] > c1["V2I"]["slip"] > c1["SV2I"]["slip"],
        c2["NC"]["p_coll"] == 1,
        3.0 <= c2["NC"]["t_coll" if contact else "t_cross"] <= 4.0,
        c2["V2I"]["p_coll"] <= 0.05 and c2["SV2I"]["p_coll"] == 0,
        0.05 <= c2["SV2I"]["slip"] <= 0.09,
        c2["V2I"]["slip"] < c2["NC"]["slip"],
    )
    return dict(zip(FINDINGS, values, strict=True))


def _floats(text: str) -> tuple[float, ...]:
    return tuple(float(x) for x in text.split(","))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--gaps", type=_floats, default=GAPS_M, help="initial CG gaps [m]")
    ap.add_argument("--decels", type=_floats, default=LEAD_DECELS_MPS2, help="lead decel [m/s^2]")
    ap.add_argument("--headways", type=_floats, default=HEADWAYS_S, help="time headways [s]")
    ap.add_argument("--tau-p", type=_floats, default=(0.05,), help="brake lag tau_p [s]")
    ap.add_argument(
        "--contact", action="store_true", help="Case 2 timing on bumper contact, not CG crossing"
    )
    ap.add_argument("--runs", type=int, default=20, help="Monte Carlo runs for V2I and SV2I")
    ap.add_argument("--csv", help="also write every grid point's statistics to this file")
    args = ap.parse_args()
    failures: collections.Counter[str] = collections.Counter()
    rows: dict[str, list] = collections.defaultdict(list)
    n_all = 0
    grid = itertools.product(args.gaps, args.decels, args.headways, args.tau_p)
    for gap, a_lead, h, tau_p in grid:
        ov = [
            f"platoon.initial_gaps_m=[{gap}]",
            f"danger.lead_decel_mps2={a_lead}",
            f"controller.time_headway_s={h}",
            f"brakes.tau_p_s={tau_p}",
        ]
        o = {(c, s): _stats(c, s, ov, args.runs) for c in ("case1", "case2") for s in SCHEMES}
        f = findings(o, contact=args.contact)
        failed = [k for k, v in f.items() if not v]
        failures.update(failed)
        n_all += not failed
        axes = (("gap_m", gap), ("lead_decel_mps2", a_lead), ("headway_s", h), ("tau_p_s", tau_p))
        for key, val in axes:
            rows[key].append(val)
        for (c, s), st in o.items():
            for k, v in st.items():
                rows[f"{c}_{s}_{k}"].append(v)
        for k, v in f.items():
            rows[k].append(v)
        c1 = {s: o[("case1", s)] for s in SCHEMES}
        c2 = {s: o[("case2", s)] for s in SCHEMES}
        print(
            f"gap {gap:4.1f} m, lead {a_lead:3.1f} m/s^2, headway {h:4.2f} s, tau_p {tau_p:4.2f} s"
            " | C1 slip "
            f"NC/V2I/SV2I {c1['NC']['slip']:.3f}/{c1['V2I']['slip']:.4f}/"
            f"{c1['SV2I']['slip']:.4f} | C2 NC contact {c2['NC']['t_coll']:.2f} s, cross "
            f"{c2['NC']['t_cross']:.2f} s, SV2I slip {c2['SV2I']['slip']:.3f} | "
            + ("all hold" if not failed else "fail: " + "; ".join(failed)),
            flush=True,
        )
    total = len(rows["gap_m"])
    print(f"\n{n_all} of {total} grid points satisfy every finding; failures per finding:")
    for k in FINDINGS:
        print(f"  {k:<20} {failures[k]:4d}")
    if args.csv:
        write_table(args.csv, dict(rows))


if __name__ == "__main__":
    main()
