"""Engines that run a sweep's jobs: ``local`` (one forked process per run, on this machine)
and ``ray`` (Ray Core tasks, on a local Ray instance or a cluster).

Both call ``on_row(index, row)`` in this process as each run ends, in the order runs end,
with the row of :func:`stick_mj.commands.experiment.run_or_fail`: a run is computed by the same code
from the same :class:`~stick_mj.commands.experiment.Job` wherever it runs, so its row is the same
(wall time aside) whichever engine and however many workers. A run whose worker process dies
(killed, out of memory, a lost node) is started again, at most ``max_retries`` times; after
that its row is :func:`~stick_mj.commands.experiment.failure_row` with :func:`died`, and the sweep
goes on. On Ctrl-C or SIGTERM (:mod:`stick_mj.infra.interrupt`) the engine stops its runs and
returns nothing more: a run is either recorded whole or not at all.
"""

from __future__ import annotations

import collections
import contextlib
import multiprocessing
import multiprocessing.connection
import os
import shutil
import signal
import tempfile
from collections.abc import Callable, Iterator, Sequence

from stick_mj.commands.experiment import Job, failure_row, run_or_fail
from stick_mj.infra import interrupt
from stick_mj.infra.exceptions import SweepError, field_error
from stick_mj.infra.interrupt import worker_signals

ENGINES = ("local", "ray")
RETRIES_RANGE = (0, 100)

OnRow = Callable[[int, dict], None]


def died(attempts: int) -> str:
    """The ``error`` of a run whose worker process died on every one of its ``attempts``."""
    return f"worker process died ({attempts} attempt{'s' * (attempts != 1)})"


def check_retries(max_retries: int) -> int:
    if isinstance(max_retries, bool) or not isinstance(max_retries, int) \
            or not RETRIES_RANGE[0] <= max_retries <= RETRIES_RANGE[1]:
        raise field_error(SweepError, "--max-retries", "max_retries", max_retries,
                          f"must be a whole number from {RETRIES_RANGE[0]} to {RETRIES_RANGE[1]}")
    return max_retries


def preload() -> None:
    """Import what a run needs, so a forked run starts at once instead of importing it
    (``mink`` and ``safetensors`` are imported inside functions; mink alone takes ~1-2 s)."""
    import mink  # noqa: F401
    import safetensors.torch  # noqa: F401

    import stick_mj.analysis.plausibility  # noqa: F401
    import stick_mj.commands.climb  # noqa: F401
    import stick_mj.planning.neck_policy  # noqa: F401


STOP_SIGNALS = set(interrupt.SIGNALS)


def _child(job: Job, conn: multiprocessing.connection.Connection) -> None:
    worker_signals()
    signal.pthread_sigmask(signal.SIG_UNBLOCK, STOP_SIGNALS)  # blocked by the fork (see run_local)
    conn.send(run_or_fail(job))
    conn.close()


