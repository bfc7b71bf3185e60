"""Regenerate the figures README.md quotes (issue 23, item 7: the documentation tells one
story): the paper reproduction, ``stability``, ``brake``, ``budget``, ``run`` and the
rare-event estimator, ``latency``, ``tune`` and the Python API lines.

Every figure is computed here from the package, as the README's commands give it, and
rendered as the exact README text that quotes it (a *snippet*).  Usage::

    python tools/readme_numbers.py                 # print the figures and their snippets
    python tools/readme_numbers.py --check         # exit 1 naming snippets README.md lacks
    python tools/readme_numbers.py --write FILE    # store the figures as JSON (the test's
                                                   # cache, tests/data/readme_numbers.json)

``tests/test_readme_numbers.py`` checks that README.md contains every snippet of the
stored figures (fast) and, marked ``slow``, that the stored figures are what this script
computes now.  After a change that moves a figure: run ``--write`` and fix README.md
until ``--check`` passes.

Each section of :data:`SECTIONS` lists its snippets.  ``bounds`` is covered by its
absence: README.md quotes no ``bounds`` figure (:data:`BOUNDS_QUOTED` is empty).  The
Performance section's timings depend on the machine: :func:`performance_rows` checks
that each row names the script under ``benchmarks/`` that measured it and a date, not
its value.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import re
import sys
import warnings
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
CACHE = ROOT / "tests" / "data" / "readme_numbers.json"
#: README figures from ``bounds``: none at present (the section quotes the command only)
BOUNDS_QUOTED: tuple[str, ...] = ()


def _cli(*argv: str) -> dict:
    """``v2xsafety ARGV --json`` run in this process (no start-up per call): its JSON."""
    from v2xsafety.cli import main as cli_main

    buf = io.StringIO()
    with contextlib.redirect_stdout(buf), warnings.catch_warnings():
        warnings.simplefilter("ignore")
        rc = cli_main([*argv, "--json"])
    if rc != 0:
        raise RuntimeError(f"v2xsafety {' '.join(argv)} exited {rc}")
    return json.loads(buf.getvalue())


def _brake(*sets: str) -> dict:
    argv = ["brake"]
    for s in sets:
        argv += ["--set", s]
    return _cli(*argv, "--vehicle", "1")


def compute() -> dict[str, float]:
    """Every figure, by name (SI or a fraction; the snippets format them)."""
    from v2xsafety.control.consensus import Gains
    from v2xsafety.control.params import ConsensusParams
    from v2xsafety.control.string_stability import stability_report, string_stability
    from v2xsafety.experiments import case_scenario, simulate_platoon
    from v2xsafety.experiments.paper import reproduce

    f: dict[str, float] = {}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        rep = reproduce(None, seed=0, n_mc=200, figures=False)
    for (case, scheme), res in rep.results.items():
        m = {k: v[:, 1] for k, v in res.metrics.items()}  # the first follower
        key = f"{case}_{scheme.lower()}"
        f[f"{key}_min_gap_m"] = float(m["min_gap_m"][0])
        f[f"{key}_max_decel_mps2"] = float(m["max_decel_mps2"][0])
        f[f"{key}_slip_front"] = float(m["max_slip_front"][0])
        f[f"{key}_slip_rear"] = float(m["max_slip_rear"][0])
        f[f"{key}_slip"] = max(f[f"{key}_slip_front"], f[f"{key}_slip_rear"])
        f[f"{key}_abs_active_s"] = float(m["abs_active_s"][0])
        f[f"{key}_collision_time_s"] = float(m["collision_time_s"][0])
        f[f"{key}_impact_speed_mps"] = float(m["impact_speed_mps"][0])
        f[f"{key}_slip_mean"] = float(np.mean(np.maximum(m["max_slip_front"], m["max_slip_rear"])))
        f[f"{key}_collisions"] = float(np.count_nonzero(m["collision"] > 0))
        f[f"{key}_runs"] = float(m["collision"].size)
        weaker = np.minimum(m["lateral_reserve_front"], m["lateral_reserve_rear"])
        f[f"{key}_reserve"] = float(weaker[0])
        f[f"{key}_reserve_mean"] = float(np.mean(weaker))
    pitch = simulate_platoon(
        case_scenario("case2", ["vehicle.load_transfer=pitch"]), scheme="SV2I", n_trace=0
    )
    f["case2_sv2i_pitch_slip_rear"] = float(pitch.metrics["max_slip_rear"][0, 1])
    # stability: the README's Python line (continuous loop) and the CLI on case2
    f["stability_api_max_ratio"] = float(
        string_stability(Gains.from_params(ConsensusParams()), 5, theta=1.0).max_ratio
    )
    d = stability_report(case_scenario("case2"), 5)
    for key in ("base", "addon"):
        f[f"stability_{key}_continuous_max_ratio"] = float(d[key]["string_continuous"]["max_ratio"])
        f[f"stability_{key}_held_max_ratio"] = float(d[key]["string"]["max_ratio"])
        f[f"stability_{key}_held_frequency"] = float(d[key]["string"]["max_ratio_frequency_rad_s"])
    d20 = stability_report(case_scenario("case2", ["controller.time_headway_s=0.5"]), 20)
    f["stability_n20_h05_continuous_max_ratio"] = float(
        d20["addon"]["string_continuous"]["max_ratio"]
    )
    f["stability_n20_h05_held_max_accel_ratio"] = float(d20["addon"]["string"]["max_accel_ratio"])
    f["stability_n20_h05_continuous_max_accel_ratio"] = float(
        d20["addon"]["string_continuous"]["max_accel_ratio"]
    )
    cacc = stability_report(case_scenario("case2", ["controller.law=cacc"]), 5)
    f["stability_cacc_held_max_accel_ratio"] = float(cacc["base"]["string"]["max_accel_ratio"])
    # brake: the van preset (vehicle 1 of a car-van platoon), pitch mode and quasi-static
    van = 'vehicle.preset=["car","van"]'
    f["brake_van_pitch_m"] = float(_brake(van)["stopping_distance_m"])
    f["brake_van_quasi_static_m"] = float(
        _brake(van, "vehicle.load_transfer=quasi_static")["stopping_distance_m"]
    )
    f.update(_physics())
    f.update(_start_at_rest())
    f.update(_budget())
    f.update(_statistics())
    f.update(_networks())
    f.update(_maneuverability())
    f.update(_vehicles())
    f.update(_resources())
    f.update(_ncap())
    return f


def _physics() -> dict[str, float]:
    """Braking physics beyond the paper: EBD under the pitch mode, Case 2 SV2I, run 0."""
    from v2xsafety.experiments import case_scenario, simulate_platoon

    sc = case_scenario("case2", ["vehicle.load_transfer=pitch", "brakes.distribution=ebd"])
    ebd = simulate_platoon(sc, scheme="SV2I", n_trace=0)
    from v2xsafety.scenario import load_scenario

    default = load_scenario(None)
    return {
        "ebd_case2_sv2i_pitch_slip_rear": float(ebd.metrics["max_slip_rear"][0, 1]),
        "ebd_margin": float(sc.brakes.ebd_margin),
        "max_wheel_speed_mps": float(default.vehicle.max_wheel_speed_mps),
        "contact_restitution": float(default.section_params("contact").restitution),
    }


def _start_at_rest() -> dict[str, float]:
    """The trap of a start far from the law's rest point (tests/test_equilibrium_start.py):
    the issue's six-vehicle platoon at 20 m bumper gaps under the consensus law."""
    from v2xsafety.experiments import simulate_platoon
    from v2xsafety.experiments.platoon import initial_requests
    from v2xsafety.scenario import load_scenario

    base = ['vehicle.preset=["car","car","car","van","car","car"]',
            "platoon.initial_speeds_kph=[80,80,80,80,80,80]", "sim.horizon_s=15"]  # fmt: skip
    trap = load_scenario(ROOT / "scenarios" / "case2.toml", [
        *base, "platoon.initial_gaps_m=20", "platoon.initial_gap_reference=bumper"])
    f = {"trap_max_request_mps2": float(initial_requests(trap).max()),
         "trap_followers": float(len(trap.platoon.initial_speeds_kph) - 1),
         "trap_cg_slot_m": float(trap.controller.standstill_spacing_m)}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for s in ("NC", "V2I", "SV2I"):
            coll = simulate_platoon(trap, scheme=s, n_trace=0).metrics["collision"][0, 1:]
            f[f"trap_{s.lower()}_collided"] = float(np.count_nonzero(coll > 0))
    return f


