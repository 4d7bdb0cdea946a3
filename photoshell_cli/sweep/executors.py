"""Where members run: in this process, in a local process pool, or on a Dask cluster.

Every executor takes :class:`~.member.MemberTask` s, calls
:func:`~.member.run_member` for each (in a worker for the parallel ones), hands
each :class:`~.member.MemberResult` to ``on_result`` as it arrives, and
returns the results in task order; a task that was never started (the sweep
was stopped) gets ``status = "not run"``.

Numba: the parallel executors first run :func:`~.member.warm_up` once per
distinct set of energy terms, so the members that follow load the compiled
kernels from numba's on-disk cache (``NUMBA_CACHE_DIR``) instead of each
compiling them; the workers must share that folder (they do on one machine).

Stopping: the first Ctrl-C or SIGTERM stops the sweep. Members running in
this process or in a local worker stop after their current load step
(``status = "interrupted"``, continued by the next run of the sweep); members
not started are not started. A second Ctrl-C stops at once. Dask cannot
interrupt a running task: pending members are cancelled, running ones are
stopped with their cluster (a local one) and continue from their last saved
step next time.
"""

from __future__ import annotations

import os
import signal
import threading
import time
import uuid
from collections.abc import Callable, Sequence
from pathlib import Path

from .._signals import stop_flag
from ..errors import PhotoshellError
from ..output.layout import FAILED, INTERRUPTED
from .member import NOT_RUN, MemberResult, MemberTask, run_member, warm_up

OnResult = Callable[[MemberResult], None]
Log = Callable[[str], None]
POLL_SECONDS = 0.25

#: ``--scheduler`` values that start a dask-jobqueue cluster (configured in dask's config).
JOBQUEUE = {"slurm": "SLURMCluster", "pbs": "PBSCluster", "sge": "SGECluster",
            "lsf": "LSFCluster", "htcondor": "HTCondorCluster", "oar": "OARCluster",
            "moab": "MoabCluster"}


def _quiet(_: str) -> None:
    pass


def _not_run(task: MemberTask, reason: str = "not started (the sweep was stopped)") -> MemberResult:
    return MemberResult(task.index, task.folder, NOT_RUN, "", reason)


def _failed(task: MemberTask, reason: str) -> MemberResult:
    return MemberResult(task.index, task.folder, FAILED, "ran", reason)


def warm_cases(tasks: Sequence[MemberTask]) -> list:
    """One case per distinct :func:`..run.kernel_key` among ``tasks`` (what numba specialises on)."""
    from ..run import kernel_key

    seen: dict = {}
    for t in tasks:
        seen.setdefault(kernel_key(t.case), t.case)
    return list(seen.values())


def _warm_note(seconds: Sequence[float | None]) -> str:
    done = [s for s in seconds if s is not None]
    if len(done) < len(seconds):
        return "numba warm-up: a coarse copy of a member did not run; members compile for themselves"
    return f"numba warm-up: {sum(done):.1f} s (one coarse load step; members then load the cache)"


# ------------------------------------------------------------------- serial


def run_serial(tasks: Sequence[MemberTask], on_result: OnResult = _quiet,
               reporter_factory: Callable[[MemberTask], object] | None = None,
               log: Log = _quiet) -> list[MemberResult]:
    """One member after the other in this process (compiled kernels stay loaded)."""
    results: dict[int, MemberResult] = {}
    with stop_flag() as flag:
        for task in tasks:
            if flag["stop"]:
                break
            reporter = reporter_factory(task) if reporter_factory else None
            res = run_member(task, reporter)
            results[task.index] = res
            on_result(res)
            if res.status == INTERRUPTED:
                break
    return [results.get(t.index) or _not_run(t) for t in tasks]


# --------------------------------------------------------------- local pool


_STOP = None  # in a pool worker: the parent's stop event


def _worker_init(stop_event, threads: int) -> None:
    """Pool worker set-up: idle workers ignore Ctrl-C (the parent decides); set the MKL
    threads unless the user did; stop the running member when the parent says so."""
    global _STOP
    _STOP = stop_event
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    if threads and not any(v in os.environ for v in ("MKL_NUM_THREADS", "OMP_NUM_THREADS")):
        os.environ["MKL_NUM_THREADS"] = os.environ["OMP_NUM_THREADS"] = str(threads)
    threading.Thread(target=_watch, args=(stop_event,), daemon=True).start()


def _watch(stop_event) -> None:
    """Once the parent stops the sweep: SIGTERM to run_case's handler, repeated until the
    run is over (``interrupt_main`` does nothing while no Python handler is installed, so
    an idle worker is left alone)."""
    import _thread

    stop_event.wait()
    while True:
        _thread.interrupt_main(signal.SIGTERM)
        time.sleep(0.5)


def _pool_member(task: MemberTask) -> MemberResult:
    if _STOP is not None and _STOP.is_set():
        return _not_run(task)
    return run_member(task)


