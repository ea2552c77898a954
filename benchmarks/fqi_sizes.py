"""Loss of FQI / MOFQI on the reservoir against a reference front, as the data size grows.

For every algorithm, data size and seed this runs ``mopg.algorithms.fqi.run`` with the defaults of
``fqi.defaults(q, algorithm)`` except ``n_samples`` (and, for MOFQI, ``n_tuples = ratio ·
n_samples``, the paper's ratio 5 for 2 objectives and 25 for 3 by default), evaluates the greedy
policies under the evaluation protocol of docs/methods.md §2 and prints a markdown table of the
Castelletti loss (docs/methods.md §12; computed exactly as ``mopg run`` does: non-dominated points
of the front against the reference ``(weights, J)``), mean ± std over the seeds, with the wall
times.

The reference front is ``mopg.algorithms.sdp.reference_front(domain)`` when that module can be
imported. Otherwise a **temporary** reference is built and the table says so: the union of a
sweep of 693 two-parameter policies ``a(s) = max(c, s − b)`` (``c ∈ 0:5:100``, ``b ∈ 0:5:160``,
evaluated under the same protocol) and every front this script produced, reduced to one point per
weight of ``fqi.weight_grid(q)`` (the point of the pool maximising ``wᵀJ``), which mimics an SDP
front of weighted-sum optima.

Runs are saved with ``--save FILE`` (JSON: every front, its weights and wall time, the sweep);
``--rescore FILE [FILE ...]`` recomputes the table from such files (pooled; a run repeated in a later file replaces the earlier one) against the reference
available now (e.g. once ``mopg.algorithms.sdp`` exists) without rerunning anything.

    python benchmarks/fqi_sizes.py --q 2 --samples 1000 2500 5000 10000 --seeds 0 1 2 \\
        --save runs/fqi-sizes-dam2.json
    python benchmarks/fqi_sizes.py --rescore runs/fqi-sizes-dam2.json
    python benchmarks/fqi_sizes.py --q 3 --algorithms mofqi --samples 20000 --set n_iterations=20
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from mopg import metrics
from mopg.algorithms import fqi as F
from mopg.domains.reservoir import Reservoir
from mopg.experiments.configs import MOFQIConfig
from mopg.io import write_bytes_atomically
from mopg.params import parse_text

PAPER_RATIO = {2: 5, 3: 25}  # tuples per sample: 50,000 / 10,000 and 500,000 / 20,000
SWEEP_SEED = 12345


# --------------------------------------------------------------------------------------------
# reference fronts
# --------------------------------------------------------------------------------------------
def policy_sweep(q: int, *, episodes: int = 10_000) -> np.ndarray:
    """Returns ``J[693, q]`` of the policies ``a(s) = max(c, s − b)`` (evaluation protocol)."""
    dom = Reservoir(q=q)
    sg = F.make_storage_grid(0.5, 200.0)
    C, B = np.meshgrid(np.arange(0.0, 100.1, 5.0), np.arange(0.0, 160.1, 5.0), indexing="ij")
    tables = np.maximum(C.reshape(-1, 1), sg[None, :] - B.reshape(-1, 1))
    return np.vstack([
        F.evaluate_tables(dom, sg, tables[i : i + 100], episodes=episodes,
                          rng=np.random.default_rng(SWEEP_SEED))
        for i in range(0, len(tables), 100)
    ])  # fmt: skip


def sdp_reference(q: int) -> tuple[np.ndarray, np.ndarray] | None:
    """``(weights, J)`` from ``mopg.algorithms.sdp.reference_front`` or ``None`` if unavailable."""
    try:
        from mopg.algorithms.sdp import reference_front
    except ImportError:
        return None
    w, J = reference_front(Reservoir(q=q))
    return np.asarray(w, float), np.asarray(J, float)


def temporary_reference(q: int, pool: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """One point per weight of ``weight_grid(q)``: the pool's maximiser of ``wᵀJ``."""
    W = F.weight_grid(q)
    return W, pool[np.argmax(W @ pool.T, axis=1)]


# --------------------------------------------------------------------------------------------
# runs and table
# --------------------------------------------------------------------------------------------
def run_one(q: int, algorithm: str, n_samples: int, ratio: int, seed: int, sets: dict) -> dict:
    cfg = F.defaults(q, algorithm)
    cfg["n_samples"] = int(n_samples)
    if algorithm == "mofqi":
        cfg["n_tuples"] = int(ratio * n_samples)
    cfg.update({k: v for k, v in sets.items() if k in cfg})
    t0 = time.perf_counter()
    res = F.run(Reservoir(q=q), cfg, algorithm=algorithm, seed=seed)
    wall = time.perf_counter() - t0
    return {
        "algorithm": algorithm, "n_samples": int(n_samples),
        "n_tuples": int(cfg.get("n_tuples", 0)), "seed": int(seed), "wall_seconds": wall,
        "J": res.J.tolist(), "weights": res.extra["weights"].tolist(), "config": cfg,
    }  # fmt: skip