def _budget() -> dict[str, float]:
    """The latency budget: the README's two ``budget`` commands on Case 2."""
    case2 = str(ROOT / "scenarios" / "case2.toml")
    f: dict[str, float] = {}
    lossy = _cli("budget", case2, "--scheme", "V2I", "--set", "comm.loss_model=bernoulli",
                 "--set", "comm.loss_prob=0.05", "--set", "comm.penetration=0.9")  # fmt: skip
    r = lossy["schemes"]["V2I"]
    f["budget_lossy_critical_s"] = float(lossy["followers"][0]["critical_delay_s"])
    for k in ("p_fail", "p_fail_delay", "p_fail_lost", "p_fail_uninformed"):
        f[f"budget_lossy_v2i_{k}"] = float(r[k][0])
    slip = _cli("budget", case2, "--max-slip", "0.1")
    row = slip["followers"][0]
    f["budget_critical_s"] = float(row["critical_delay_s"])
    f["budget_critical_step"] = float(row["critical_step"])
    f["budget_monotone"] = float(bool(row["monotone"]))
    f["budget_slip_critical_s"] = float(row["critical_delay_slip_s"])
    f["budget_slip_critical_step"] = float(row["critical_step_slip"])
    f["budget_slip_monotone"] = float(bool(row["monotone_slip"]))
    f["budget_limit"] = float(slip["max_slip_limit"])
    for s, r in slip["schemes"].items():
        f[f"budget_{s.lower()}_p_exceed"] = float(r["p_exceed"][0])
        f[f"budget_{s.lower()}_p_exceed_slip"] = float(r["p_exceed_slip"][0])
        f[f"budget_{s.lower()}_closed_form"] = float(r["method"] == "closed form")
    f["budget_schemes"] = float(len(slip["schemes"]))
    f["budget_scheme_order"] = float(list(slip["schemes"]) == ["NC", "V2I", "SV2I"])
    f["budget_runs"] = float(slip["runs"])
    from v2xsafety.analysis.budget import DEFAULT_GRID

    f["budget_grid"] = float(DEFAULT_GRID)
    from v2xsafety.scenario import load_scenario

    sc = load_scenario(case2)
    f["budget_nc_reaction_s"] = float(sc.comm.reaction_time_s)
    # SV2I's delay end to end at most: the radio legs and the slice's upper latency
    f["budget_sv2i_max_delay_s"] = float(
        sc.comm.tau_ul_s + sc.comm.slice_latency_max_s + sc.comm.tau_dl_s
    )
    return f