def run_local(tasks: Sequence[MemberTask], jobs: int, on_result: OnResult = _quiet,
              log: Log = _quiet, warm: bool = True) -> list[MemberResult]:
    """``jobs`` worker processes (started with ``spawn``: never ``fork`` a process whose
    numba or MKL threads may be running); each member in one of them."""
    import multiprocessing as mp
    from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
    from concurrent.futures.process import BrokenProcessPool

    ctx = mp.get_context("spawn")
    stop_event = ctx.Event()
    threads = max(1, (os.cpu_count() or 1) // max(jobs, 1))
    results: dict[int, MemberResult] = {}
    with ProcessPoolExecutor(max_workers=jobs, mp_context=ctx, initializer=_worker_init,
                             initargs=(stop_event, threads)) as pool, stop_flag() as flag:
        if warm and len(tasks) > 1:
            pending = {pool.submit(warm_up, case) for case in warm_cases(tasks)}
            seconds = []
            while pending and not flag["stop"]:
                done, pending = wait(pending, timeout=POLL_SECONDS)
                seconds += [None if f.exception() else f.result() for f in done]
            if flag["stop"]:
                stop_event.set()  # a warm-up step is a run too: stop it
            else:
                log(_warm_note(seconds))
        futures = {} if flag["stop"] else {
            pool.submit(_pool_member, t): t for t in tasks}
        pending = set(futures)
        while pending:
            done, pending = wait(pending, timeout=POLL_SECONDS, return_when=FIRST_COMPLETED)
            for f in done:
                task = futures[f]
                if f.cancelled():
                    continue
                exc = f.exception()
                if isinstance(exc, BrokenProcessPool):
                    res = _failed(task, "its worker process died (killed, or out of memory?); "
                                        "run the sweep again to continue it")
                elif exc is not None:
                    res = _failed(task, f"internal error: {type(exc).__name__}: {exc}")
                else:
                    res = f.result()
                results[task.index] = res
                on_result(res)
            if flag["stop"] and not stop_event.is_set():
                stop_event.set()
                for f in pending:
                    f.cancel()
                log(f"stopping ({flag['stop']}): running members stop after their current "
                    "step; the others are not started")
    return [results.get(t.index) or _not_run(t) for t in tasks]


# --------------------------------------------------------------------- dask


def _dask_client(scheduler: str, jobs: int | None, log: Log):
    """A distributed Client (and the cluster it started, or None)."""
    try:
        import distributed
    except ImportError:
        raise PhotoshellError(f"--scheduler {scheduler}: needs dask.distributed; install it with "
                              "pip install \"photoshell[dask]\"") from None
    if scheduler == "local":
        import logging

        n = jobs or os.cpu_count() or 1
        cluster = distributed.LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                                           dashboard_address=None, silence_logs=logging.ERROR)
        log(f"dask: started a local cluster of {n} worker processes")
        return distributed.Client(cluster), cluster
    if scheduler in JOBQUEUE:
        try:
            import dask_jobqueue
        except ImportError:
            raise PhotoshellError(f"--scheduler {scheduler}: needs dask-jobqueue; install it with "
                                  "pip install dask-jobqueue (see docs/guide/cluster.md)") from None
        cluster = getattr(dask_jobqueue, JOBQUEUE[scheduler])()  # configured by dask's config
        cluster.scale(jobs or 1)
        log(f"dask: asked {scheduler} for {jobs or 1} workers")
        return distributed.Client(cluster), cluster
    try:
        if scheduler.endswith(".json") and Path(scheduler).is_file():
            client = distributed.Client(scheduler_file=scheduler)
        else:  # the connect timeout is dask's distributed.comm.timeouts.connect (30 s)
            client = distributed.Client(scheduler)
    except (OSError, TimeoutError, ValueError) as exc:
        raise PhotoshellError(f"--scheduler {scheduler}: cannot connect to a dask scheduler "
                              f"there ({' '.join(str(exc).split())})") from None
    log(f"dask: connected to {scheduler}")
    return client, None


def run_dask(tasks: Sequence[MemberTask], scheduler: str, jobs: int | None = None,
             on_result: OnResult = _quiet, log: Log = _quiet,
             warm: bool = True) -> list[MemberResult]:
    """Each member a task of a Dask cluster: ``scheduler`` is an address
    (``tcp://host:8786``), a scheduler file (``*.json``), ``local`` (a LocalCluster of
    ``jobs`` processes) or a dask-jobqueue name (``slurm``, ``pbs``, ...)."""
    client, cluster = _dask_client(scheduler, jobs, log)
    tag = uuid.uuid4().hex[:8]
    results: dict[int, MemberResult] = {}
    try:
        with stop_flag() as flag:
            if warm and len(tasks) > 1:
                futures = [client.submit(warm_up, case, pure=False, key=f"photoshell-warm-{k}-{tag}")
                           for k, case in enumerate(warm_cases(tasks))]
                while not all(f.done() for f in futures) and not flag["stop"]:
                    time.sleep(POLL_SECONDS)
                if not flag["stop"]:
                    log(_warm_note([f.result() if f.status == "finished" else None for f in futures]))
            futures = {} if flag["stop"] else {
                client.submit(run_member, t, pure=False, key=f"photoshell-{t.folder}-{tag}"): t
                for t in tasks}
            pending = set(futures)
            while pending:
                done = {f for f in pending if f.done()}
                pending -= done
                for f in done:
                    task = futures[f]
                    if f.status == "cancelled":
                        continue
                    try:
                        res = f.result()
                    except Exception as exc:  # noqa: BLE001  (e.g. KilledWorker: report, go on)
                        res = _failed(task, f"dask: {type(exc).__name__}: {' '.join(str(exc).split())}")
                    results[task.index] = res
                    on_result(res)
                if flag["stop"] and pending:
                    client.cancel(list(pending))
                    log(f"stopping ({flag['stop']}): members not started are cancelled; running "
                        "ones continue from their last step next time")
                    break
                if pending:
                    time.sleep(POLL_SECONDS)
    finally:
        client.close()
        if cluster is not None:
            cluster.close()
    return [results.get(t.index) or _not_run(t) for t in tasks]
