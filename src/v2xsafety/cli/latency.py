"""``v2xsafety latency``: draw warning delays of one scheme and summarise them."""

from __future__ import annotations

import argparse
from pathlib import Path

from v2xsafety.cli.common import (
    add_json_arg,
    add_scenario_args,
    bounded_int,
    emit,
    load_from_args,
    nonneg_int,
    scheme_arg,
    scheme_choices_text,
    scheme_metavar,
)


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "latency",
        help=f"sample warning delays of one scheme ({scheme_choices_text()}) and print their "
        "statistics",
        description=lambda: (
            "Draw N independent warning delays in seconds, from the danger's detection at the "
            "lead to the moment the first follower receives the warning (for NC, the moment it "
            "starts to react), and print mean, standard deviation, percentiles, min and max. "
            "With no --set the paper's values apply (RT 0.7 s, tau_ul + tau_dl = 15 ms, mean "
            "queueing delay 0.05 s, tau_f ~ U[5, 15] ms). With traffic.source = sumo, V2I "
            "delays meet the load of a SUMO highway (see the traffic command). "
            + components_help()
        ),
    )
    p.add_argument(
        "--scheme",
        required=True,
        type=scheme_arg,
        metavar=scheme_metavar(),
        help="delivery scheme (a registered delivery model), any letter case",
    )
    p.add_argument(
        "--samples",
        type=bounded_int(1, 50_000_000),
        default=100_000,
        metavar="N",
        help="delays to draw, 1 to 5e7 (default 100000)",
    )
    p.add_argument(
        "--seed",
        type=nonneg_int,
        default=None,
        metavar="S",
        help="seed of every draw (default: sim.seed of the scenario, 0)",
    )
    p.add_argument(
        "scenario",
        nargs="?",
        default=None,
        metavar="SCENARIO.toml",
        help="scenario file (TOML; default: the paper's values)",
    )
    p.add_argument(
        "--scenario",
        dest="scenario_option",
        default=None,
        metavar="SCENARIO.toml",
        help="the scenario file, as an option (the same as the positional file)",
    )
    add_scenario_args(p, positional=False)
    add_json_arg(p)
    p.add_argument(
        "--out",
        metavar="FILE",
        help="write the samples (column delay_s) as .parquet or .csv, and the resolved "
        "scenario to FILE.scenario.toml",
    )
    p.set_defaults(handler=run)


def components_help() -> str:
    """What each registered scheme's delay contains, for ``--help``: every part adds."""
    from v2xsafety.comm.models import delivery_model, scheme_names

    parts = []
    for name in scheme_names():
        m = delivery_model(name)
        docs = "; ".join(f"{c.name}: {c.doc}" for c in m.components())
        parts.append(f"{name} = {m.components_text()} ({docs})")
    return (
        "What each delay contains (the parts add: SV2I with the slice latency at 20 ms and "
        "the default tau_ul + tau_dl = 15 ms gives 35 ms; TRACE adds nothing to the "
        "measured delay): " + "; ".join(parts) + ". Then, for every scheme that warns: "
        "+ j * comm.repetition_interval_s when attempt j is the first to get through "
        "(comm.loss_model), and the reaction-time fallback when none does, the follower is "
        "unequipped (comm.penetration) or misses the handover. --json reports the "
        "components apart (components) with received_share and the attempts it took."
    )


#: Delays drawn per call of ``latency``: the progress bar advances once per chunk.
CHUNK_SAMPLES = 1_000_000


def _sample_in_chunks(comm, seed: int, n: int, *, chunk: int = CHUNK_SAMPLES,
                      json: bool = False, enabled: bool | None = None,
                      model=None):  # fmt: skip
    """``sample_delivery`` of samples 0..n-1 in chunks, with a progress bar.

    Every draw is keyed by (seed, sample index), so the chunks concatenated are
    bit-identical to one call.
    """
    import numpy as np

    from v2xsafety.comm import sample_delivery
    from v2xsafety.comm.delivery import WarningDelivery
    from v2xsafety.progress import progress_bar

    parts = []
    with progress_bar(n, "latency", unit="sample", json=json, enabled=enabled) as bar:
        for first in range(0, n, chunk):
            idx = np.arange(first, min(first + chunk, n), dtype=np.int64)
            parts.append(sample_delivery(comm, seed, idx, 1, model=model))
            bar.update(idx.size)
    if len(parts) == 1:
        return parts[0]

    def cat(name):
        arrays = [getattr(p, name) for p in parts]
        return None if arrays[0] is None else np.concatenate(arrays, axis=0)

    return WarningDelivery(
        informed_s=cat("informed_s"), warned_s=cat("warned_s"), scheme=parts[0].scheme,
        attempts=cat("attempts"), model_s=cat("model_s"),
    )  # fmt: skip


