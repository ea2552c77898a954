"""The paper's tables as data: lists of run configurations plus a formatter (docs/methods.md §13).

``reproduce("table1")`` runs every cell (each seed a separate run), in parallel local processes
or on Ray, caches each finished run on disk (keyed by a hash of its full configuration) so an
interrupted reproduction resumes, and formats mean ± std beside the paper's numbers. A run is
fully determined by its configuration and seed, so the numbers do not depend on the backend or
the number of workers.

The cache (:func:`run_many`): each entry ``CACHE/KEY/`` is written whole by this process from the
files a worker returns, with a manifest of sizes and SHA-256 (:mod:`mopg.io`), so it is complete
or absent; an entry failing :func:`read_entry` is recomputed with one warning; a lock per entry
lets concurrent reproductions share a cache and compute each run once. Local workers die with
their driver; Ctrl-C stops them and raises :class:`RunsInterrupted`.
"""

from __future__ import annotations

import ctypes
import functools
import hashlib
import json
import logging
import os
import signal
import sys
import threading
import time
from collections.abc import Callable, Sequence
from concurrent import futures
from concurrent.futures import ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from mopg.experiments.configs import apply_sets, default_config
from mopg.io import (
    OutputError,
    check_manifest,
    check_output_directory,
    remove_stale_temporaries,
    to_json,
    write_directory_atomically,
    write_files_atomically,
)

try:
    import fcntl
except ImportError:  # pragma: no cover - Windows: no entry locks
    fcntl = None  # type: ignore[assignment]


@dataclass(frozen=True)
class Cell:
    """One row of a paper table: an algorithm on a domain in a setting, over ``seeds`` runs."""

    label: str
    domain: str
    algorithm: str
    setting: str
    seeds: int
    paper: dict[str, str]
    sets: tuple[str, ...] = ()
    #: when set, the cell is not run and this is printed instead (e.g. an impossible setting)
    skip: str = ""
    #: a reference row (e.g. the policy-class limit): its ``seeds`` runs whatever ``--seeds`` says
    reference: bool = False


def _t1(alg: str, setting: str, q: int, paper: dict[str, str]) -> Cell:
    seeds = 1 if setting == "exact" else 10
    short = "ex." if setting == "exact" else "apx."
    return Cell(f"{alg.upper()} {short} {q}-obj", f"lqg{q}", alg, setting, seeds, paper)


def _t2(alg: str, q: int, loss: str, iterations: str = "-", solutions: str = "-") -> Cell:
    paper = {"loss": loss, "iterations": iterations, "solutions": solutions}
    return Cell(f"{alg.upper()} {q}-obj", f"dam{q}", alg, "sampled", 10, paper)


#: Table III (paper §VI-C): sampled PMGA on the 2-objective LQG until the loss against the exact
#: weighted-sum front is below 5e-4, at most 1,000 iterations; one of #t (random points per
#: iteration), #episodes, #steps varied, the other two at 30. Preset chosen on seeds 100-102:
#: Monte-Carlo points, constant unit steps α = 0.1 (docs/methods.md §13).
_T3_VALUES = (1, 5, 10, 20, 30, 40, 50)
_T3_SETS = ("integration=monte_carlo", "quadrature=", "alpha=0.1", "alpha_decay=0",
            "target_loss=5e-4", "iterations=1000")  # fmt: skip
