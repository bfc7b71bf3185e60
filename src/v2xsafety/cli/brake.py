"""``v2xsafety brake``: a straight-line braking test of one vehicle to standstill."""

from __future__ import annotations

import argparse

from v2xsafety.cli.common import (
    add_json_arg,
    add_scenario_args,
    emit,
    finite_float,
    load_from_args,
)
from v2xsafety.errors import InputError
from v2xsafety.vehicle.params import SURFACES as SURFACE_CHOICES


def _surface(text: str) -> str:
    low = text.lower()
    if low not in SURFACE_CHOICES:
        raise argparse.ArgumentTypeError(
            f"{text!r} is not a surface: choose one of {', '.join(SURFACE_CHOICES)}"
        )
    return low


_float = finite_float  # ranges are checked against the scenario below


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "brake",
        help="straight-line braking test of one vehicle to standstill",
        description=(
            "Brake one vehicle in a straight line from --speed-kph to standstill (full braking "
            "unless --decel-request gives a requested deceleration) and print stopping distance, "
            "time, decelerations, slips, ABS activity and wheel-lock time. The vehicle, tyre, "
            "brakes and ABS come from the scenario (defaults: the paper's vehicle), those of "
            "vehicle --vehicle K when the scenario gives one value per vehicle; --surface, "
            "--no-abs and --dt override it."
        ),
    )
    p.add_argument("scenario", nargs="?", metavar="SCENARIO.toml", help="scenario file (TOML)")
    add_scenario_args(p, positional=False)
    p.add_argument(
        "--speed-kph", type=_float, default=100.0, help="initial speed in (0, 300] km/h (100)"
    )
    p.add_argument(
        "--surface",
        type=_surface,
        default=None,
        help="road surface preset: " + ", ".join(SURFACE_CHOICES),
    )
    p.add_argument("--no-abs", action="store_true", help="switch the ABS off")
    p.add_argument(
        "--decel-request",
        type=_float,
        default=None,
        metavar="A",
        help="requested deceleration in [0.1, 50] m/s^2 (default: full braking)",
    )
    p.add_argument(
        "--dt", type=_float, default=None, metavar="S", help="integration step in s (sim.dt_s)"
    )
    p.add_argument(
        "--vehicle",
        type=int,
        default=0,
        metavar="K",
        help="which vehicle of the platoon brakes, 0 = lead (0); its parameters are used",
    )
    p.add_argument(
        "--trace",
        metavar="FILE",
        help="write the time series (.parquet or .csv) and FILE.scenario.toml",
    )
    add_json_arg(p)
    p.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    from v2xsafety.io import check_output_file, write_table
    from v2xsafety.scenario import dump_scenario, write_scenario
    from v2xsafety.vehicle import simulate_braking
    from v2xsafety.vehicle.braking import check_decel_request

    if not 0.0 < args.speed_kph <= 300.0:
        raise InputError(f"--speed-kph = {args.speed_kph!r} is out of range: allowed (0, 300] km/h")
    if args.decel_request is not None:
        check_decel_request(args.decel_request, "--decel-request")
    extra = []
    if args.surface is not None:
        extra.append(f"tyre.surface={args.surface}")
    if args.no_abs:
        extra.append("abs.enabled=false")
    if args.dt is not None:
        if not 1e-5 <= args.dt <= 0.1:
            raise InputError(f"--dt = {args.dt!r} is out of range: allowed [1e-05, 0.1] s")
        extra.append(f"sim.dt_s={args.dt!r}")
    if args.trace is not None:
        # bad extension or unwritable: before computing
        check_output_file(args.trace, table=True, option="--trace")
    try:
        sc = load_from_args(args, extra)
    except InputError as exc:
        msg = str(exc)
        if args.dt is not None and msg.startswith(("sim.dt_s", "controller.sample_time_s")):
            raise InputError(f"--dt: {msg}") from None
        raise
    try:
        secs = sc.vehicle_sections(args.vehicle)  # an InputError when K is not a vehicle
    except InputError as exc:
        raise InputError(f"--vehicle: {exc}") from None
    _notice(secs, args.trace is not None)
    res = simulate_braking(
        sc,
        [args.speed_kph],
        decel_request=args.decel_request,
        trace=args.trace is not None,
        vehicle=args.vehicle,
    )
    if not res.stopped[0]:
        raise InputError("the vehicle did not stop within the step budget")
    out = res.summary(0)
    if args.trace is not None:
        path = write_table(args.trace, res.to_table(), metadata={"scenario": dump_scenario(sc)})
        write_scenario(sc, f"{path}.scenario.toml")
    emit(args, out)
    return 0


def _notice(secs, trace: bool) -> None:
    """The cold-cache notice (``progress.compile_notice``) for the drivers this stop runs
    (``progress.brake_kernels``: the full ones for a vehicle with the Bosch cycle, a
    load-dependent tyre or PAC2002, ``vehicle.block.needs_full_step``)."""
    from v2xsafety.progress import brake_kernels, compile_notice
    from v2xsafety.vehicle import kernels as k
    from v2xsafety.vehicle.braking import pack_vehicle_params

    kernels, seconds = brake_kernels(k.needs_full_step(pack_vehicle_params(secs)[None, :]), trace)
    compile_notice("brake", kernels=kernels, seconds=seconds)
