"""Compiled Extra-Trees against scikit-learn's on one dam3 MOFQI fit (docs/fqi.md, "Compiled trees").

Both regressors work on the same data in the same run: the regression tuples of a dam3 MOFQI run
(``--tuples`` weight-augmented rows of ``--samples`` transitions, inputs ``(s, a, w1, w2, w3)``,
targets ``wᵀ(r ⊘ c)``) and the candidate pairs ``(s', a' ∈ A(s'), w)`` of their next states.

* **fit**: ``--trees`` trees with ``min_samples_leaf=50`` and all inputs tried at every split, on
  ``--jobs`` threads — scikit-learn's trees as ``mopg.algorithms.fqi`` fits them (``_fit``) against
  ``Forest.grow`` + ``Forest.refit``;
* **max over the candidates**: scikit-learn's prediction of every candidate pair, summed in the
  fixed order of ``fqi._predict``, then the maximum per tuple, against ``candidate_leaves``
  (one descent per state and tree) + ``best_candidates`` (the gather and the maximum);
* **one kept-structure fit** (``regrow_period = 4``, the dam3 MOFQI default): growing a quarter
  of the trees, their candidates' leaves, the refit of every leaf and the gather.

Each time is the best of ``--repeats``; the ratios are scikit-learn's time over the compiled one.
It also prints both forests' mean squared error on a held-out half of the tuples (the same
algorithm with other random numbers: the two should agree to a few per cent).

    python benchmarks/bench_extra_trees.py              # the paper's dam3 size: 500,000 tuples
    python benchmarks/bench_extra_trees.py --tuples 100000 --samples 4000 --trees 20
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

from mopg.algorithms import _extra_trees as ET
from mopg.algorithms import fqi as F
from mopg.domains import make_domain


def _best(fn, repeats: int) -> tuple[float, object]:
    best, out = np.inf, None
    for _ in range(repeats):
        t = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t)
    return best, out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--samples", type=int, default=20_000)
    ap.add_argument("--tuples", type=int, default=500_000)
    ap.add_argument("--trees", type=int, default=50)
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--repeats", type=int, default=2)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    a = ap.parse_args()

    dom = make_domain("dam3")
    b = F._prepare(
        dom, "mofqi", weights=F.weight_grid(3), n_samples=a.samples,
        release_grid=F.make_release_grid(), rng=np.random.default_rng(a.seed), options={},
        n_tuples=a.tuples, n_iterations=1,
    )  # fmt: skip
    i = np.arange(a.tuples) % len(b.data)
    W = b.fit_rng.dirichlet(np.ones(3), size=a.tuples)
    X = np.column_stack([b.data.s[i], b.data.a[i], W]).astype(np.float32)
    y = np.einsum("nq,nq->n", b.data.r[i] / b.scale, W)
    s_next = b.data.s_next[i]
    opts = F._TreeOptions(a.trees, 50, 1.0, a.jobs)
    seeds = F._tree_seeds(1, a.trees)
    rows = F._CandidateRows.build(dom, s_next, b.release_grid, W, sort=True)
    groups = F._Groups.build(dom, s_next, b.release_grid, W, sort=True)

    # compile once, outside the timings
    small = ET.Forest.empty(X[:2000], 2, min_leaf=50).fit(y[:2000], [1, 2])
    g_small = F._Groups.build(dom, s_next[:100], b.release_grid, W[:100], sort=True)
    g_small.best(small, g_small.leaves(small), 1)

    t_sk_fit, sk = _best(lambda: F._fit(X, y, opts, 1, a.jobs), a.repeats)

    t_et_fit, et = _best(
        lambda: ET.Forest.empty(X, a.trees, min_leaf=50).fit(y, seeds, n_jobs=a.jobs), a.repeats
    )

    def sk_max() -> np.ndarray:
        return rows.best(F._predict(sk, rows.X, a.jobs, threads=a.jobs))[0]

    def et_max() -> np.ndarray:
        return groups.best(et, groups.leaves(et, n_jobs=a.jobs), a.jobs)[0]

    t_sk_max, _ = _best(sk_max, a.repeats)
    t_et_max, _ = _best(et_max, a.repeats)

    leaves = groups.leaves(et, n_jobs=a.jobs)
    quarter = list(range(0, a.trees, 4))

    def kept_fit() -> None:
        et.grow(y, quarter, seeds[: len(quarter)], n_jobs=a.jobs)
        et.refit(y, n_jobs=a.jobs)
        groups.leaves(et, trees=quarter, out=leaves, n_jobs=a.jobs)
        groups.best(et, leaves, a.jobs)

    t_kept, _ = _best(kept_fit, a.repeats)

    # accuracy on held-out tuples: fit on the first half, test on the second
    half = a.tuples // 2
    f1 = ET.Forest.empty(X[:half], a.trees, min_leaf=50).fit(y[:half], seeds, n_jobs=a.jobs)
    s1 = F._fit(np.ascontiguousarray(X[:half]), y[:half], opts, 1, a.jobs)
    mse_et = float(np.mean((f1.predict(X[half:], n_jobs=a.jobs) - y[half:]) ** 2))
    mse_sk = float(np.mean((F._predict(s1, X[half:], a.jobs) - y[half:]) ** 2))

    out = {
        "tuples": a.tuples, "trees": a.trees, "jobs": a.jobs,
        "candidate_pairs": int(rows.X.shape[0]),
        "seconds": {"sklearn_fit": t_sk_fit, "compiled_fit": t_et_fit,
                    "sklearn_max": t_sk_max, "compiled_max": t_et_max,
                    "sklearn_fit_and_max": t_sk_fit + t_sk_max, "compiled_kept_fit": t_kept},
        "fit_ratio": t_sk_fit / t_et_fit, "max_ratio": t_sk_max / t_et_max,
        "iteration_ratio": (t_sk_fit + t_sk_max) / (t_et_fit + t_et_max),
        "kept_iteration_ratio": (t_sk_fit + t_sk_max) / t_kept,
        "heldout_mse": {"sklearn": mse_sk, "compiled": mse_et, "ratio": mse_et / mse_sk},
    }  # fmt: skip
    if a.json:
        print(json.dumps(out))
        return
    s = out["seconds"]
    print(f"dam3 MOFQI fit: {a.tuples:,} tuples, {a.trees} trees, {a.jobs} threads; "
          f"{out['candidate_pairs']:,} candidate pairs")  # fmt: skip
    print("| step | scikit-learn s | compiled s | ratio |")
    print("| --- | ---: | ---: | ---: |")
    print(f"| fit | {s['sklearn_fit']:.2f} | {s['compiled_fit']:.2f} | {out['fit_ratio']:.2f} |")
    print(f"| max over the candidates | {s['sklearn_max']:.2f} | {s['compiled_max']:.2f} | "
          f"{out['max_ratio']:.2f} |")  # fmt: skip
    print(f"| one fit + max (`regrow_period=1`) | {s['sklearn_fit_and_max']:.2f} | "
          f"{s['compiled_fit'] + s['compiled_max']:.2f} | {out['iteration_ratio']:.2f} |")  # fmt: skip
    print(f"| one kept-structure fit (`regrow_period=4`) | {s['sklearn_fit_and_max']:.2f} | "
          f"{s['compiled_kept_fit']:.2f} | {out['kept_iteration_ratio']:.2f} |")  # fmt: skip
    m = out["heldout_mse"]
    print(f"held-out MSE: scikit-learn {m['sklearn']:.6g}, compiled {m['compiled']:.6g} "
          f"(ratio {m['ratio']:.3f})")  # fmt: skip


if __name__ == "__main__":
    main()
