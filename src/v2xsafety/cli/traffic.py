"""``v2xsafety traffic``: the LTE cell load from a SUMO highway and the V2I delay under it."""

from __future__ import annotations

import argparse

from v2xsafety.cli.common import (
    add_json_arg,
    add_scenario_args,
    bounded_int,
    emit,
    load_from_args,
)


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "traffic",
        help="SUMO highway traffic -> vehicles in the LTE cell -> V2I warning delay",
        description=(
            "Run SUMO (libsumo) on the [traffic] section of SCENARIO.toml: a straight "
            "highway with Poisson departures; count the vehicles within traffic.bs_range_m of "
            "the base station every step, and turn them into the arrival rate of regular "
            "traffic at its FIFO queue, lambda(t) = background_rate_hz + packet_rate_hz n(t) "
            "(docs/model.md section 8). Prints the load (mean count, Little's law check, "
            "lambda and the utilisation rho = lambda/mu after the warm-up) and the V2I delay "
            "of a warning sent at a random instant of that traffic, against the constant "
            "comm.arrival_rate_hz. With --out DIR: DIR/cell_load.parquet and .csv (one row "
            "per SUMO step), DIR/cell_load.png/.pdf and the resolved scenario. Runs whatever "
            "traffic.source is; set traffic.source = sumo to use the load in run, reproduce "
            "and sweep. Needs the extra: pip install 'v2xsafety[traffic]'."
        ),
    )
    add_scenario_args(p)
    p.add_argument(
        "--samples",
        type=bounded_int(1, 10_000_000),
        default=200_000,
        metavar="N",
        help="V2I delays to draw under the load, 1 to 1e7 (default 200000)",
    )
    p.add_argument("--out", metavar="DIR", help="write the load table, figure and scenario")
    add_json_arg(p)
    p.set_defaults(handler=run)


def _text(d) -> str:
    ld, dl = d["load"], d["v2i_delay_s"]
    return "\n".join(
        [
            f"{d['scenario']}: {d['flow_veh_per_h']:g} veh/h on {d['lanes']} lanes, cell radius "
            f"{d['bs_range_m']:g} m, {d['steady_steps']} steps after a {d['warmup_s']:g} s "
            "warm-up",
            f"vehicles in range: mean {ld['vehicles_mean']:.2f} (Little's law "
            f"{ld['vehicles_little']:.2f}), sd {ld['vehicles_sd']:.2f}, max "
            f"{ld['vehicles_max']}; not inserted: {ld['pending']}",
            f"lambda [1/s]: mean {ld['lambda_mean']:.2f}, p5 {ld['lambda_p5']:.2f}, p95 "
            f"{ld['lambda_p95']:.2f}, max {ld['lambda_max']:.2f}; rho mean "
            f"{ld['rho_mean']:.3f}, max {ld['rho_max']:.3f} (mu = {d['service_rate_hz']:g} 1/s)",
            f"queue: {d['queue_dynamics']}"
            + (
                f", mean packets in system {d['queue']['mean_in_system']:.2f} (largest "
                f"{d['queue']['max_mean_in_system']:.2f}), {d['queue']['overloaded_steps']} "
                "steps with lambda >= mu"
                if "queue" in d
                else ""
            ),
            f"V2I delay [s] under this load: mean {dl['traffic']['mean']:.4f}, p95 "
            f"{dl['traffic']['p95']:.4f}, p99 {dl['traffic']['p99']:.4f}; at the constant "
            f"lambda = {d['constant_arrival_rate_hz']:g} 1/s: mean "
            f"{dl['constant']['mean']:.4f}, p95 {dl['constant']['p95']:.4f}, p99 "
            f"{dl['constant']['p99']:.4f}",
        ]
        + (["outputs: " + ", ".join(d["files"])] if "files" in d else [])
    )


def _check(args: argparse.Namespace, sc) -> None:
    """The SUMO run's time and the delay draws' memory, before any work."""
    from v2xsafety.cost import check_traffic_steps, check_warmup_draws, note_time

    t_sumo = check_traffic_steps(sc.traffic)  # duration_s / step_s SUMO steps: their time
    note_time("the SUMO run", t_sumo, threads=1)
    check_warmup_draws(sc.replace(comm=sc.comm.replace(scheme="V2I")), 2 * args.samples,
                       "--samples")  # fmt: skip


def _simulate(args: argparse.Namespace, sc, sumo_sc, comm):
    """The SUMO cell load, the queue's state under it and the V2I delays (``comm``)
    under it and at the constant load (``--samples`` each), with a progress bar."""
    import numpy as np

    from v2xsafety.comm import sample_delivery
    from v2xsafety.comm.delivery import first_delays
    from v2xsafety.progress import progress_bar
    from v2xsafety.traffic.coupling import queue_draws
    from v2xsafety.traffic.sumo import cell_load

    bar = progress_bar(3, "traffic", unit="stage", json=args.json)
    bar.set_postfix_str("SUMO cell load", refresh=False)
    load = cell_load(sc.traffic, sc.sim.seed)
    bar.update(1)
    bar.set_postfix_str("delays under the load", refresh=False)
    idx = np.arange(args.samples, dtype=np.int64)
    # quasi-static: checks lambda < mu over the whole trace
    q = queue_draws(sumo_sc.traffic, sumo_sc.comm, sumo_sc.sim.seed, idx)
    d_traffic = first_delays(
        sample_delivery(
            comm, sc.sim.seed, idx, 1, arrival_rate_hz=q.arrival_rate_hz, in_system=q.in_system
        )
    )
    bar.update(1)
    bar.set_postfix_str("delays at the constant load", refresh=False)
    d_const = first_delays(sample_delivery(comm, sc.sim.seed, idx, 1))
    bar.update(1)
    bar.close()
    return load, q, d_traffic, d_const