def _stats(x):
    """mean, std, p50, p95, p99, min, max of the samples x [s] (None when empty)."""
    import numpy as np

    if x.size == 0:
        return None
    p50, p95, p99 = np.percentile(x, [50.0, 95.0, 99.0])
    return {
        "mean": float(x.mean()),
        "std": float(x.std(ddof=1)) if x.size > 1 else 0.0,
        "p50": float(p50),
        "p95": float(p95),
        "p99": float(p99),
        "min": float(x.min()),
        "max": float(x.max()),
    }


def _components(model, comm, delivery, d):
    """The model's delay split into its components: constants [s] and the drawn part's
    statistics (the model's first-follower delay minus the constants, where it warns)."""
    import numpy as np

    comps = model.components()
    const = {c.name: float(getattr(comm, c.field)) for c in comps if c.field is not None}
    if not model.has_warning or delivery.model_s is None:
        drawn = d  # NC: the reaction time is the whole delay
    else:
        raw = delivery.model_s[:, 0]
        drawn = raw[np.isfinite(raw)] - sum(const.values())
    out: dict = {}
    for c in comps:
        out[c.name] = const[c.name] if c.field is not None else _stats(drawn)
    return out


def _ms(x) -> str:
    return "-" if x is None else f"{1e3 * x:.4g} ms"


_STAT_KEYS = ("mean", "std", "p50", "p95", "p99", "min", "max")


def _text(r) -> str:
    """The result as lines a reader can scan: delays in ms, one component per line."""
    lines = [
        f"{r['scheme']}: {r['samples']} warning delays to the first follower",
        "  " + ", ".join(f"{k} {_ms(r[f'{k}_s'])}" for k in _STAT_KEYS),
        "components of the model's delay (they add; repetitions and the drivers' fallback "
        "come on top):",
    ]
    width = max((len(k) for k in r["components"]), default=0)
    for name, v in r["components"].items():
        if isinstance(v, dict):
            text = ", ".join(f"{k} {_ms(v[k])}" for k in _STAT_KEYS)
        elif v is None:
            text = "no samples"
        else:
            text = f"{_ms(v)} (constant)"
        lines.append(f"  {name:<{width}}  {text}")
    if "received_share" in r:
        mean = r["attempts_mean"]
        lines.append(
            f"received by {100 * r['received_share']:.4g} % of the first followers; attempts "
            f"mean {'-' if mean is None else f'{mean:.4g}'}, max {r['attempts_max']}"
        )
    if "trace" in r:
        t = r["trace"]
        src = f"{t['file']} column {t['column']!r} in {t['unit']}" if t["file"] else "an array"
        lines.append(
            f"trace: {t['values']} measured delays from {src}: mean {_ms(t['mean_s'])}, p50 "
            f"{_ms(t['p50_s'])}, p95 {_ms(t['p95_s'])}, p99 {_ms(t['p99_s'])}, min "
            f"{_ms(t['min_s'])}, max {_ms(t['max_s'])}"
        )
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:
    """``v2xsafety latency``: check, draw the first follower's delays, summarise, write."""
    from v2xsafety.comm.delivery import first_delays
    from v2xsafety.comm.models import delivery_model

    sc, seed = _scenario(args)
    model = delivery_model(sc.comm.scheme)
    _check_cost(args, sc, model)
    delivery = _delivery(args, sc, seed, model)
    d = first_delays(delivery)
    result = _summary(sc, model, delivery, d)
    if args.out is not None:
        _write(args.out, sc, d)
    emit(args, result, _text)
    return 0


