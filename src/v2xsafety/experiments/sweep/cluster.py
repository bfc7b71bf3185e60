"""Running sweep points on a Dask cluster (``pip install v2xsafety[dask]``): the
address's check, the connection, and the points taken as they complete."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from v2xsafety.errors import InputError
from v2xsafety.experiments.sweep.grid import _Job

__all__ = ["check_dask_address", "DASK_CONNECT_TIMEOUT_S"]

#: [s] how long ``--dask ADDRESS`` waits for the scheduler before giving up.
DASK_CONNECT_TIMEOUT_S = 4.0


def check_dask_address(address: str) -> str:
    """Check a ``--dask`` address (``local``, ``tcp://host:port``, ``host:port``, ...).

    Only its form is checked (no connection): scheme known to distributed, and a host
    and a port for tcp and tls.

    Raises
    ------
    InputError
        A malformed address, naming ``--dask``; or distributed is not installed.
    """
    if address == "local":
        return address
    try:
        from distributed.comm import parse_address, parse_host_port
        from distributed.comm.registry import backends
    except ImportError:
        raise InputError(
            "--dask needs the optional dependency: pip install 'v2xsafety[dask]'"
        ) from None
    bad = (
        f"--dask {address!r} is not a scheduler address: expected 'local', "
        "tcp://HOST:PORT or HOST:PORT"
    )
    try:
        scheme, loc = parse_address(address)
        if scheme not in backends:
            raise InputError(f"{bad} (unknown protocol {scheme!r})")
        if scheme in ("tcp", "tls"):
            host, port = parse_host_port(loc)
            if not host or any(c.isspace() for c in host) or not 0 < int(port) < 65536:
                raise InputError(bad)
    except ValueError as exc:
        if isinstance(exc, InputError):
            raise
        raise InputError(f"{bad} ({exc})") from None
    return address


def _run_dask(
    address: str,
    base: dict[str, Any],
    jobs: list[_Job],
    pending: list[int],
    n_runs: int,
    finished: Callable[[int, dict[str, Any]], None],
    wrap: Callable[..., Any],
    reused: int,
    setup: Callable[[], Any] | None = None,
    *,
    point: Callable[..., dict[str, Any]],
) -> None:
    """Run the pending points on the cluster at ``address`` (``"local"``: a local one);
    ``point`` computes one (:func:`~v2xsafety.experiments.sweep.stats._point_stats`)."""
    try:
        from dask.distributed import Client, LocalCluster
    except ImportError:
        raise InputError(
            "--dask needs the optional dependency: pip install 'v2xsafety[dask]'"
        ) from None
    if address == "local":
        with (
            LocalCluster(processes=True, threads_per_worker=1) as cluster,
            Client(cluster) as client,
        ):
            _submit(client, base, jobs, pending, n_runs, finished, wrap, reused, setup, point=point)
        return
    check_dask_address(address)
    try:
        client = Client(address, timeout=DASK_CONNECT_TIMEOUT_S)
    except (OSError, TimeoutError) as exc:
        raise InputError(
            f"the Dask scheduler at {address} cannot be reached ({exc}): start it "
            "(dask scheduler) or use --dask local"
        ) from None
    except ValueError as exc:
        raise InputError(f"--dask {address!r} is not a scheduler address: {exc}") from None
    with client:
        _submit(client, base, jobs, pending, n_runs, finished, wrap, reused, setup, point=point)


def _submit(
    client: Any,
    base: dict[str, Any],
    jobs: list[_Job],
    pending: list[int],
    n_runs: int,
    finished: Callable[[int, dict[str, Any]], None],
    wrap: Callable[..., Any],
    reused: int,
    setup: Callable[[], Any] | None = None,
    *,
    point: Callable[..., dict[str, Any]],
) -> None:
    """Submit the pending points; write each as it completes, in whatever order."""
    from dask.distributed import as_completed

    futures = {}
    for i in pending:
        job = jobs[i]
        fut = client.submit(
            point, base, job.overrides, job.scheme, n_runs, setup,
            key=f"v2xsafety-point-{job.key}", retries=2, pure=False,
        )  # fmt: skip
        futures[fut] = i
    for fut in wrap(as_completed(futures), total=len(pending), initial=reused):
        i = futures[fut]
        try:
            st = fut.result()
        except InputError:
            raise
        except Exception as exc:  # a worker died more often than the retries allow, ...
            job = jobs[i]
            raise InputError(
                f"sweep point {', '.join(job.overrides)} [{job.scheme}] failed on the Dask "
                f"cluster ({type(exc).__name__}: {exc}); finished points are kept in the "
                "parts directory: rerun the same command to resume"
            ) from None
        finished(i, st)
        fut.release()