def run_local(jobs: Sequence[Job], on_row: OnRow, workers: int | None = None, max_retries: int = 3,
              on_retry: Callable[[int, int], None] | None = None) -> None:
    """Run ``jobs`` in at most ``workers`` (default: all cores) forked processes at a time,
    one process per run, so a process that dies takes only its own run with it. Workers
    ignore SIGINT; on Ctrl-C or SIGTERM this process terminates and reaps them.
    ``on_retry(index, attempt)`` is told when a run is started again after its worker died."""
    if workers is not None and workers < 1:
        raise field_error(SweepError, "--workers", "workers", workers, "must be at least 1")
    max_retries = check_retries(max_retries)
    workers = workers or os.cpu_count() or 1
    preload()
    ctx = multiprocessing.get_context("fork")
    pending = collections.deque(range(len(jobs)))
    attempts = [0] * len(jobs)
    running: dict[int, tuple[multiprocessing.process.BaseProcess, multiprocessing.connection.Connection]] = {}
    try:
        while pending or running:
            while pending and len(running) < workers:
                i = pending.popleft()
                attempts[i] += 1
                receive, send = ctx.Pipe(duplex=False)
                process = ctx.Process(target=_child, args=(jobs[i], send), daemon=True)
                # a signal during the fork would raise in an at-fork hook, where Python drops the
                # exception: blocked, it arrives just after, in this loop
                mask = signal.pthread_sigmask(signal.SIG_BLOCK, STOP_SIGNALS)
                try:
                    process.start()
                finally:
                    signal.pthread_sigmask(signal.SIG_SETMASK, mask)
                send.close()
                running[i] = (process, receive)
            interrupt.check()  # a signal whose own exception was swallowed (stick_mj.infra.interrupt.check)
            owner = {}
            for i, (process, receive) in running.items():
                owner[receive], owner[process.sentinel] = i, i
            for ready in multiprocessing.connection.wait(list(owner), timeout=0.5):
                i = owner[ready]
                if i not in running:
                    continue  # its pipe and its sentinel were both ready
                process, receive = running[i]
                row = None
                if receive.poll():
                    try:
                        row = receive.recv()
                    except EOFError:  # it died before sending
                        row = None
                elif ready is not process.sentinel:
                    continue
                process.join()
                receive.close()
                del running[i]
                if row is not None:
                    on_row(i, row)
                elif attempts[i] <= max_retries:
                    if on_retry is not None:
                        on_retry(i, attempts[i] + 1)
                    pending.appendleft(i)
                else:
                    on_row(i, failure_row(jobs[i], died(attempts[i])))
    finally:
        for process, _ in running.values():
            process.terminate()  # workers die on SIGTERM
        for process, receive in running.values():
            process.join()
            receive.close()


def _reachable(address: str) -> None:
    """A ``HOST:PORT`` address must accept a connection within 5 s: Ray itself retries an
    unreachable one for minutes."""
    import socket

    host, sep, port = address.removeprefix("ray://").rpartition(":")
    if not sep or not port.isdigit():
        raise field_error(SweepError, "--address", "address", address, "must be auto or HOST:PORT")
    try:
        socket.create_connection((host, int(port)), timeout=5).close()
    except (OSError, ValueError) as exc:
        raise field_error(SweepError, "--address", "address", address,
                          f"cannot reach the Ray cluster: {getattr(exc, 'strerror', None) or exc}") from None


@contextlib.contextmanager
def ray_cluster(address: str | None = None, workers: int | None = None) -> Iterator[object]:
    """Ray, initialised: a new local instance of ``workers`` CPUs (default: all cores) without
    ``address``, else the cluster at ``address`` (``auto``: the one ``ray start`` made on this
    machine; ``HOST:PORT``); ``ray.shutdown()`` after the block (which stops a local instance).

    A local instance binds its services to the loopback address only, keeps its session folders
    in a temporary folder of its own (removed after the shutdown: every run left its
    ``session_*`` logs in Ray's) and starts its processes in sessions of their own, so a signal
    to this command's process group (a terminal's Ctrl-C or hang-up, ``kill -- -PGID``) reaches
    only this process, whose ``ray.shutdown()`` then stops them in order (hit by it, the raylet
    died first, the driver aborted with 134 and the agents lived on). ``ray.init`` puts handlers
    of its own on SIGTERM (``sys.exit(15)``, and its C++ core worker's, which wrote ``*** SIGTERM
    received`` and exited 1): within it this command's handlers stay (a signal waits until Ray is
    up, then stops it), and after it they are put back."""
    import logging

    if workers is not None and workers < 1:
        raise field_error(SweepError, "--workers", "workers", workers, "must be at least 1")
    try:
        import ray
    except ImportError:
        raise field_error(SweepError, "--engine", "engine", "ray",
                          "needs the ray package: pip install -c constraints.txt -e '.[ray]'") from None
    if address not in (None, "auto"):
        _reachable(address)
    options = {"include_dashboard": False, "logging_level": logging.WARNING, "log_to_driver": False}
    temp = None
    try:
        with _ray_start(ray, local=address is None):
            try:
                if address is None:
                    temp = tempfile.mkdtemp(prefix="stick_mj-ray-", dir="/tmp")  # short: Ray's socket paths
                    # "local": a new instance even where RAY_ADDRESS or a running `ray start` would be joined
                    ray.init(address="local", num_cpus=workers or os.cpu_count() or 1, _node_ip_address=LOOPBACK,
                             _temp_dir=temp, **options)
                else:
                    ray.init(address=address, **options)
            except (ConnectionError, RuntimeError, ValueError) as exc:
                raise field_error(SweepError, "--address", "address", address, f"cannot join the Ray cluster: "
                                  f"{' '.join(str(exc).split())[:200]}") from None
        yield ray
    finally:
        ray.shutdown()
        if temp is not None:
            shutil.rmtree(temp, ignore_errors=True)


