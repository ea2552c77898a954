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

The package's modules, along their jobs:

- :mod:`~mopg.experiments.tables.cells`: the rows of the tables (:class:`Cell`, :data:`TABLES`)
  and their run configurations (:func:`cell_configs`);
- :mod:`~mopg.experiments.tables.cache`: the cache key of a configuration (:func:`config_key`),
  the check of an entry (:func:`read_entry`) and the lock per entry;
- :mod:`~mopg.experiments.tables.backends`: in-process, local-process and Ray execution, and the
  errors :class:`RunsInterrupted` and :class:`WorkerDied`;
- :mod:`~mopg.experiments.tables.progress`: :class:`Progress`, a bar or a line per run;
- :mod:`~mopg.experiments.tables.formatting`: the markdown tables;
- this module: :func:`run_many` (runs through the cache on a backend) and :func:`reproduce`.
"""

from __future__ import annotations

import json
import os
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from mopg.experiments.tables.backends import RunsInterrupted, WorkerDied, _executor
from mopg.experiments.tables.cache import (
    ENTRY_FILES,
    REFERENCE_ALGORITHMS,
    _EntryLock,
    _reference_domain,
    config_key,
    read_entry,
)
from mopg.experiments.tables.cells import TABLES, Cell, _selects, cell_configs
from mopg.experiments.tables.formatting import format_mujoco, format_table, format_table3
from mopg.experiments.tables.progress import Progress, _stderr
from mopg.io import (
    OutputError,
    check_output_directory,
    code_digest,
    remove_stale_temporaries,
    to_json,
    write_directory_atomically,
    write_files_atomically,
)

__all__ = [
    "ENTRY_FILES",
    "REFERENCE_ALGORITHMS",
    "TABLES",
    "Cell",
    "Progress",
    "RunsInterrupted",
    "WorkerDied",
    "_reference_domain",
    "_selects",
    "cell_configs",
    "config_key",
    "format_mujoco",
    "format_table",
    "format_table3",
    "read_entry",
    "reproduce",
    "run_many",
]


def run_many(
    configs: Sequence[dict[str, Any]],
    *,
    cache_dir: str | os.PathLike[str],
    workers: int | None = 1,
    backend: str = "local",
    address: str | None = None,
    progress: Callable[[dict[str, Any]], None] | None = None,
    fresh: bool = False,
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

    ``fresh=True`` also computes again, and replaces, every entry another version of mopg's code
    made (:func:`mopg.io.code_digest` in its summary differs): the key is a hash of the
    configuration, not of the code, so a cache made before a change of what the code computes
    would otherwise serve the earlier runs. The entries this code made are served, so a fresh
    reproduction resumes as any other, and concurrent ones compute each run once.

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
    code = code_digest() if fresh else None
    for k in first:
        summary, _ = read_entry(cache / k, k, code=code)
        if summary is not None:
            summaries[k] = summary
    start = getattr(progress, "start", None)
    if start is not None:
        start(len(first), len(summaries))
    pending = [k for k in first if k not in summaries]
    if pending:
        _schedule(pending, first, summaries, cache, _executor(backend, workers, address),
                  progress, write, code)  # fmt: skip
    return [summaries[k] for k in keys]


def _schedule(
    pending: list[str],
    configs: dict[str, dict[str, Any]],
    summaries: dict[str, dict[str, Any]],
    cache: Path,
    executor: Any,
    progress: Callable[[dict[str, Any]], None] | None,
    write: Callable[[str], None],
    code: str | None = None,
) -> None:
    """Compute the ``pending`` keys (:func:`run_many`): lock an entry, check it again (made by
    the code ``code``, when given), dispatch it, write it when its files come back; entries
    another process holds are waited for."""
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
                summary, why = read_entry(cache / k, k, code=code)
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
    fresh: bool = False,
) -> str:
    """Run (or resume) a paper table (docs/methods.md §13) and return it as markdown; also
    written to ``out_dir/TABLE.md`` and ``out_dir/TABLE.json``; runs as in :func:`run_many`.

    ``fresh=True`` computes again the selected runs another version of the code made
    (:func:`run_many`). ``out_dir`` is checked before any run starts (a file, a read-only or an
    impossible location is refused with one line)."""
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
        address=address, progress=progress, fresh=fresh,
    )  # fmt: skip
    summaries, i = [], 0
    for g in groups:
        summaries.append(results[i : i + len(g)])
        i += len(g)
    fmt = {"table3": format_table3, "mujoco": format_mujoco}.get(table, format_table)
    text = fmt(cells, summaries)
    keys = ("seed", "loss", "iterations", "solutions", "samples", "hypervolume", "wall_seconds",
            "reached_target", "iterations_to_target", "samples_to_target")  # fmt: skip
    if table == "mujoco":
        keys = (*keys, "morl_eval")
    slim = [
        {"cell": c.label, "paper": c.paper,
         "runs": [{k: r.get(k) for k in keys} for r in runs]}
        for c, runs in zip(cells, summaries, strict=True)
    ]  # fmt: skip
    write_files_atomically(out_dir, {f"{table}.md": text + "\n", f"{table}.json": to_json(slim)})
    return text
