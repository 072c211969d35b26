"""Where the cases of a sweep run: a local process pool, or Ray.

Both call the same worker, :func:`twin.app.sweep.run_case`, with at most ``workers`` cases in
flight, and yield each case's row as it finishes (in finishing order). A worker that dies (a
crash in native code, the OOM killer) costs the cases it was running, which are recorded as
failed; the others go on (the local engine starts a fresh pool).

* ``local``: :class:`concurrent.futures.ProcessPoolExecutor` with the *spawn* start method
  (MuJoCo's EGL contexts and ``fork`` do not mix; spawn starts each worker as a new interpreter).
  Workers start with :func:`twin.app.sweep.worker_environment` (one llvmpipe / OpenMP thread,
  ``MUJOCO_GL=egl``), ignore Ctrl-C (the sweep stops them), and on Linux die with the sweep
  (``PR_SET_PDEATHSIG``), so a killed sweep leaves no worker writing into its folder.
* ``ray``: the same function as a Ray task (``num_cpus=1``, no retries) on the cluster at
  ``address``, or on a local one started for the sweep when no address is given (``workers``
  CPUs). The environment reaches the workers through Ray's ``runtime_env``. Every node must see
  the sweep folder (a shared file system) and have catheter-twin installed.
"""

from __future__ import annotations

import contextlib
import multiprocessing
import os
import signal
import sys
from collections import deque
from collections.abc import Callable, Iterator, Mapping, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from typing import Any

from twin.app.sweep_worker import Job, failed_row, run_case, worker_environment
from twin.errors import InvalidInput

__all__ = [
    "ENGINES",
    "RAY_MISSING",
    "default_workers",
    "import_ray",
    "check_engine",
    "run_jobs",
    "local_jobs",
    "ray_jobs",
]

ENGINES = ("local", "ray")

RAY_MISSING = (
    "--engine ray needs Ray: pip install 'catheter-twin[ray]' (or: pip install 'ray>=2.9')"
)


def default_workers() -> int:
    """One run per core this process may use."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not Linux
        return max(1, os.cpu_count() or 1)


def import_ray() -> Any:
    """The ``ray`` module, or :class:`InvalidInput` saying how to install it."""
    try:
        import ray
    except ImportError:
        raise InvalidInput(RAY_MISSING) from None
    return ray


def run_jobs(
    jobs: Sequence[Job],
    *,
    engine: str = "local",
    workers: int | None = None,
    address: str | None = None,
) -> Iterator[dict[str, Any]]:
    """The rows of ``jobs`` as they finish, on ``engine``.

    Raises:
        InvalidInput: as :func:`check_engine`.
    """
    check_engine(engine, workers, address)
    if engine == "local":
        return local_jobs(jobs, workers or default_workers())
    return ray_jobs(jobs, workers, address)


def check_engine(engine: str, workers: int | None, address: str | None) -> None:
    """Refuse an engine choice that cannot run, before anything is written.

    Raises:
        InvalidInput: an unknown engine, ``workers`` < 1, an address for the local engine, or
            Ray not installed.
    """
    if engine not in ENGINES:
        raise InvalidInput(f"--engine {engine!r}; expected one of {', '.join(ENGINES)}")
    if workers is not None and workers < 1:
        raise InvalidInput(f"--workers {workers}: at least 1")
    if engine == "local" and address is not None:
        raise InvalidInput("--address goes with --engine ray")
    if engine == "ray":
        import_ray()


@contextlib.contextmanager
def _environ(env: Mapping[str, str]) -> Iterator[None]:
    """``env`` set in this process inside the block (spawned workers inherit it)."""
    saved = {k: os.environ.get(k) for k in env}
    os.environ.update(env)
    try:
        yield
    finally:
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


def _init_worker(parent_pid: int) -> None:
    """Pool initializer: Ctrl-C is the sweep's to handle; die with the sweep (Linux)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    if sys.platform.startswith("linux"):
        with contextlib.suppress(OSError, AttributeError):
            import ctypes

            libc = ctypes.CDLL(None, use_errno=True)
            libc.prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG
    if os.getppid() != parent_pid:  # the sweep died before the line above
        os._exit(1)


def _stop(pool: ProcessPoolExecutor) -> None:
    """Cancel what has not started and end the workers now (their cases are redone)."""
    pool.shutdown(wait=False, cancel_futures=True)
    processes = getattr(pool, "_processes", None) or {}
    for process in list(processes.values()):
        with contextlib.suppress(Exception):
            process.terminate()
    for process in list(processes.values()):
        with contextlib.suppress(Exception):
            process.join(5)


def local_jobs(
    jobs: Sequence[Job], workers: int, fn: Callable[[Job], dict[str, Any]] = run_case
) -> Iterator[dict[str, Any]]:
    """The rows of ``fn(job)`` (a module-level function) for ``jobs``, from a spawn process
    pool of ``workers`` processes."""
    pending = deque(jobs)
    context = multiprocessing.get_context("spawn")
    with _environ(worker_environment()):
        while pending:
            pool = ProcessPoolExecutor(
                max_workers=min(workers, len(pending)),
                mp_context=context,
                initializer=_init_worker,
                initargs=(os.getpid(),),
            )
            running: dict[Future[dict[str, Any]], Job] = {}
            broken = False
            clean = False
            try:
                while (pending and not broken) or running:
                    while pending and not broken and len(running) < workers:
                        job = pending.popleft()
                        running[pool.submit(fn, job)] = job
                    done, _ = wait(running, return_when=FIRST_COMPLETED)
                    for future in done:
                        job = running.pop(future)
                        try:
                            yield future.result()
                        except BrokenProcessPool:
                            broken = True
                            yield failed_row(
                                job,
                                "the worker process died (a crash in this case or in one "
                                "running beside it); a rerun of the sweep retries it",
                            )
                        except Exception as exc:  # e.g. a row that could not be pickled
                            yield failed_row(job, f"{type(exc).__name__}: {exc}")
                clean = True
            finally:
                if clean:
                    pool.shutdown(wait=True)
                else:
                    _stop(pool)


def ray_jobs(
    jobs: Sequence[Job],
    workers: int | None,
    address: str | None,
    fn: Callable[[Job], dict[str, Any]] = run_case,
) -> Iterator[dict[str, Any]]:
    """The rows of ``fn(job)`` for ``jobs`` as Ray tasks (``address``: a running cluster; None:
    start a local one, stopped at the end)."""
    ray = import_ray()
    started = False
    if not ray.is_initialized():
        options: dict[str, Any] = {
            "address": address,
            "runtime_env": {"env_vars": worker_environment()},
            "include_dashboard": False,
            "log_to_driver": False,
            "configure_logging": False,
        }
        if address is None:
            options["num_cpus"] = workers or default_workers()
        ray.init(**options)
        started = True
    running: dict[Any, Job] = {}
    try:
        task = ray.remote(num_cpus=1, max_retries=0)(fn)
        limit = workers or max(1, int(ray.cluster_resources().get("CPU", 1)))
        pending = deque(jobs)
        while pending or running:
            while pending and len(running) < limit:
                job = pending.popleft()
                running[task.remote(job)] = job
            ready, _ = ray.wait(list(running), num_returns=1)
            for ref in ready:
                job = running.pop(ref)
                try:
                    yield ray.get(ref)
                except Exception as exc:  # the worker died, or Ray lost the task
                    yield failed_row(job, f"Ray task failed: {type(exc).__name__}: {exc}")
    finally:
        for ref in running:
            with contextlib.suppress(Exception):
                ray.cancel(ref, force=True)
        if started:
            ray.shutdown()