def _statistics() -> dict[str, float]:
    """Statistics: the README's ``run`` at 95 /s, the rare V2I collision at 80 /s (plain
    and importance sampling, 20,000 runs), both at 95 /s, and the Python block's 1000 runs."""
    from v2xsafety.experiments import case_scenario, simulate_platoon
    from v2xsafety.experiments.rare import estimate_collision_probability
    from v2xsafety.experiments.summary import clopper_pearson, summarize_metrics

    f: dict[str, float] = {}
    out = _cli("run", str(ROOT / "scenarios" / "case2.toml"), "--scheme", "V2I", "--set",
               "comm.arrival_rate_hz=95", "--runs", "1000", "--summary-only")  # fmt: skip
    v = out["summary"]["vehicles"][0]
    f["stats_run95_runs"] = float(v["n_runs"])
    f["stats_run95_collisions"] = float(v["n_collisions"])
    f["stats_run95_p"] = float(v["p_collision"])
    f["stats_run95_p_lo"], f["stats_run95_p_hi"] = map(float, v["p_collision_ci95"])
    f["stats_run95_impact_mps"] = float(v["impact_speed_mps"]["mean"])
    f["stats_run95_gap_m"] = float(v["min_gap_m"]["mean"])
    f["stats_run95_gap_lo"], f["stats_run95_gap_hi"] = map(float, v["min_gap_m"]["ci95"])
    n = 20_000
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        sc80 = case_scenario("case2")
        plain = simulate_platoon(sc80, scheme="V2I", n_runs=n, n_trace=0)
        k = int(np.count_nonzero(plain.metrics["collision"][:, 1] > 0))
        f["stats_rare_runs"] = float(n)
        f["stats_rare_lambda_hz"] = float(sc80.comm.arrival_rate_hz)
        f["stats_rare_plain_collisions"] = float(k)
        f["stats_rare_plain_hi"] = float(clopper_pearson(k, n)[1])
        est = estimate_collision_probability(sc80, "V2I", n, "importance", n_trace=0)
        f["stats_rare_is_p"] = float(est.p_collision[0])
        f["stats_rare_is_lo"], f["stats_rare_is_hi"] = map(float, est.p_collision_ci95[0])
        f["stats_rare_is_ess"] = float(est.ess)
        sc95 = case_scenario("case2", ["comm.arrival_rate_hz=95"])
        est = estimate_collision_probability(sc95, "V2I", n, "importance", n_trace=0)
        f["stats_95_is_p"] = float(est.p_collision[0])
        f["stats_95_is_lo"], f["stats_95_is_hi"] = map(float, est.p_collision_ci95[0])
        plain = simulate_platoon(sc95, scheme="V2I", n_runs=n, n_trace=0)
        s = summarize_metrics(plain.metrics, 1)
        f["stats_95_mc_p"] = float(s.p_collision)
        f["stats_95_mc_lo"], f["stats_95_mc_hi"] = map(float, s.p_collision_ci95)
        res = simulate_platoon(sc80, scheme="V2I", n_runs=1000, n_trace=0)
        s = summarize_metrics(res.metrics, 1)
        f["stats_api_runs"] = float(res.metrics["collision"].shape[0])
        f["stats_api_collisions"] = float(s.n_collisions)
        f["stats_api_p"] = float(s.p_collision)
        f["stats_api_lo"], f["stats_api_hi"] = map(float, s.p_collision_ci95)
    return f


def _networks() -> dict[str, float]:
    """Networks as measured: the SV2I delay's parts at a 20 ms slice; the trace file."""
    out = _cli("latency", "--scheme", "SV2I", "--set", "comm.slice_latency_min_s=0.02",
               "--set", "comm.slice_latency_max_s=0.02")  # fmt: skip
    c = out["components"]
    f = {"net_sv2i_mean_s": float(out["mean_s"])}
    for k in ("tau_ul_s", "tau_f_s", "tau_dl_s"):
        v = c[k]
        f[f"net_{k}"] = float(v["mean"] if isinstance(v, dict) else v)
    trace = _cli("latency", str(ROOT / "scenarios" / "platoon5_5g_trace.toml"), "--scheme",
                 "TRACE")  # fmt: skip
    f["net_trace_values"] = float(trace["trace"]["values"])
    return f


def _maneuverability() -> dict[str, float]:
    """Maneuverability: ``tune --min-lateral-reserve 0.8`` on Case 2 (SV2I, the default
    scheme) and the README's ``lateral_reserve`` / ``slip_for_reserve`` lines."""
    from v2xsafety.vehicle.combined_slip import lateral_reserve, slip_for_reserve

    t = _cli("tune", str(ROOT / "scenarios" / "case2.toml"), "--min-lateral-reserve", "0.8")
    lr = lateral_reserve(np.array([0.07, 0.22]))
    return {
        "tune_reserve_delta_cp": float(t["delta_cp"]),
        "tune_reserve_delta_cv": float(t["delta_cv"]),
        "tune_reserve_feasible": float(bool(t["feasible"])),
        "api_reserve_007": float(lr[0]),
        "api_reserve_022": float(lr[1]),
        "api_slip_for_reserve_08": float(slip_for_reserve(0.8)),
    }


def _resources() -> dict[str, float]:
    """Resources (Performance section): ``v2xsafety.cost``'s estimates and limits."""
    from v2xsafety import cost

    return {
        "cost_run_1e6x8_b": float(cost.run_memory(10**6, 8).total),
        "cost_run_1e6x8_rows_b": float(cost.run_memory(10**6, 8, rows=True).total),
        "cost_kept_b": float(cost.RUN_KEPT_BYTES_PER_VEHICLE),
        "cost_kept_rows_b": float(cost.RUN_KEPT_BYTES_PER_VEHICLE
                                  + cost.RUN_JSON_BYTES_PER_VEHICLE),  # fmt: skip
        "cost_trace_b": float(cost.TRACE_BYTES_PER_SAMPLE),
        "cost_sweep_b": float(cost.SWEEP_BYTES_PER_JOB),
        "cost_max_sweep_jobs": float(cost.MAX_SWEEP_JOBS),
        "cost_max_vehicles": float(cost.MAX_VEHICLES),
        "cost_max_stability_vehicles": float(cost.MAX_STABILITY_VEHICLES),
        "cost_time_limit_s": float(cost.DEFAULT_TIME_LIMIT_S),
        "cost_safety": float(cost.SAFETY),
    }


def _vehicles() -> dict[str, float]:
    """Vehicles as parts: the presets' masses (the van's stops are in :func:`compute`); the
    acceleration ceiling and the lateral reserve's slip angle of the default scenario."""
    from v2xsafety.scenario import load_scenario
    from v2xsafety.vehicle.params import VehicleParams

    default = load_scenario(None)
    return {
        "max_accel_mps2": float(default.controller.max_accel_mps2),
        "reserve_slip_angle_deg": float(default.tyre.reserve_slip_angle_deg),
        "car_mass_kg": float(VehicleParams.from_preset("car").mass_kg),
        "van_mass_kg": float(VehicleParams.from_preset("van").mass_kg),
    }


#: colour bands as stored (index into this tuple), the README's letter is the first
COLOURS = ("green", "yellow", "orange", "brown", "red")
#: the wet-road table's rows: (test, VUT km/h, target km/h or None, README label)
NCAP_TABLE = (
    ("CCRs", 40, None, "CCRs 40 km/h"),
    ("CCRs", 60, None, "CCRs 60 km/h (FCW)"),
    ("CCRm", 70, 20, "CCRm 70/20 km/h"),
    ("CCRm", 130, 70, "CCRm 130/70 km/h"),
    ("CCRb", 50, None, "CCRb 50 km/h, 1 s, 4 m/s²"),
    ("CCRb", 130, None, "CCRb 130 km/h, 1 s, 4 m/s²"),
)
NCAP_SYSTEMS = ("NC", "AEB", "AEB+V2I", "AEB+SV2I")
#: the default [aeb]'s on-board FCW threshold [s] (aeb.fcw_ttc_s)
NCAP_FCW_TTC_S = 2.6
#: the README's later, weaker AEB on a wet road
NCAP_WEAK = ("tyre.surface=wet", "aeb.partial_ttc_s=1.0", "aeb.full_ttc_s=0.6",
             "aeb.fcw_ttc_s=1.8")  # fmt: skip


