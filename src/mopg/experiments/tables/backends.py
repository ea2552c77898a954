"""Execution backends of :func:`mopg.experiments.tables.run_many`: runs computed in-process
(:class:`_Inline`), in local worker processes that die with their driver (:class:`_Processes`),
or as Ray tasks (:class:`_Ray`); each computes a run with :func:`_compute` and returns its files
to the driver. :func:`_executor` picks one."""

from __future__ import annotations

import ctypes
import logging
import os
import signal
import sys
import threading
import time
from concurrent import futures
from concurrent.futures import ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from typing import Any

from mopg.experiments.runner import run_config, run_files


class RunsInterrupted(KeyboardInterrupt):
    """A reproduction stopped by Ctrl-C or a signal; every finished run stays in the cache."""


class WorkerDied(RuntimeError):
    """A worker process died (killed, or out of memory) while computing a run."""


def _compute(config: dict[str, Any]) -> dict[str, str]:
    """Run one configuration (in a worker, a Ray task or in-process); its run directory's files
    as ``name -> text``, which the driver writes into the cache."""
    return run_files(run_config(config))


# ------------------------------------------------------------------------------ backends
def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def _worker_init(driver: int) -> None:
    """Set up a local worker: Ctrl-C is the driver's to handle, and the worker dies with the
    driver — at once through ``PR_SET_PDEATHSIG`` on Linux, else within half a second through a
    thread watching the driver's pid."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    if sys.platform.startswith("linux"):
        try:
            ctypes.CDLL(None, use_errno=True).prctl(1, int(signal.SIGKILL), 0, 0, 0)  # PDEATHSIG
        except (OSError, AttributeError):
            pass
    parent = os.getppid()

    def watch() -> None:
        while True:
            if os.getppid() != parent or not _alive(driver):
                os._exit(1)
            time.sleep(0.5)

    threading.Thread(target=watch, name="mopg-driver-watch", daemon=True).start()


class _Inline:
    """Runs each task in this process when it is waited for (one worker)."""

    def __init__(self) -> None:
        self.limit = 1
        self._configs: dict[int, dict[str, Any]] = {}
        self._done: dict[int, dict[str, str]] = {}
        self._next = 0

    def submit(self, config: dict[str, Any]) -> int:
        self._next += 1
        self._configs[self._next] = config
        return self._next

    def wait(self, handles: list[Any], timeout: float | None) -> list[Any]:
        del timeout
        handle = handles[0]
        self._done[handle] = _compute(self._configs.pop(handle))
        return [handle]

    def result(self, handle: Any) -> dict[str, str]:
        return self._done.pop(handle)

    def close(self, handles: list[Any], abort: bool) -> None:
        del handles, abort


class _Processes:
    """Local worker processes that die with the driver (:func:`_worker_init`)."""

    def __init__(self, workers: int) -> None:
        self.limit = workers
        self._pool = ProcessPoolExecutor(
            max_workers=workers, initializer=_worker_init, initargs=(os.getpid(),)
        )

    def submit(self, config: dict[str, Any]) -> Any:
        return self._pool.submit(_compute, config)

    def wait(self, handles: list[Any], timeout: float | None) -> list[Any]:
        done, _ = futures.wait(handles, timeout=timeout, return_when=futures.FIRST_COMPLETED)
        return list(done)

    def result(self, handle: Any) -> dict[str, str]:
        try:
            return handle.result()
        except BrokenProcessPool:
            raise WorkerDied("a worker process died (killed, or out of memory)") from None

    def close(self, handles: list[Any], abort: bool) -> None:
        del handles
        if not abort:
            self._pool.shutdown(wait=True)
            return
        processes = list((getattr(self._pool, "_processes", None) or {}).values())
        for proc in processes:
            proc.kill()
        self._pool.shutdown(wait=False, cancel_futures=True)
        for proc in processes:
            proc.join(timeout=5)


class _Ray:
    """Ray tasks on a private local Ray, or on an existing cluster (``address``, or the
    ``RAY_ADDRESS`` environment variable); tasks return their files to the driver."""

    def __init__(self, workers: int | None, address: str | None) -> None:
        try:
            import ray  # deferred: ray is an optional extra
        except ModuleNotFoundError:
            raise ValueError("the ray backend needs Ray: pip install 'mopg[ray]'") from None
        self._ray = ray
        self._owned = False
        address = address or os.environ.get("RAY_ADDRESS") or None
        if not ray.is_initialized():
            try:
                quiet = {"log_to_driver": False, "logging_level": logging.WARNING}
                if address:
                    ray.init(address=address, **quiet)
                else:
                    ray.init(  # "local": a private Ray, never one found by `ray start`
                        address="local", num_cpus=workers or os.cpu_count() or 1,
                        include_dashboard=False, **quiet,
                    )  # fmt: skip
            except (ConnectionError, RuntimeError, ValueError) as exc:
                where = f"the Ray cluster at {address}" if address else "a local Ray"
                raise ValueError(f"cannot start or join {where}: {exc}") from None
            self._owned = True
        self._task = ray.remote(num_cpus=1)(_compute)
        cpus = int(ray.cluster_resources().get("CPU", 1))
        self.limit = workers or max(1, cpus)

    def submit(self, config: dict[str, Any]) -> Any:
        return self._task.remote(config)

    def wait(self, handles: list[Any], timeout: float | None) -> list[Any]:
        ready, _ = self._ray.wait(handles, num_returns=1, timeout=timeout)
        return list(ready)

    def result(self, handle: Any) -> dict[str, str]:
        from ray.exceptions import RayTaskError  # deferred: ray is an optional extra

        try:
            return self._ray.get(handle)
        except RayTaskError as exc:
            cause = getattr(exc, "cause", None)
            if isinstance(cause, Exception):
                raise cause from None
            raise

    def close(self, handles: list[Any], abort: bool) -> None:
        if abort:
            for handle in handles:
                try:
                    self._ray.cancel(handle, force=True)
                except Exception:  # a task that has already finished
                    pass
        if self._owned:
            self._ray.shutdown()


def _executor(backend: str, workers: int | None, address: str | None) -> Any:
    if backend == "ray":
        return _Ray(workers, address)
    if backend != "local":
        raise ValueError(f"unknown backend {backend!r}; expected 'local' or 'ray'")
    if address:
        raise ValueError("--address applies to --backend ray only")
    n = workers or os.cpu_count() or 1
    return _Inline() if n <= 1 else _Processes(n)