def score(runs: list[dict], q: int, sweep: np.ndarray) -> tuple[str, list[dict]]:
    ref = sdp_reference(q)
    if ref is not None:
        label = "SDP (`mopg.algorithms.sdp.reference_front`)"
        W, Jref = ref
    else:
        pool = np.vstack([sweep, *[np.asarray(r["J"]) for r in runs]])
        W, Jref = temporary_reference(q, pool)
        label = (
            "TEMPORARY: per-weight best of the policy sweep max(c, s − b) ∪ all fronts of this "
            "table (mopg.algorithms.sdp not importable)"
        )
    dom = Reservoir(q=q)
    rows = []
    for r in runs:
        nd = metrics.nondominated(np.asarray(r["J"]))
        rows.append({
            **r, "loss": metrics.loss(nd, Jref, W),
            "hypervolume": metrics.hypervolume(nd, utopia=dom.utopia, antiutopia=dom.antiutopia),
        })  # fmt: skip
    return label, rows


def table(rows: list[dict], label: str, q: int) -> str:
    keys = sorted({(r["algorithm"], r["n_samples"], r["n_tuples"]) for r in rows},
                  key=lambda k: (k[0], k[1]))  # fmt: skip
    out = [
        f"dam{q} — reference: {label}",
        "",
        "| algorithm | samples | tuples | seeds | loss (mean ± std) | hypervolume | wall s / run |",
        "| --- | ---: | ---: | ---: | --- | ---: | ---: |",
    ]
    for alg, ns, nt in keys:
        sel = [r for r in rows if (r["algorithm"], r["n_samples"], r["n_tuples"]) == (alg, ns, nt)]
        L = np.array([r["loss"] for r in sel])
        H = np.array([r["hypervolume"] for r in sel])
        T = np.array([r["wall_seconds"] for r in sel])
        sd = f" ± {L.std(ddof=1):.4f}" if len(L) > 1 else ""
        out.append(
            f"| {alg.upper()} | {ns:,} | {f'{nt:,}' if nt else '–'} | {len(sel)} | {L.mean():.4f}{sd} | "
            f"{H.mean():.4f} | {T.mean():.0f} |"
        )
    return "\n".join(out)


def _parse_sets(items: list[str]) -> dict[str, Any]:
    base = {**F.defaults(2, "mofqi")}
    out: dict[str, Any] = {}
    for item in items:
        key, _, text = item.partition("=")
        if key not in base:
            raise SystemExit(f"unknown --set key {key!r}; valid: {', '.join(sorted(base))}")
        out[key] = parse_text(text, MOFQIConfig.field_types()[key], key)
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--q", type=int, default=2, choices=(2, 3))
    ap.add_argument("--algorithms", nargs="+", default=["fqi", "mofqi"], choices=("fqi", "mofqi"))
    ap.add_argument(
        "--samples",
        type=int,
        nargs="+",
        default=None,
        help="n_samples values (default: 1000 2500 5000 10000, x2 for q=3)",
    )
    ap.add_argument("--ratio", type=int, default=None, help="MOFQI tuples per sample")
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    ap.add_argument("--set", dest="sets", nargs="+", default=[], metavar="KEY=VALUE")
    ap.add_argument("--save", metavar="FILE", help="write every run (and the sweep) as JSON")
    ap.add_argument(
        "--rescore", metavar="FILE", nargs="+", help="rebuild the table from --save file(s)"
    )
    ap.add_argument("--markdown", metavar="FILE", help="also write the table to FILE")
    args = ap.parse_args(argv)

    if args.rescore:
        files = [json.loads(Path(f).read_text()) for f in args.rescore]
        q = files[0]["q"]
        if any(d["q"] != q for d in files):
            raise SystemExit("--rescore files mix domains with different q")
        # a run repeated in a later file (same algorithm, sizes and seed) replaces the earlier one
        keyed = {(r["algorithm"], r["n_samples"], r["n_tuples"], r["seed"]): r
                 for d in files for r in d["runs"]}  # fmt: skip
        runs = list(keyed.values())
        sweep = np.asarray(files[0]["sweep"])
    else:
        q = args.q
        sizes = args.samples or [s * (1 if q == 2 else 2) for s in (1000, 2500, 5000, 10000)]
        ratio = args.ratio or PAPER_RATIO[q]
        sets = _parse_sets(args.sets)
        sweep = policy_sweep(q)
        runs = []
        for alg in args.algorithms:
            for ns in sizes:
                for seed in args.seeds:
                    runs.append(run_one(q, alg, ns, ratio, seed, sets))
                    r = runs[-1]
                    print(f"# {alg} n_samples={ns} n_tuples={r['n_tuples']} seed={seed}: "
                          f"{r['wall_seconds']:.0f} s", file=sys.stderr, flush=True)  # fmt: skip
                    if args.save:  # save as we go: a long table survives an interruption
                        _save(args.save, q, runs, sweep)
    label, rows = score(runs, q, sweep)
    text = table(rows, label, q)
    text += (
        f"\n\n{platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
        f"python {platform.python_version()}, numpy {np.__version__}\n"
    )
    print(text)
    if args.markdown:
        Path(args.markdown).write_text(text)
    return 0


def _save(path: str, q: int, runs: list[dict], sweep: np.ndarray) -> None:
    text = json.dumps({"q": q, "runs": runs, "sweep": sweep.tolist()})
    write_bytes_atomically(path, text.encode("utf-8"))


if __name__ == "__main__":
    sys.exit(main())