def _ncap_rows(protocol: str, systems: str, *sets: str) -> dict:
    argv = ["ncap", "--protocol", protocol, "--systems", systems]
    for s in sets:
        argv += ["--set", s]
    return _cli(*argv)


def _ncap_cell(rows: list[dict], test: str, vut: float, tgt: float | None, system: str) -> dict:
    hit = [r for r in rows if r["test"] == test and r["vut_speed_kph"] == vut
           and r["system"] == system and (tgt is None or r["target_speed_kph"] == tgt)
           and (test != "CCRb" or r["target_decel_mps2"] == 4.0)]  # fmt: skip
    if len(hit) != 1:
        raise RuntimeError(f"{len(hit)} rows for {test} {vut} {tgt} {system}")
    return hit[0]


def _ncap() -> dict[str, float]:
    """Standard AEB tests: the default ``[aeb]`` on a dry road (2023 and 2026, AEB alone and
    warned at the on-board FCW threshold) and the README's wet-road table (2026, weak AEB)."""
    f: dict[str, float] = {}
    wet = _ncap_rows("euroncap2026", ",".join(NCAP_SYSTEMS), *NCAP_WEAK)
    for test, vut, tgt, _ in NCAP_TABLE:
        for system in NCAP_SYSTEMS:
            r = _ncap_cell(wet["rows"], test, vut, tgt, system)
            key = f"ncap_wet_{test}_{vut}_{system}"
            f[f"{key}_avoided"] = float(r["avoided"])
            f[f"{key}_p_avoid"] = float(r["p_avoid"])
            f[f"{key}_impact_kph"] = float(r["graded_impact_kph"])
            f[f"{key}_colour"] = float(COLOURS.index(r["colour"]) if r.get("colour") else -1)
    for t in wet["totals"]:
        if t["test"] == "all":
            f[f"ncap_wet_score_{t['system']}"] = float(t["points"])
            f["ncap_wet_max_points"] = float(t["max_points"])
    f["ncap_wet_fcw_ttc_s"] = 1.8
    for proto in ("euroncap2023", "euroncap2026"):
        dry = _ncap_rows(proto, "AEB,AEB+V2I,AEB+SV2I")
        rows = dry["rows"]
        tag = proto[-4:]
        warned = [r for r in rows if r["system"] != "AEB" and not r["avoided"]]
        f[f"ncap_dry{tag}_warned_hits"] = float(len(warned))
        for t in dry["totals"]:
            if t["test"] == "all" and t["system"] == "AEB":
                f[f"ncap_dry{tag}_aeb_points"] = float(t["points"])
                f[f"ncap_dry{tag}_max_points"] = float(t["max_points"])
        aeb = [r for r in rows if r["system"] == "AEB"]
        ccrs = [r for r in aeb if r["test"] == "CCRs" and not r["avoided"]]
        f[f"ncap_dry{tag}_ccrs_hits"] = float(len(ccrs))
        f[f"ncap_dry{tag}_ccrs_hits_fcw"] = float(all(r["function"] == "FCW" for r in ccrs))
        for r in ccrs:
            f[f"ncap_dry{tag}_ccrs{r['vut_speed_kph']:g}_impact_kph"] = float(
                r["graded_impact_kph"]
            )
        if tag == "2023":
            hit = [r for r in aeb if r["test"] == "CCRb" and not r["avoided"]]
            f["ncap_dry2023_ccrb_hits"] = float(len(hit))
            if len(hit) == 1:
                f["ncap_dry2023_ccrb_headway_m"] = float(hit[0]["headway_m"])
                f["ncap_dry2023_ccrb_decel_mps2"] = float(hit[0]["target_decel_mps2"])
                f["ncap_dry2023_ccrb_impact_kph"] = float(hit[0]["graded_impact_kph"])
                f["ncap_dry2023_ccrb_avoided_phases"] = float(
                    round(hit[0]["p_avoid"] * hit[0]["phases"]))
                f["ncap_dry2023_ccrb_phases"] = float(hit[0]["phases"])
        else:
            hit = [r for r in aeb if r["test"] == "CCRb" and not r["avoided"]]
            f["ncap_dry2026_ccrb_hits"] = float(len(hit))
            f["ncap_dry2026_ccrb_vut_min"] = float(min(r["vut_speed_kph"] for r in hit))
            f["ncap_dry2026_ccrb_vut_max"] = float(max(r["vut_speed_kph"] for r in hit))
            f["ncap_dry2026_ccrb_impact_min"] = float(min(r["graded_impact_kph"] for r in hit))
            f["ncap_dry2026_ccrb_impact_max"] = float(max(r["graded_impact_kph"] for r in hit))
        other = [r for r in aeb if not r["avoided"] and r["test"] not in ("CCRs", "CCRb")]
        f[f"ncap_dry{tag}_other_hits"] = float(len(other))
        # the AEB without V2X, partial braking from its own FCW threshold (the sweep's
        # AEB@FCW baseline): what the warning at that threshold is to beat
        own = _ncap_rows(proto, "AEB", f"aeb.partial_ttc_s={NCAP_FCW_TTC_S!r}")["rows"]
        for grp, tests in (("ccr", ("CCRs", "CCRm")), ("ccrb", ("CCRb",))):
            mine = [r for r in own if r["test"] in tests]
            hit = [r for r in mine if not r["avoided"]]
            f[f"ncap_dry{tag}_own_fcw_{grp}_hits"] = float(len(hit))
            f[f"ncap_dry{tag}_own_fcw_{grp}_cells"] = float(len(mine))
            if hit:
                f[f"ncap_dry{tag}_own_fcw_{grp}_vut_min"] = min(r["vut_speed_kph"] for r in hit)
                f[f"ncap_dry{tag}_own_fcw_{grp}_vut_max"] = max(r["vut_speed_kph"] for r in hit)
                f[f"ncap_dry{tag}_own_fcw_{grp}_impact_min"] = min(
                    r["graded_impact_kph"] for r in hit)
                f[f"ncap_dry{tag}_own_fcw_{grp}_impact_max"] = max(
                    r["graded_impact_kph"] for r in hit)  # fmt: skip
    return f