def _stats(x) -> dict[str, float]:
    import numpy as np

    p95, p99 = np.percentile(x, [95.0, 99.0])
    return {"mean": float(x.mean()), "p95": float(p95), "p99": float(p99)}


def _load_summary(tp, comm, load) -> dict:
    """The cell load after the warm-up: vehicles in range (with Little's law), lambda, rho."""
    import numpy as np

    from v2xsafety.traffic.sumo import LANE_WIDTH_M

    n = load.vehicles_in_range[load.steady]
    v = load.mean_speed_in_range_mps[load.steady]
    lam = load.arrival_rate_hz[load.steady]
    y_mid = tp.bs_offset_m + tp.lanes * LANE_WIDTH_M / 2  # to the middle of the road
    chord = 2.0 * np.sqrt(max(tp.bs_range_m**2 - y_mid**2, 0.0))
    v_bar = float(np.nanmean(v)) if np.isfinite(v).any() else float("nan")
    return {
        "vehicles_mean": float(n.mean()),
        "vehicles_sd": float(n.std()),
        "vehicles_max": int(n.max()),
        "vehicles_little": float(tp.flow_veh_per_h / 3600.0 * chord / v_bar),
        "mean_speed_in_range_mps": v_bar,
        "pending": int(load.pending),
        "lambda_mean": float(lam.mean()),
        "lambda_p5": float(np.percentile(lam, 5.0)),
        "lambda_p95": float(np.percentile(lam, 95.0)),
        "lambda_max": float(lam.max()),
        "rho_mean": float(lam.mean() / comm.service_rate_hz),
        "rho_max": float(lam.max() / comm.service_rate_hz),
    }


def _result(sc, comm, load, mean_n, d_traffic, d_const) -> dict:
    """The printed (and --json) result, ``files`` added by :func:`_write`."""
    import numpy as np

    tp = sc.traffic
    out = {
        "scenario": sc.name,
        "flow_veh_per_h": tp.flow_veh_per_h,
        "lanes": tp.lanes,
        "bs_range_m": tp.bs_range_m,
        "warmup_s": tp.warmup_s,
        "steady_steps": int(load.vehicles_in_range[load.steady].size),
        "service_rate_hz": comm.service_rate_hz,
        "constant_arrival_rate_hz": comm.arrival_rate_hz,
        "load": _load_summary(tp, comm, load),
        "queue_dynamics": tp.queue_dynamics,
        "v2i_delay_s": {"traffic": _stats(d_traffic), "constant": _stats(d_const)},
    }
    if mean_n is not None:
        steady = mean_n[load.warmup_steps :]
        lam = load.arrival_rate_hz[load.steady]
        out["queue"] = {
            "mean_in_system": float(steady.mean()),
            "max_mean_in_system": float(steady.max()),
            "overloaded_steps": int(np.count_nonzero(lam >= comm.service_rate_hz)),
        }
    return out


def _write(txn, sumo_sc, mu: float, load, mean_n) -> list[str]:
    """``--out``: the load table (Parquet and CSV), its figure and the resolved scenario."""
    from v2xsafety.io import write_table
    from v2xsafety.plots.traffic import cell_load_figure
    from v2xsafety.scenario import dump_scenario, write_scenario

    meta = {"scenario": dump_scenario(sumo_sc)}
    table = load.to_table()
    if mean_n is not None:
        table["queue_mean_in_system"] = mean_n  # E[N] at the start of each step (8.3)
    with txn as o:
        files = [
            write_table(o / "cell_load.parquet", table, meta),
            write_table(o / "cell_load.csv", table),
            *cell_load_figure(load, mu, o, mean_in_system=mean_n),
            write_scenario(sumo_sc, o / "scenario.toml"),
        ]
    return [str(txn.final(f)) for f in files]


def run(args: argparse.Namespace) -> int:
    """``v2xsafety traffic``: check, run SUMO and the delay draws, summarise, write."""
    sc = load_from_args(args)
    _check(args, sc)
    if args.out is not None:  # checked and locked before any work; written at the end
        from v2xsafety.outdir import open_output

        txn = open_output(args.out, "--out", seed=sc.sim.seed)
    tp, comm = sc.traffic, sc.comm.replace(scheme="V2I")
    sumo_sc = sc.replace(traffic=tp.replace(source="sumo"), comm=comm)
    load, q, d_traffic, d_const = _simulate(args, sc, sumo_sc, comm)
    mean_n = None if q.law is None else q.law.mean_in_system
    out = _result(sc, comm, load, mean_n, d_traffic, d_const)
    if args.out is not None:
        out["files"] = _write(txn, sumo_sc, comm.service_rate_hz, load, mean_n)
    emit(args, out, _text)
    return 0