LOOPBACK = "127.0.0.1"


@contextlib.contextmanager
def _ray_start(ray, local: bool) -> Iterator[None]:
    """Around ``ray.init``: this command's signal handlers stay (a first signal waits for the
    block's end, :func:`stick_mj.infra.interrupt.deferred`), Ray's are not installed or are undone; the
    processes Ray starts lead sessions of their own; a ``local`` instance's address stays the
    loopback one, which its servers then bind to (Ray turns 127.0.0.1 into this machine's
    address, and binds every interface for that): :func:`ray_cluster`."""
    from ray._private import services, utils

    class OwnSession(services.ConsolePopen):
        def __init__(self, *args, **kwargs):
            super().__init__(*args, start_new_session=True, **kwargs)

    handlers = {signum: signal.getsignal(signum) for signum in interrupt.SIGNALS}
    saved = services.ConsolePopen, services.resolve_ip_for_localhost, utils.set_sigterm_handler
    services.ConsolePopen, utils.set_sigterm_handler = OwnSession, lambda handler: None
    if local:
        services.resolve_ip_for_localhost = lambda host: host
    with interrupt.deferred():
        try:
            yield
        finally:
            services.ConsolePopen, services.resolve_ip_for_localhost, utils.set_sigterm_handler = saved
            for signum, handler in handlers.items():
                signal.signal(signum, handler)  # (the C++ core worker set its own beneath Python's)


def run_ray(jobs: Sequence[Job], on_row: OnRow, ray, max_retries: int = 3) -> None:
    """Run ``jobs`` as Ray tasks of one CPU each on the cluster of :func:`ray_cluster` (every
    node must have stick_mj installed: the same environment). At most two tasks per cluster
    CPU are in flight, so a sweep of 10^5 runs does not sit in Ray's queue as 10^5 objects.
    Ray starts a task again when its worker process or node dies (``max_retries``); after that
    its row is a failure row. In-flight tasks are cancelled when this stops early."""
    import ray.exceptions

    max_retries = check_retries(max_retries)
    inflight: dict = {}
    try:
        run = ray.remote(num_cpus=1, max_retries=max_retries, retry_exceptions=False)(run_or_fail)
        window = max(2, 2 * int(ray.cluster_resources().get("CPU", 1)))
        queue = iter(range(len(jobs)))
        while True:
            while len(inflight) < window:
                i = next(queue, None)
                if i is None:
                    break
                inflight[run.remote(jobs[i])] = i
            if not inflight:
                break
            interrupt.check()
            ready, _ = ray.wait(list(inflight), num_returns=1, timeout=0.5)
            for ref in ready:
                i = inflight.pop(ref)
                try:
                    row = ray.get(ref)
                except (ray.exceptions.WorkerCrashedError, ray.exceptions.NodeDiedError,
                        ray.exceptions.ObjectLostError, ray.exceptions.OwnerDiedError,
                        ray.exceptions.LocalRayletDiedError):
                    row = failure_row(jobs[i], died(max_retries + 1))
                on_row(i, row)
    finally:
        for ref in inflight:
            ray.cancel(ref, force=True)