def _pct(x: float, nd: int = 1) -> str:
    return f"{100.0 * x:.{nd}f} %"


def snippets(f: dict[str, float]) -> dict[str, str]:
    """The README text quoting each figure, by a short label."""
    c2_v2i_ok = int(f["case2_v2i_runs"] - f["case2_v2i_collisions"])
    c2_sv2i_ok = int(f["case2_sv2i_runs"] - f["case2_sv2i_collisions"])
    runs = int(f["case2_v2i_runs"])
    both = (
        f"no collision in {c2_v2i_ok} of {runs} draws each"
        if c2_v2i_ok == c2_sv2i_ok
        else f"no collision in {c2_v2i_ok} (V2I) and {c2_sv2i_ok} (SV2I) of {runs} draws"
    )
    return {
        "case1 NC min gap": f"min. gap {f['case1_nc_min_gap_m']:.1f} m under NC",
        "case1 NC decel and slips": (
            f"{f['case1_nc_max_decel_mps2']:.2f} m/s², ABS active, peak slip "
            f"{_pct(f['case1_nc_slip_front'])} front / {_pct(f['case1_nc_slip_rear'])} rear"
        ),
        "case1 slips by scheme": (
            f"NC {_pct(f['case1_nc_slip'])} > V2I [{_pct(f['case1_v2i_slip_mean'])}] ≈ SV2I "
            f"[{_pct(f['case1_sv2i_slip_mean'])}]"
        ),
        "case2 NC contact": (
            f"bumpers touch at {f['case2_nc_collision_time_s']:.2f} s at "
            f"{f['case2_nc_impact_speed_mps']:.1f} m/s closing speed"
        ),
        "case2 collisions": both,
        "case2 slips by scheme": (
            f"SV2I {_pct(f['case2_sv2i_slip'])}; V2I [{_pct(f['case2_v2i_slip_mean'])}] < NC "
            f"{_pct(f['case2_nc_slip'])}"
        ),
        "lateral reserve case1": (
            f"| Case 1 | {_pct(f['case1_nc_reserve'], 0)} | "
            f"[{_pct(f['case1_v2i_reserve_mean'], 0)}] | "
            f"[{_pct(f['case1_sv2i_reserve_mean'], 0)}] |"
        ),
        "lateral reserve case2": (
            f"| Case 2 | {_pct(f['case2_nc_reserve'], 0)} | "
            f"[{_pct(f['case2_v2i_reserve_mean'], 0)}] | "
            f"[{_pct(f['case2_sv2i_reserve_mean'], 0)}] |"
        ),
        "pitch rear slip": (
            f"Case 2's SV2I rear slip peaks at {_pct(f['case2_sv2i_pitch_slip_rear'])} instead of "
            f"{_pct(f['case2_sv2i_slip_rear'])}"
        ),
        "stability API": f".max_ratio  # {f['stability_api_max_ratio']:.3f}",
        "stability API held": (
            f'theta=1.0)["max_ratio"]  # {f["stability_addon_held_max_ratio"]:.3f}'
        ),
        "stability case2 continuous": (
            f"continuous loop: max |G_i/G_i-1| = {f['stability_base_continuous_max_ratio']:.4f} "
            f"(θ = 0) and {f['stability_addon_continuous_max_ratio']:.4f} (θ = 1)"
        ),
        "stability case2 held": (
            f"held loop: {f['stability_base_held_max_ratio']:.4f} at "
            f"{f['stability_base_held_frequency']:.2f} rad/s and "
            f"{f['stability_addon_held_max_ratio']:.4f} at "
            f"{f['stability_addon_held_frequency']:.2f} rad/s"
        ),
        "stability n20": (
            f"max |A_i/A_i-1| = {f['stability_n20_h05_held_max_accel_ratio']:.1f} held against "
            f"{f['stability_n20_h05_continuous_max_accel_ratio']:.2f} continuous"
        ),
        "stability n20 continuous ratio": (
            f"max |G_i/G_i-1| {f['stability_n20_h05_continuous_max_ratio']:.2f} of the "
            "continuous loop"
        ),
        "stability cacc": (
            f"CACC's held loop keeps max |A_i/A_i-1| = "
            f"{f['stability_cacc_held_max_accel_ratio']:.4f}"
        ),
        "van quasi-static": (
            f"{f['brake_van_quasi_static_m']:.1f} m with the quasi-static load transfer "
            f"({f['brake_van_pitch_m']:.2f} m"
        ),
        "van command": f"# the van: {f['brake_van_pitch_m']:.2f} m",
        **_snippets_more(f),
    }


_SUP = str.maketrans("-0123456789", "⁻⁰¹²³⁴⁵⁶⁷⁸⁹")
_WORDS = {2: "two", 3: "three", 4: "four", 5: "five", 6: "six", 7: "seven", 8: "eight",
          9: "nine", 10: "ten"}  # fmt: skip


def _sci(x: float, sig: int = 3) -> str:
    """``9.99·10⁻⁶``: the README's scientific notation, ``sig`` significant digits."""
    m, e = f"{x:.{sig - 1}e}".split("e")
    return f"{m}·10{str(int(e)).translate(_SUP)}"