def _scenario(args: argparse.Namespace):
    """The scenario (``--scenario`` or the positional file, ``comm.scheme = --scheme``,
    ``--seed``) and the seed, after ``--out`` was checked."""
    from v2xsafety.errors import InputError
    from v2xsafety.io import check_output_file

    if args.scenario_option is not None:
        if args.scenario is not None and args.scenario != args.scenario_option:
            raise InputError(
                f"SCENARIO.toml = {args.scenario!r} and --scenario = {args.scenario_option!r}: "
                "give the scenario file once"
            )
        args.scenario = args.scenario_option
    if args.out is not None:
        # bad extension or unwritable: before any work
        check_output_file(args.out, table=True, option="--out")
    sc = load_from_args(args, [f"comm.scheme={args.scheme}"])
    seed = sc.sim.seed if args.seed is None else args.seed
    if args.seed is not None:
        sc = sc.replace(sim=sc.sim.replace(seed=seed))
    return sc, seed


def _check_cost(args: argparse.Namespace, sc, model) -> None:
    """The draws' memory, the slotted queue's warm-up slots and the SUMO steps."""
    from v2xsafety.cost import check_latency_samples, check_traffic_steps, check_warmup_draws

    check_latency_samples(args.samples)  # the draws' memory
    check_warmup_draws(sc, args.samples, "--samples")  # the slotted queue's warm-up slots
    if model.meets_traffic_load and sc.traffic.source == "sumo":
        check_traffic_steps(sc.traffic)


def _delivery(args: argparse.Namespace, sc, seed: int, model):
    """``--samples`` deliveries to one follower: under the cell load (the warning's way,
    :mod:`v2xsafety.experiments.warning`) or at the constant load, in chunks."""
    import numpy as np

    if model.meets_traffic_load and sc.traffic.source != "constant":
        from v2xsafety.experiments.warning import warning_delivery

        # each sample meets the SUMO load (and, if transient, the queue) at a random instant
        idx = np.arange(args.samples, dtype=np.int64)
        return warning_delivery(sc, idx, 1, model)[0]
    return _sample_in_chunks(sc.comm, seed, args.samples, json=args.json, model=sc.delivery_part())


def _summary(sc, model, delivery, d) -> dict:
    """The delays' statistics and components, the attempts and a trace's own numbers."""
    import numpy as np

    p50, p95, p99 = np.percentile(d, [50.0, 95.0, 99.0])
    result = {
        "scheme": sc.comm.scheme,
        "samples": int(d.size),
        "mean_s": float(d.mean()),
        "std_s": float(d.std(ddof=1)) if d.size > 1 else 0.0,
        "p50_s": float(p50),
        "p95_s": float(p95),
        "p99_s": float(p99),
        "min_s": float(d.min()),
        "max_s": float(d.max()),
        "components": _components(model, sc.comm, delivery, d),
    }
    if model.has_warning:
        att = delivery.attempts[:, 0]
        got = att > 0
        result["received_share"] = float(got.mean())
        result["attempts_mean"] = float(att[got].mean()) if got.any() else None
        result["attempts_max"] = int(att.max())
        if sc.comm.loss_model != "none" and sc.comm.repetition_attempts > 1:
            wait = (att[got] - 1) * sc.comm.repetition_interval_s
            result["components"]["repetition_wait_s"] = _stats(wait)
    if hasattr(model, "sorted_delays") and model.has_warning:
        result["trace"] = _trace_summary(sc.comm, model)
    return result


def _trace_summary(comm, model) -> dict:
    """TRACE: the distribution of the delay file itself."""
    import numpy as np

    x = model.sorted_delays(comm)
    q = np.percentile(x, [50.0, 95.0, 99.0])
    return {
        "file": comm.trace_file if model.delays_s is None else None,
        "column": comm.trace_column if model.delays_s is None else None,
        "unit": comm.trace_unit if model.delays_s is None else "s",
        "values": int(x.size),
        "mean_s": float(x.mean()),
        "p50_s": float(q[0]),
        "p95_s": float(q[1]),
        "p99_s": float(q[2]),
        "min_s": float(x[0]),
        "max_s": float(x[-1]),
    }


def _write(path, sc, d) -> None:
    """The samples (column ``delay_s``) and, beside them, the resolved scenario."""
    from v2xsafety.io import write_table
    from v2xsafety.scenario import dump_scenario, write_scenario

    out = Path(path)
    write_table(out, {"delay_s": d}, metadata={"v2xsafety.scenario": dump_scenario(sc)})
    write_scenario(sc, Path(str(out) + ".scenario.toml"))