_T3_PAPER = {
    "#t": (("390.6 ± 50.0", "3.5 ± 0.5"), ("307.8 ± 37.9", "13.9 ± 1.7"),
           ("221.3 ± 32.9", "19.9 ± 3.0"), ("158.8 ± 9.4", "28.6 ± 1.7"),
           ("157.0 ± 20.4", "42.4 ± 5.5"), ("149.2 ± 21.9", "53.7 ± 7.9"),
           ("111.5 ± 9.7", "50.2 ± 4.4")),
    "#episodes": (("⊥", "⊥"),) * 4 + (("127.6 ± 11.0", "34.5 ± 3.0"), ("71.0 ± 4.5", "25.6 ± 1.6"),
                                      ("68.4 ± 5.0", "30.8 ± 2.2")),
    "#steps": (("⊥", "⊥"), ("155.2 ± 17.0", "7.0 ± 0.8"), ("185.9 ± 17.4", "16.7 ± 1.6"),
               ("135.3 ± 13.0", "24.4 ± 2.3"), ("139.1 ± 6.1", "37.6 ± 1.6"),
               ("157.2 ± 11.3", "56.6 ± 4.1"), ("162.5 ± 18.9", "73.1 ± 8.5")),
}  # fmt: skip
_T3_KEYS = {"#t": "n_points", "#episodes": "episodes", "#steps": "algorithm.horizon"}


def _t3(row: str, i: int, value: int, extra: tuple[str, ...] = (), prefix: str = "") -> Cell:
    sizes = {"n_points": 30, "episodes": 30, "algorithm.horizon": 30, _T3_KEYS[row]: value}
    paper = _T3_PAPER[row][i] if not prefix else ("-", "-")
    skip = "not run: the estimators need ≥ 2 episodes" if sizes["episodes"] < 2 else ""
    return Cell(
        f"{prefix}{row} = {value}", "lqg2", "pmga", "sampled", 10,
        {"iterations": paper[0], "samples": paper[1]},
        (*_T3_SETS, *extra, *(f"{k}={v}" for k, v in sizes.items())), skip,
    )  # fmt: skip


def _table3() -> list[Cell]:
    cells = [_t3(row, i, v) for row in _T3_PAPER for i, v in enumerate(_T3_VALUES)]
    reuse = ("reuse=importance", "reuse_iterations=6")
    # (#t ≤ 20: the weights cost O(#t² · #episodes · #steps · reuse_iterations) per iteration)
    cells += [_t3("#t", i, v, reuse, "reuse, ") for i, v in enumerate(_T3_VALUES) if v <= 20]
    cells.append(Cell(
        "reuse, preset (10 trapezoid nodes × 5 episodes × 50 steps)", "lqg2", "pmga", "sampled",
        10, {"iterations": "-", "samples": "-"}, ("reuse=importance", "target_loss=5e-4",
                                                  "iterations=1000"),
    ))  # fmt: skip
    return cells


TABLES: dict[str, list[Cell]] = {
    "table1": [
        _t1("ra", "exact", 2, {"loss": "1.9888e-4", "iterations": "2,081", "solutions": "101"}),
        _t1("pfa", "exact", 2, {"loss": "5.6975e-5", "iterations": "288", "solutions": "161"}),
        _t1(
            "ra",
            "sampled",
            2,
            {"loss": "1.9868e-4 ± 3.75e-5", "iterations": "1,654 ± 125", "solutions": "94.6 ± 3.0"},
        ),
        _t1(
            "pfa",
            "sampled",
            2,
            {"loss": "1.0202e-4 ± 2.61e-5", "iterations": "637 ± 56", "solutions": "406.3 ± 39.4"},
        ),
        _t1("ra", "exact", 3, {"loss": "1.6921e-4", "iterations": "3,840", "solutions": "989"}),
        _t1("pfa", "exact", 3, {"loss": "4.0863e-4", "iterations": "2,317", "solutions": "943"}),
        _t1("ra", "sampled", 3, {"loss": "(not reported)", "iterations": "-", "solutions": "-"}),
        _t1(
            "pfa",
            "sampled",
            3,
            {
                "loss": "2.6447e-4 ± 3.15e-5",
                "iterations": "6,664 ± 140",
                "solutions": "2,302 ± 180",
            },
        ),
        _t1("pmga", "exact", 2, {"loss": "4.2515e-4", "iterations": "46", "solutions": "∞"}),
        _t1("pmga", "sampled", 2, {"loss": "1.3178e-4 ± 7.92e-5", "iterations": "141",
                                   "solutions": "∞"}),
        _t1("pmga", "exact", 3, {"loss": "0.0045", "iterations": "141", "solutions": "∞"}),
        _t1("pmga", "sampled", 3, {"loss": "5.2849e-4 ± 3.39e-4", "iterations": "151",
                                   "solutions": "∞"}),
    ],
    "table2": [
        _t2("ra", 2, "0.1315 ± 0.0047", "974.5 ± 42.7", "12.1 ± 0.6"),
        _t2("pfa", 2, "0.1013 ± 0.0069", "347.5 ± 46.2", "55.1 ± 2.8"),
        _t2("ra", 3, "0.0218 ± 0.0010", "2,441 ± 125.9", "64.3 ± 0.4"),
        _t2("pfa", 3, "0.0224 ± 0.0018", "2,096 ± 330.2", "1126.7 ± 101.2"),
        _t2("mofqi", 2, "0.1870 ± 0.0090"),
        _t2("fqi", 2, "0.1910 ± 0.0100"),
        _t2("mofqi", 3, "0.0540 ± 0.0061"),
        _t2("fqi", 3, "0.0292 ± 0.0010"),
        _t2("pmga", 2, "0.0826 ± 0.0010", "401", "∞"),
        _t2("pmga", 3, "0.0216 ± 0.0005", "81", "∞"),
        *(Cell(f"policy-class limit {q}-obj", f"dam{q}", "limit", "sampled", 1,
               {"loss": "-", "iterations": "-", "solutions": "-"}, reference=True)
          for q in (2, 3)),
    ],
    "table3": _table3(),
}  # fmt: skip