def _snippets_more(f: dict[str, float]) -> dict[str, str]:
    """The sections beyond the reproduction, ``stability`` and ``brake``."""
    from v2xsafety.cli.budget import _ms, _p
    from v2xsafety.experiments.summary import fmt_p as _fmt_p

    n = int(f["trap_followers"])
    worst = [int(f[f"trap_{s}_collided"]) for s in ("nc", "v2i", "sv2i")]
    coll = (
        "every follower collides under every scheme"
        if min(worst) == n
        else f"{worst[0]} (NC), {worst[1]} (V2I) and {worst[2]} (SV2I) of its {n} followers "
        "collide"
    )
    schemes = [s for s in ("NC", "V2I", "SV2I") if f"budget_{s.lower()}_p_exceed" in f]
    summary = "; ".join(
        f"{s} exceeds it with probability {_p(f[f'budget_{s.lower()}_p_exceed'])} "
        f"({'closed form' if f[f'budget_{s.lower()}_closed_form'] else 'draws'})"
        for s in schemes
    )
    p_fail = f["budget_lossy_v2i_p_fail"]
    v2i_exceed = f["budget_v2i_p_exceed"]
    k_plain = int(f["stats_rare_plain_collisions"])
    return {
        # Braking physics beyond the paper
        "EBD pitch rear slip": (
            f"rear slip from {_pct(f['case2_sv2i_pitch_slip_rear'])} back to "
            f"{_pct(f['ebd_case2_sv2i_pitch_slip_rear'])}"
        ),
        "EBD margin": f"the rear axle keeps {_pct(f['ebd_margin'], 0)} of its peak",
        "wheel-speed limit": (
            f"`vehicle.max_wheel_speed_mps`, {3.6 * f['max_wheel_speed_mps']:.0f} km/h, also with "
            "traction control off"
        ),
        "restitution": (
            f"collide with a coefficient of restitution (C.2, {f['contact_restitution']:g})"
        ),
        # Start where the law is at rest
        "trap": (
            f"the paper's law wants {f['trap_cg_slot_m']:.0f} m CG to CG: a six-vehicle "
            f"platoon (one van) at 80 km/h with 20 m bumper gaps asks "
            f"+{f['trap_max_request_mps2']:.0f} m/s², and {coll}"
        ),
        # The latency budget
        "budget lossy causes": (
            f"V2I {_p(p_fail)} = {_p(f['budget_lossy_v2i_p_fail_delay'])} + "
            f"{_p(f['budget_lossy_v2i_p_fail_lost'])} + "
            f"{_p(f['budget_lossy_v2i_p_fail_uninformed'])}"
        ),
        "budget lossy text": (
            f"Case 2's budget stays {_ms(f['budget_lossy_critical_s'])}, but one warning in "
            f"{_WORDS.get(round(1 / p_fail), str(round(1 / p_fail)))} fails"
        ),
        "budget table": (
            f"1 {_ms(f['budget_critical_s'])} {int(f['budget_critical_step'])} "
            f"{str(bool(f['budget_monotone'])).lower()} {_ms(f['budget_slip_critical_s'])} "
            f"{int(f['budget_slip_critical_step'])} "
            f"{str(bool(f['budget_slip_monotone'])).lower()}"
        ),
        "budget grid": f"{int(f['budget_grid'])} candidate delays per batch",
        "budget runs": f"(`--runs`, default {int(f['budget_runs'])})",
        "budget summary": (
            f"case2 needs the warning within {_ms(f['budget_critical_s'])}; {summary}"
        ),
        "budget reading": (
            f"So Case 2 tolerates {_ms(f['budget_critical_s'])} (NC's "
            f"{_ms(f['budget_nc_reaction_s'])} reaction is too late"
        ),
        "budget V2I odds": (
            f"exceeds that once in 10{str(round(-np.log10(v2i_exceed))).translate(_SUP)} "
            f"warnings, SV2I's (at most {_ms(f['budget_sv2i_max_delay_s'])} end to end) never"
        ),
        "budget slip": (
            f"Keeping the follower's slip at {_pct(f['budget_limit'], 0)} allows only "
            f"{_ms(f['budget_slip_critical_s'])}, which V2I misses in "
            f"{_pct(f['budget_v2i_p_exceed_slip'], 0)} of warnings and SV2I never"
        ),
        # Statistics: summaries and rare events
        "run at 95/s": (
            f"1 {int(f['stats_run95_runs'])} {int(f['stats_run95_collisions'])} "
            f"{_fmt_p(f['stats_run95_p'])} [{_fmt_p(f['stats_run95_p_lo'])}, "
            f"{_fmt_p(f['stats_run95_p_hi'])}] {f['stats_run95_impact_mps']:.2f} "
            f"{f['stats_run95_gap_m']:.2f} [{f['stats_run95_gap_lo']:.2f}, "
            f"{f['stats_run95_gap_hi']:.2f}]"
        ),
        "rare plain": (
            f"(λ = {f['stats_rare_lambda_hz']:.0f} /s) is rarer than 10⁻⁴: "
            f"{int(f['stats_rare_runs']):,} plain runs see "
            f"{'none' if k_plain == 0 else k_plain}"
            f" and bound it by {_sci(f['stats_rare_plain_hi'], 2)}"
        ),
        "rare importance": (
            f"P(collision) = {_sci(f['stats_rare_is_p'])} [{_sci(f['stats_rare_is_lo'])}, "
            f"{_sci(f['stats_rare_is_hi'])}] (normal 95 % interval, effective sample size "
            f"{f['stats_rare_is_ess']:,.0f})"
        ),
        "rare at 95/s": (
            f"both agree: {f['stats_95_is_p']:.4f} [{f['stats_95_is_lo']:.4f}, "
            f"{f['stats_95_is_hi']:.4f}] against {f['stats_95_mc_p']:.4f} "
            f"[{f['stats_95_mc_lo']:.4f}, {f['stats_95_mc_hi']:.4f}]"
        ),
        "API repr": (
            f"runs={int(f['stats_api_runs'])}, vehicles=2) # follower 1: P(coll) = "
            f"{_fmt_p(f['stats_api_p'])} ({int(f['stats_api_collisions'])} of "
            f"{int(f['stats_api_runs'])}), 95 % CI [{_fmt_p(f['stats_api_lo'])}, "
            f"{_fmt_p(f['stats_api_hi'])}]"
        ),
        "API ci95": (
            f"# ({round(f['stats_api_lo'], 5)}, {round(f['stats_api_hi'], 5)}): "
            f"{int(f['stats_api_collisions'])} of {int(f['stats_api_runs'])}"
        ),
        # Networks as measured
        "SV2I parts": (
            f"a {_ms(f['net_tau_f_s'])} slice latency with the default "
            f"{_ms(f['net_tau_ul_s'] + f['net_tau_dl_s'])} of radio legs is "
            f"{_ms(f['net_sv2i_mean_s'])} end to end"
        ),
        "trace values": f"{int(f['net_trace_values']):,} delays between",
        # Maneuverability
        "tune reserve": (
            f"(here: Δc^p = {f['tune_reserve_delta_cp']:.2f}, Δc^v = "
            f"{f['tune_reserve_delta_cv']:.2f} per g for Case 2 under SV2I)"
        ),
        "API lateral_reserve": (
            f"lateral_reserve([0.07, 0.22]) # array([{f['api_reserve_007']:.3f}, "
            f"{f['api_reserve_022']:.3f}])"
        ),
        "API slip_for_reserve": (
            f"slip_for_reserve(0.8) # {f['api_slip_for_reserve_08']:.3f}: the slip limit that "
            "keeps 80 % of it"
        ),
        **_snippets_ncap(f),
        # Performance: Resources (v2xsafety.cost)
        "resources estimate": (
            f"`benchmarks/measure_cost.py`, times {f['cost_safety']:g})"
        ),
        "resources run": (
            f"it keeps about {f['cost_kept_b'] / 1e3:.1f} kB per run and vehicle for the summary "
            f"({f['cost_kept_rows_b'] / 1e3:.1f} kB with `--json` rows), so 10⁶ runs of an "
            f"8-vehicle platoon are estimated at {f['cost_run_1e6x8_b'] / 1e9:.1f} GB "
            f"({f['cost_run_1e6x8_rows_b'] / 1e9:.1f} GB with `--json` rows)"
        ),
        "resources limits": (
            f"A trace takes about {f['cost_trace_b'] / 1e3:.2f} kB per sample and vehicle; a "
            f"sweep about {f['cost_sweep_b'] / 1e3:.0f} kB per grid point and scheme (at most "
            f"10{str(round(np.log10(f['cost_max_sweep_jobs']))).translate(_SUP)}); platoons "
            f"have at most {f['cost_max_vehicles']:.0f} vehicles (`stability`: "
            f"{f['cost_max_stability_vehicles']:.0f})"
        ),
        "resources time": f"are refused above {f['cost_time_limit_s'] / 60:.0f} min",
        "max accel": (
            f"`controller.max_accel_mps2` (ISO 15622's {f['max_accel_mps2']:.1f} m/s²"
        ),
        "reserve slip angle": (
            f"PAC2002 example tyre, {f['reserve_slip_angle_deg']:g}° slip angle"
        ),
        # Vehicles as parts
        "presets": (
            f"`car` is the paper's {f['car_mass_kg']:.0f} kg car (the defaults), `van` a loaded "
            f"{f['van_mass_kg'] / 1000:.1f} t van"
        ),
    }


