"""The paper's tables as data: lists of run configurations plus a formatter (docs/methods.md §13).

``reproduce("table1")`` runs every cell (each seed a separate run), in parallel local processes
or on Ray, caches each finished run on disk (keyed by a hash of its full configuration) so an
interrupted reproduction resumes, and formats mean ± std beside the paper's numbers. A run is
fully determined by its configuration and seed, so the numbers do not depend on the backend or
the number of workers.
"""

from __future__ import annotations

import hashlib
import json
import os
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from mopg.experiments.configs import apply_sets, default_config
from mopg.io import to_json, write_files_atomically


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


def _t1(alg: str, setting: str, q: int, paper: dict[str, str]) -> Cell:
    seeds = 1 if setting == "exact" else 10
    short = "ex." if setting == "exact" else "apx."
    return Cell(f"{alg.upper()} {short} {q}-obj", f"lqg{q}", alg, setting, seeds, paper)


def _t2(alg: str, q: int, loss: str, iterations: str = "-", solutions: str = "-") -> Cell:
    paper = {"loss": loss, "iterations": iterations, "solutions": solutions}
    return Cell(f"{alg.upper()} {q}-obj", f"dam{q}", alg, "sampled", 10, paper)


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
    ],
}  # fmt: skip


def cell_configs(cell: Cell, seeds: int | None = None) -> list[dict[str, Any]]:
    n = cell.seeds if seeds is None or cell.setting == "exact" else seeds
    out = []
    for seed in range(n):
        cfg = default_config(cell.domain, cell.algorithm, cell.setting, seed=seed)
        out.append(apply_sets(cfg, list(cell.sets)))
    return out


def config_key(config: dict[str, Any]) -> str:
    """A stable hash of a full configuration (the cache key of its run)."""
    text = json.dumps(config, sort_keys=True, default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def _run_one(config: dict[str, Any], cache_dir: str) -> dict[str, Any]:
    """Run one configuration (or read it from the cache) and return its summary."""
    from mopg.experiments.runner import run_config, write_run

    key = config_key(config)
    run_dir = Path(cache_dir) / key
    summary_file = run_dir / "result.json"
    if summary_file.exists():
        return json.loads(summary_file.read_text())
    out = run_config(config)
    write_run(run_dir, out)
    return json.loads((run_dir / "result.json").read_text())


def run_many(
    configs: Sequence[dict[str, Any]],
    *,
    cache_dir: str | os.PathLike[str],
    workers: int = 1,
    backend: str = "local",
    progress: Callable[[dict[str, Any]], None] | None = None,
) -> list[dict[str, Any]]:
    """Run configurations on local processes (``backend="local"``) or Ray (``"ray"``).

    Results come back in the order of ``configs`` whatever the backend and worker count.
    """
    cache = str(cache_dir)
    if backend == "ray":
        try:
            import ray
        except ModuleNotFoundError:
            raise ValueError("the ray backend needs Ray: pip install 'mopg[ray]'") from None
        if not ray.is_initialized():
            ray.init(num_cpus=workers, include_dashboard=False, log_to_driver=False)
        remote = ray.remote(_run_one)
        refs = [remote.remote(c, cache) for c in configs]
        results = ray.get(refs)
        if progress:
            for r in results:
                progress(r)
        return results
    if backend != "local":
        raise ValueError(f"unknown backend {backend!r}; expected 'local' or 'ray'")
    if workers <= 1:
        results = []
        for c in configs:
            results.append(_run_one(c, cache))
            if progress:
                progress(results[-1])
        return results
    with ProcessPoolExecutor(max_workers=workers) as pool:
        futures = [pool.submit(_run_one, c, cache) for c in configs]
        results = []
        for f in futures:
            results.append(f.result())
            if progress:
                progress(results[-1])
        return results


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


def reproduce(
    table: str,
    *,
    out_dir: str | os.PathLike[str] = "runs",
    workers: int = 1,
    seeds: int | None = None,
    only: Sequence[str] = (),
    backend: str = "local",
    progress: Callable[[dict[str, Any]], None] | None = None,
) -> str:
    """Run (or resume) a paper table and return it as markdown; also written to
    ``out_dir/TABLE.md`` and ``out_dir/TABLE.json``."""
    if table not in TABLES:
        raise ValueError(f"unknown table {table!r}; valid tables: {', '.join(TABLES)}")
    cells = [
        c for c in TABLES[table] if not only or any(o.lower() in c.label.lower() for o in only)
    ]
    if not cells:
        labels = "; ".join(c.label for c in TABLES[table])
        raise ValueError(f"--only matches no cell of {table}; cells: {labels}")
    groups = [cell_configs(c, seeds) for c in cells]
    flat = [cfg for g in groups for cfg in g]
    results = run_many(
        flat, cache_dir=Path(out_dir) / "cache", workers=workers, backend=backend,
        progress=progress,
    )  # fmt: skip
    summaries, i = [], 0
    for g in groups:
        summaries.append(results[i : i + len(g)])
        i += len(g)
    text = format_table(cells, summaries)
    slim = [
        {"cell": c.label, "paper": c.paper,
         "runs": [{k: r[k] for k in ("seed", "loss", "iterations", "solutions", "samples",
                                      "hypervolume", "wall_seconds")} for r in runs]}
        for c, runs in zip(cells, summaries, strict=True)
    ]  # fmt: skip
    write_files_atomically(out_dir, {f"{table}.md": text + "\n", f"{table}.json": to_json(slim)})
    return text