def _selects(text: str, cell: Cell, table: str) -> bool:
    """``--only TEXT``: the cells whose label contains ``TEXT`` (any case); a ``TEXT`` that is a
    whole label of the table selects that cell alone ("FQI 3-obj" is not "MOFQI 3-obj")."""
    t = text.lower()
    if any(t == c.label.lower() for c in TABLES[table]):
        return t == cell.label.lower()
    return t in cell.label.lower()


def cell_configs(cell: Cell, seeds: int | None = None) -> list[dict[str, Any]]:
    if cell.skip:
        return []
    n = cell.seeds if seeds is None or cell.setting == "exact" or cell.reference else seeds
    out = []
    for seed in range(n):
        cfg = default_config(cell.domain, cell.algorithm, cell.setting, seed=seed)
        out.append(apply_sets(cfg, list(cell.sets)))
    return out


def config_key(config: dict[str, Any]) -> str:
    """A stable hash of a full configuration (the cache key of its run)."""
    text = json.dumps(config, sort_keys=True, default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


# ------------------------------------------------------------------------------ the run cache
#: Files every cache entry holds (besides its manifest; PMGA runs add manifold.json).
ENTRY_FILES = ("result.json", "front.csv")
_SUMMARY_KEYS = (
    "seed",
    "loss",
    "iterations",
    "solutions",
    "samples",
    "hypervolume",
    "wall_seconds",
)


class RunsInterrupted(KeyboardInterrupt):
    """A reproduction stopped by Ctrl-C or a signal; every finished run stays in the cache."""


class WorkerDied(RuntimeError):
    """A worker process died (killed, or out of memory) while computing a run."""


def _stderr(line: str) -> None:
    print(line, file=sys.stderr, flush=True)


def read_entry(
    run_dir: str | os.PathLike[str], key: str
) -> tuple[dict[str, Any] | None, str | None]:
    """The summary of the complete cache entry ``run_dir`` of configuration ``key``.

    ``(summary, None)`` when its manifest checks (every file with its size and SHA-256), its
    ``result.json`` is a summary and its configuration hashes to ``key``; ``(None, None)`` when
    there is no entry; ``(None, why)`` when the entry is incomplete, corrupt or foreign. A run
    measured against an earlier reference front is measured again against the current one
    (:func:`_rescored`), or is stale if its algorithm used the reference itself.
    """
    d = Path(run_dir)
    if not (d.exists() or d.is_symlink()):
        return None, None
    if not d.is_dir():
        return None, "it is not a directory"
    why = check_manifest(d, required=ENTRY_FILES)
    if why:
        return None, why
    try:
        summary = json.loads((d / "result.json").read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:
        return None, f"its result.json cannot be read ({' '.join(str(exc).split())})"
    if not isinstance(summary, dict) or any(k not in summary for k in (*_SUMMARY_KEYS, "config")):
        return None, "its result.json is not a run summary"
    if not isinstance(summary["config"], dict) or config_key(summary["config"]) != key:
        return None, "it holds the run of another configuration"
    if summary.get("loss") is None:  # measured against no reference (e.g. a gym domain)
        return summary, None
    try:
        current = _rescored(summary, d)
    except (ValueError, OSError, ImportError) as exc:
        return None, f"it cannot be measured against the current reference ({exc})"
    if current is None:
        return None, "its algorithm used an earlier reference front"
    return current, None


def _rescored(summary: dict[str, Any], run_dir: Path) -> dict[str, Any] | None:
    """A cached run's summary measured against the current reference front
    (:func:`mopg.experiments.runner.rescore`; in memory, the entry is left as it was written),
    or ``None`` when the run is stale: its algorithm used an earlier reference itself
    (:data:`REFERENCE_ALGORITHMS`). One domain per configuration, so each reference is loaded
    once per reproduction."""
    from mopg.experiments.runner import reference_changed, rescore
    from mopg.plotting import load_run

    domain = _reference_domain(json.dumps(summary["config"]["domain"], sort_keys=True))
    if not reference_changed(summary, domain):
        return summary
    if summary.get("algorithm") in REFERENCE_ALGORITHMS:
        return None
    return rescore(summary, load_run(run_dir).J, domain)


#: algorithms whose output depends on the reference front (the policy-class limit optimises
#: each SDP weight on the reference's objective ranges): rerun, not rescored, when it changes
REFERENCE_ALGORITHMS = frozenset({"limit"})


@functools.lru_cache(maxsize=64)
def _reference_domain(domain_config: str) -> Any:
    from mopg.experiments.configs import build_domain

    return build_domain({"domain": json.loads(domain_config)})


class _EntryLock:
    """An exclusive ``fcntl`` lock on one cache entry (``CACHE/.KEY.lock``), so concurrent
    reproductions sharing a cache compute each run once; the kernel drops it when its holder
    dies. Without ``fcntl`` (Windows) it always succeeds."""

    def __init__(self, cache: Path, key: str) -> None:
        self.path = cache / f".{key}.lock"
        self.fd: int | None = None

    def acquire(self) -> bool:
        if fcntl is None:
            return True
        fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o666)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            os.close(fd)
            return False
        self.fd = fd
        return True

    def release(self) -> None:
        if self.fd is not None:
            os.close(self.fd)  # closing the descriptor drops the lock
            self.fd = None


def _compute(config: dict[str, Any]) -> dict[str, str]:
    """Run one configuration (in a worker, a Ray task or in-process); its run directory's files
    as ``name -> text``, which the driver writes into the cache."""
    from mopg.experiments.runner import run_config, run_files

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
            import ray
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
        from ray.exceptions import RayTaskError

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


class Progress:
    """Progress of :func:`run_many` on a stream (stderr by default): a ``tqdm`` bar on a terminal
    (runs done / total, elapsed, ETA), one plain line per finished run otherwise, nothing but
    warnings when ``quiet``. Pass it as ``progress=``; :meth:`close` it at the end."""

    def __init__(
        self, *, quiet: bool = False, bar: bool | None = None, stream: Any = None, desc: str = ""
    ) -> None:
        self.stream = sys.stderr if stream is None else stream
        self.quiet = quiet
        isatty = getattr(self.stream, "isatty", None)
        self.use_bar = (bool(isatty and isatty()) if bar is None else bar) and not quiet
        self.desc = desc
        self._bar: Any = None

    def start(self, total: int, cached: int) -> None:
        """``total`` runs, of which ``cached`` were found in the cache."""
        if self.quiet:
            return
        if self.use_bar:
            import tqdm

            tqdm.tqdm.monitor_interval = 0  # no monitor thread (worker processes are forked)
            self._bar = tqdm.tqdm(
                total=total, initial=cached, unit="run", desc=self.desc or None,
                file=self.stream, dynamic_ncols=True, smoothing=0.0,
            )  # fmt: skip
        elif cached:
            self.write(f"  {cached} of {total} runs already in the cache")

    def __call__(self, summary: dict[str, Any]) -> None:
        if self.quiet:
            return
        if self._bar is not None:
            self._bar.set_postfix_str(_describe(summary), refresh=False)
            self._bar.update(1)
            return
        self.write(f"  done {_describe(summary)}, {summary['wall_seconds']:.1f} s")

    def write(self, line: str) -> None:
        """One line on the stream, above the bar when there is one."""
        if self._bar is not None:
            self._bar.write(line, file=self.stream)
        else:
            print(line, file=self.stream, flush=True)

    def close(self) -> None:
        if self._bar is not None:
            self._bar.close()
            self._bar = None


def _describe(summary: dict[str, Any]) -> str:
    loss = summary.get("loss")
    loss_text = "n/a" if loss is None else f"{loss:.4e}"
    return (
        f"{summary.get('domain')} {summary.get('algorithm')} {summary.get('setting')} "
        f"seed {summary.get('seed')}: loss {loss_text}"
    )


def _executor(backend: str, workers: int | None, address: str | None) -> Any:
    if backend == "ray":
        return _Ray(workers, address)
    if backend != "local":
        raise ValueError(f"unknown backend {backend!r}; expected 'local' or 'ray'")
    if address:
        raise ValueError("--address applies to --backend ray only")
    n = workers or os.cpu_count() or 1
    return _Inline() if n <= 1 else _Processes(n)


def run_many(
    configs: Sequence[dict[str, Any]],
    *,
    cache_dir: str | os.PathLike[str],
    workers: int | None = 1,
    backend: str = "local",
    address: str | None = None,
    progress: Callable[[dict[str, Any]], None] | None = None,
) -> list[dict[str, Any]]:
    """Run configurations, each once, through the cache ``cache_dir`` and return their summaries
    in the order of ``configs``, whatever the backend and the number of workers.

    A run found complete in the cache (:func:`read_entry`) is not recomputed; an incomplete,
    corrupt or foreign entry is recomputed with one warning line naming it. Each run is computed
    under a lock of its entry, so concurrent reproductions sharing a cache compute it once. Runs
    are computed in-process (``workers=1``), in local worker processes that die with this one, or
    as Ray tasks (``backend="ray"``; ``address`` or ``RAY_ADDRESS`` joins an existing cluster);
    workers return their files and this process writes each entry whole
    (:func:`mopg.io.write_directory_atomically`), so no shared file system is needed.

    ``progress(summary)`` is called as each run finishes; when ``progress`` also has
    ``start(total, cached)`` it is called once before, and ``write(line)`` is used for warnings.
    Ctrl-C (``KeyboardInterrupt``) stops the workers and raises :class:`RunsInterrupted`.
    """
    cache = Path(cache_dir)
    try:
        cache.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OutputError(f"cannot write the cache {cache}: {exc.strerror}") from None
    remove_stale_temporaries(cache)
    write = getattr(progress, "write", None) or _stderr
    keys = [config_key(c) for c in configs]
    first: dict[str, dict[str, Any]] = {}  # one run per key, in the order of configs
    for k, c in zip(keys, configs, strict=True):
        first.setdefault(k, c)
    summaries: dict[str, dict[str, Any]] = {}
    for k in first:
        summary, _ = read_entry(cache / k, k)
        if summary is not None:
            summaries[k] = summary
    start = getattr(progress, "start", None)
    if start is not None:
        start(len(first), len(summaries))
    pending = [k for k in first if k not in summaries]
    if pending:
        _schedule(pending, first, summaries, cache, _executor(backend, workers, address),
                  progress, write)  # fmt: skip
    return [summaries[k] for k in keys]


def _schedule(
    pending: list[str],
    configs: dict[str, dict[str, Any]],
    summaries: dict[str, dict[str, Any]],
    cache: Path,
    executor: Any,
    progress: Callable[[dict[str, Any]], None] | None,
    write: Callable[[str], None],
) -> None:
    """Compute the ``pending`` keys (:func:`run_many`): lock an entry, check it again, dispatch
    it, write it when its files come back; entries another process holds are waited for."""
    total = len(configs)
    running: dict[Any, tuple[str, _EntryLock]] = {}
    told_waiting = False
    aborted = True
    try:
        while pending or running:
            for k in list(pending):
                if len(running) >= executor.limit:
                    break
                lock = _EntryLock(cache, k)
                if not lock.acquire():
                    continue  # another process computes it: come back later
                pending.remove(k)
                summary, why = read_entry(cache / k, k)
                if summary is None:
                    if why:
                        write(f"mopg: warning: cache entry {cache / k} is not usable ({why}); "
                              "recomputing it")  # fmt: skip
                    remove_stale_temporaries(cache, k)
                    running[executor.submit(configs[k])] = (k, lock)
                    continue
                lock.release()
                summaries[k] = summary
                if progress:
                    progress(summary)
            if not running:
                if pending and not told_waiting and progress and not getattr(progress, "quiet", 0):
                    told_waiting = True
                    write(f"  waiting for {len(pending)} run(s) that another mopg process is "
                          f"computing in {cache}")  # fmt: skip
                time.sleep(0.2)
                continue
            for handle in executor.wait(list(running), 0.5 if pending else None):
                k, lock = running.pop(handle)
                try:
                    files = executor.result(handle)
                    if (cache / k).is_symlink() or (cache / k).is_file():
                        (cache / k).unlink()  # junk where the entry goes (read_entry warned)
                    write_directory_atomically(cache / k, files)
                finally:
                    lock.release()
                summaries[k] = json.loads(files["result.json"])
                if progress:
                    progress(summaries[k])
        aborted = False
    except KeyboardInterrupt:
        raise RunsInterrupted(
            f"interrupted: {len(summaries)} of {total} runs finished (cached in {cache}); run "
            "the same command again to resume"
        ) from None
    finally:
        executor.close(list(running), abort=aborted)
        for _, lock in running.values():
            lock.release()


def _fmt(values: Sequence[float], kind: str) -> str:
    x = np.asarray([v for v in values if v is not None], dtype=float)
    if x.size == 0:
        return "-"
    if kind == "loss":
        return f"{x.mean():.4e}" if x.size == 1 else f"{x.mean():.4e} ± {x.std(ddof=1):.2e}"
    return f"{x.mean():,.1f}" if x.size == 1 else f"{x.mean():,.1f} ± {x.std(ddof=1):,.1f}"


def format_table(cells: Sequence[Cell], summaries: Sequence[Sequence[dict[str, Any]]]) -> str:
    """Markdown: ours (mean ± sample std over seeds) beside the paper's values."""
    lines = [
        "| cell | seeds | loss (mopg) | loss (paper) | iterations (mopg) | iterations (paper) "
        "| solutions (mopg) | solutions (paper) | samples (mopg) | wall s / run |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for cell, runs in zip(cells, summaries, strict=True):

        def get(key: str, runs: Sequence[dict[str, Any]] = runs) -> list[Any]:
            return [r[key] for r in runs]

        lines.append(
            f"| {cell.label} | {len(runs)} | {_fmt(get('loss'), 'loss')} | {cell.paper['loss']} "
            f"| {_fmt(get('iterations'), 'n')} | {cell.paper['iterations']} "
            f"| {_fmt(get('solutions'), 'n')} | {cell.paper['solutions']} "
            f"| {_fmt(get('samples'), 'n')} | {np.mean(get('wall_seconds')):.1f} |"
        )
    return "\n".join(lines)


def _samples_e5(values: Sequence[float]) -> str:
    x = np.asarray(values, dtype=float) / 1e5
    if x.size == 0:
        return "⊥"
    return f"{x.mean():.2f}" if x.size == 1 else f"{x.mean():.2f} ± {x.std(ddof=1):.2f}"


def format_table3(cells: Sequence[Cell], summaries: Sequence[Sequence[dict[str, Any]]]) -> str:
    """Markdown of Table III: iterations and samples (×10⁵) to reach the target loss, mean ±
    sample std over the runs that reached it, beside the paper's; ``⊥`` when no run did."""
    lines = [
        "| cell | reached | iterations (mopg) | iterations (paper) | samples ×10⁵ (mopg) "
        "| samples ×10⁵ (paper) | final loss (mopg) | wall s / run |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for cell, runs in zip(cells, summaries, strict=True):
        if cell.skip:
            lines.append(f"| {cell.label} | - | ⊥ ({cell.skip}) | {cell.paper['iterations']} "
                         f"| ⊥ | {cell.paper['samples']} | - | - |")  # fmt: skip
            continue
        hit = [r for r in runs if r.get("reached_target")]
        its = _fmt([r["iterations_to_target"] for r in hit], "n") if hit else "⊥"
        lines.append(
            f"| {cell.label} | {len(hit)}/{len(runs)} | {its} | {cell.paper['iterations']} "
            f"| {_samples_e5([r['samples_to_target'] for r in hit])} | {cell.paper['samples']} "
            f"| {_fmt([r['loss'] for r in runs], 'loss')} "
            f"| {np.mean([r['wall_seconds'] for r in runs]) if runs else 0.0:.1f} |"
        )
    return "\n".join(lines)


def reproduce(
    table: str,
    *,
    out_dir: str | os.PathLike[str] = "runs",
    workers: int | None = 1,
    seeds: int | None = None,
    only: Sequence[str] = (),
    backend: str = "local",
    address: str | None = None,
    progress: Callable[[dict[str, Any]], None] | None = None,
) -> str:
    """Run (or resume) a paper table (docs/methods.md §13) and return it as markdown; also
    written to ``out_dir/TABLE.md`` and ``out_dir/TABLE.json``; runs as in :func:`run_many`.

    ``out_dir`` is checked before any run starts (a file, a read-only or an impossible location
    is refused with one line)."""
    if table not in TABLES:
        raise ValueError(f"unknown table {table!r}; valid tables: {', '.join(TABLES)}")
    cells = [c for c in TABLES[table] if not only or any(_selects(o, c, table) for o in only)]
    if not cells:
        labels = "; ".join(c.label for c in TABLES[table])
        raise ValueError(f"--only matches no cell of {table}; cells: {labels}")
    groups = [cell_configs(c, seeds) for c in cells]
    flat = [cfg for g in groups for cfg in g]
    check_output_directory(out_dir, whole=False)
    results = run_many(
        flat, cache_dir=Path(out_dir) / "cache", workers=workers, backend=backend,
        address=address, progress=progress,
    )  # fmt: skip
    summaries, i = [], 0
    for g in groups:
        summaries.append(results[i : i + len(g)])
        i += len(g)
    text = (format_table3 if table == "table3" else format_table)(cells, summaries)
    keys = ("seed", "loss", "iterations", "solutions", "samples", "hypervolume", "wall_seconds",
            "reached_target", "iterations_to_target", "samples_to_target")  # fmt: skip
    slim = [
        {"cell": c.label, "paper": c.paper,
         "runs": [{k: r.get(k) for k in keys} for r in runs]}
        for c, runs in zip(cells, summaries, strict=True)
    ]  # fmt: skip
    write_files_atomically(out_dir, {f"{table}.md": text + "\n", f"{table}.json": to_json(slim)})
    return text