#: README section -> the labels of :func:`snippets` quoted there
SECTIONS: dict[str, tuple[str, ...]] = {
    "The reproduction against the paper": (
        "case1 NC min gap", "case1 NC decel and slips", "case1 slips by scheme",
        "case2 NC contact", "case2 collisions", "case2 slips by scheme",
    ),
    "Maneuverability": (
        "lateral reserve case1", "lateral reserve case2", "tune reserve", "reserve slip angle",
    ),
    "The house as parts": ("max accel",),
    "Tour (From Python)": (
        "stability API", "stability API held", "API lateral_reserve", "API slip_for_reserve",
    ),
    "Braking physics beyond the paper": (
        "pitch rear slip", "EBD pitch rear slip", "EBD margin", "wheel-speed limit", "restitution",
    ),
    "String stability": (
        "stability case2 continuous", "stability case2 held", "stability n20",
        "stability n20 continuous ratio", "stability cacc",
    ),
    "Vehicles as parts": ("van quasi-static", "van command", "presets"),
    "Start where the law is at rest": ("trap",),
    "The latency budget": (
        "budget lossy causes", "budget lossy text", "budget table", "budget summary",
        "budget reading", "budget V2I odds", "budget slip", "budget grid", "budget runs",
    ),
    "Statistics: summaries and rare events": (
        "run at 95/s", "rare plain", "rare importance", "rare at 95/s", "API repr", "API ci95",
    ),
    "Networks as measured": ("SV2I parts", "trace values"),
    "Performance (Resources)": (
        "resources estimate", "resources run", "resources limits", "resources time",
    ),
    "Standard AEB tests": (
        *(f"ncap wet {row[3]}" for row in NCAP_TABLE), "ncap wet score", "ncap dry 2023 CCRs",
        "ncap dry 2023 CCRb", "ncap dry 2026 CCRs", "ncap dry 2026 CCRb", "ncap dry scores",
        "ncap dry warned", "ncap dry own fcw",
    ),
}  # fmt: skip


def _snippets_ncap(f: dict[str, float]) -> dict[str, str]:
    """Standard AEB tests: the dry-road sentence and the wet-road table."""
    if "ncap_wet_max_points" not in f:  # not computed (--no-ncap)
        return {}
    words = {0: "no", 1: "one", 2: "two", 3: "three", 4: "four", 5: "five"}
    out: dict[str, str] = {}
    for test, vut, _, label in NCAP_TABLE:
        cells = []
        for system in NCAP_SYSTEMS:
            key = f"ncap_wet_{test}_{vut}_{system}"
            if f[f"{key}_avoided"]:
                cells.append("ok")
                continue
            txt = f"{f[f'{key}_impact_kph']:.1f}"
            if f[f"{key}_colour"] >= 0:
                txt += f" {COLOURS[int(f[f'{key}_colour'])][0].upper()}"
            if 0 < f[f"{key}_p_avoid"] < 1:
                txt += f" (P(avoid) {f[f'{key}_p_avoid']:.2f})"
            cells.append(txt)
        out[f"ncap wet {label}"] = f"| {label} | " + " | ".join(cells) + " |"
    scores = " | ".join(f"{f[f'ncap_wet_score_{s}']:.3g}" for s in NCAP_SYSTEMS)
    out["ncap wet score"] = f"| score (of {f['ncap_wet_max_points']:.2g}) | {scores} |"
    more = int(f["ncap_dry2023_other_hits"] + f["ncap_dry2026_other_hits"])
    lead = "worst reported): " if more == 0 else f"worst reported; {more} more cells hit): "
    for tag in ("2023", "2026"):
        pre = f"ncap_dry{tag}_ccrs"
        vs = sorted(float(k.split("_")[2][4:]) for k in f
                    if k.startswith(pre) and k.endswith("_impact_kph"))  # fmt: skip
        fcw = " FCW" if f[f"ncap_dry{tag}_ccrs_hits_fcw"] else ""
        out[f"ncap dry {tag} CCRs"] = (
            f"{tag} CCRs{fcw} cells {' / '.join(f'{v:g}' for v in vs)} km/h hit at "
            + " / ".join(f"{f[f'ncap_dry{tag}_ccrs{v:g}_impact_kph']:.1f}" for v in vs)
            + " km/h"
        )
    out["ncap dry 2023 CCRs"] = lead + out["ncap dry 2023 CCRs"]
    if f["ncap_dry2023_ccrb_hits"] == 1:
        out["ncap dry 2023 CCRb"] = (
            f"2023 CCRb {f['ncap_dry2023_ccrb_headway_m']:g} m / "
            f"−{f['ncap_dry2023_ccrb_decel_mps2']:g} m/s² at "
            f"{f['ncap_dry2023_ccrb_impact_kph']:.1f} km/h (the VUT's speed; avoided at "
            f"{words[int(f['ncap_dry2023_ccrb_avoided_phases'])]} phase of "
            f"{words[int(f['ncap_dry2023_ccrb_phases'])]})"
        )
    else:
        out["ncap dry 2023 CCRb"] = f"{int(f['ncap_dry2023_ccrb_hits'])} 2023 CCRb cells hit"
    out["ncap dry 2026 CCRb"] = (
        f"2026 CCRb {f['ncap_dry2026_ccrb_vut_min']:g}–{f['ncap_dry2026_ccrb_vut_max']:g} km/h "
        f"at {f['ncap_dry2026_ccrb_impact_min']:.1f}–{f['ncap_dry2026_ccrb_impact_max']:.1f} km/h"
    )
    out["ncap dry scores"] = (
        f"2026 score {f['ncap_dry2026_aeb_points']:.3g} of {f['ncap_dry2026_max_points']:.2g} "
        "(the 100 % impact location column only), 2023 "
        f"{f['ncap_dry2023_aeb_points']:.3g} of {f['ncap_dry2023_max_points']:g} points"
    )
    hits = int(f["ncap_dry2023_warned_hits"] + f["ncap_dry2026_warned_hits"])
    out["ncap dry warned"] = (
        "threshold (TTC ≤ 2.6 s + 0.1 s) "
        + ("avoids all of them" if hits == 0 else f"leaves {hits} cell rows hit")
    )
    out["ncap dry own fcw"] = (
        "an AEB without V2X whose partial braking starts at its own FCW threshold "
        "(`--set aeb.partial_ttc_s=2.6`, the sweep's `AEB@FCW` row) avoids, "
        + "; ".join(_own_fcw_text(f, tag) for tag in ("2023", "2026"))
    )
    return out


def _own_fcw_text(f: dict[str, float], tag: str) -> str:
    """What the AEB@FCW baseline avoids in one protocol (README, "ncap dry own fcw")."""
    parts = []
    for grp, what in (("ccr", "CCRs/CCRm"), ("ccrb", "CCRb")):
        k = f"ncap_dry{tag}_own_fcw_{grp}"
        hits, n = int(f[k + "_hits"]), int(f[k + "_cells"])
        if hits == 0:
            parts.append(f"all {n} {what} cells")
        else:
            parts.append(f"{n - hits} of {n} {what} cells ({f[k + '_vut_min']:g}–"
                         f"{f[k + '_vut_max']:g} km/h hit at {f[k + '_impact_min']:.1f}–"
                         f"{f[k + '_impact_max']:.1f} km/h)")  # fmt: skip
    return f"in {tag}, " + " and ".join(parts)


def missing(text: str, snips: dict[str, str]) -> list[str]:
    """The labels of the snippets ``text`` lacks (whitespace runs compare as one space)."""
    flat = " ".join(text.split())
    return [k for k, s in snips.items() if " ".join(s.split()) not in flat]


#: the timing command of the one Performance row no benchmark script measures
PERFORMANCE_COMMANDS = ("time make demo",)


def performance_rows(text: str) -> list[tuple[str, str]]:
    """The Performance table's rows that do not name how they were measured, with why.

    Machine-dependent timings cannot be regenerated, so instead of a value each row must
    name an existing script under ``benchmarks/`` (or a command of
    :data:`PERFORMANCE_COMMANDS`) and the date it was measured (``YYYY-MM-DD``).
    """
    head = text.index("\n## Performance\n")
    end = text.index("\n## ", head + 1)
    rows = [ln for ln in text[head:end].splitlines() if ln.startswith("| ")][2:]
    bad = []
    if not rows:
        return [("## Performance", "no table rows")]
    for row in rows:
        scripts = re.findall(r"\b((?:bench|measure)_\w+\.py)\b", row)
        named = [s for s in scripts if (ROOT / "benchmarks" / s).is_file()]
        if len(scripts) != len(named):
            bad.append((row[:60], f"names a missing script: {sorted(set(scripts) - set(named))}"))
        elif not named and not any(c in row for c in PERFORMANCE_COMMANDS):
            bad.append((row[:60], "names no script under benchmarks/"))
        if not re.search(r"\| 20\d\d-\d\d-\d\d \|$", row):
            bad.append((row[:60], "names no measurement date (last column, YYYY-MM-DD)"))
    return bad


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--check", action="store_true", help="exit 1 if README.md lacks a figure")
    p.add_argument("--write", metavar="FILE", help="store the figures as JSON")
    p.add_argument("--from-cache", action="store_true", help=f"use {CACHE.name}, no runs")
    a = p.parse_args(argv)
    figures = json.loads(CACHE.read_text()) if a.from_cache else compute()
    snips = snippets(figures)
    if a.write:
        Path(a.write).write_text(json.dumps(figures, indent=1, sort_keys=True) + "\n")
    text = README.read_text(encoding="utf-8")
    lack = missing(text, snips)
    for k, s in snips.items():
        print(f"{'MISSING ' if k in lack else ''}{k}: {s}")
    perf = performance_rows(text)
    for row, why in perf:
        print(f"PERFORMANCE {row}...: {why}")
    if a.check and (lack or perf):
        if lack:
            print(f"README.md lacks {len(lack)} figure(s): {', '.join(lack)}", file=sys.stderr)
        if perf:
            print(f"README.md: {len(perf)} Performance row(s) unsourced", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
