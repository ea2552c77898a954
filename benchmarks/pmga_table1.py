"""PMGA against the paper's Table I (LQG) and Table II (water reservoir), docs/methods.md §13.

Runs :func:`mopg.experiments.algorithms.run_pmga` with the presets of
each domain (:func:`mopg.experiments.configs.algorithm_config`) and prints markdown tables beside the paper's values:

* exact LQG 2-/3-obj (one deterministic run each): loss against the exact weighted-sum front
  (``LQG(q).weighted_sum_front()``, ``mopg.metrics.loss`` on the non-dominated discretised
  front), number of ρ updates, the first update after which the loss is at most the paper's, and
  wall time;
* sampled LQG 2-/3-obj: mean ± std over ``--seeds`` seeds of the loss (fronts evaluated with the
  exact closed form), the iterations and the learning samples;
* sampled reservoir dam2/dam3 (unless ``--skip-dam``): loss against the SDP reference front of
  ``mopg.algorithms.sdp.reference_front`` (computed and cached on first use), the front evaluated
  under the evaluation protocol of docs/methods.md §2 (``--eval-episodes`` × 100 steps from the
  ten evaluation storages, raw units) at a sub-grid of the discretised front (``--dam-front``:
  ``coarse`` = every 10th of the 1001 points for 2 objectives, every 4th grid line of the
  1035-point triangle grid for 3 objectives; ``full`` = all points, ~1e9 steps per run).

    python benchmarks/pmga_table1.py [--seeds 10] [--workers 5] [--skip-dam]
        [--eval-episodes 10000] [--dam-front coarse|full]

Seeds run in parallel on ``--workers`` processes; the numbers do not depend on the worker count.
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import time
from concurrent.futures import ProcessPoolExecutor

import numpy as np

from mopg import metrics
from mopg.algorithms.pmga import front_at, front_nodes
from mopg.domains import make_domain
from mopg.experiments import bindings
from mopg.experiments.algorithms import run_pmga
from mopg.experiments.configs import algorithm_config
from mopg.experiments.manifolds import manifold as pmga_manifold
from mopg.experiments.references import reference_front

#: Table I / II of the paper: (loss mean, loss std or None, iterations).
PAPER = {
    ("lqg2", "exact"): (4.2515e-4, None, 46),
    ("lqg3", "exact"): (0.0045, None, 141),
    ("lqg2", "sampled"): (1.3178e-4, 7.9188e-5, 141),
    ("lqg3", "sampled"): (5.2849e-4, 3.3856e-4, 151),
    ("dam2", "sampled"): (0.0826, 0.0010, 401),
    ("dam3", "sampled"): (0.0216, 0.0005, 81),
}


def _dam_rows(q: int, mode: str) -> np.ndarray:
    """Indices of the discretised front evaluated for the reservoir loss."""
    n = len(front_nodes(q - 1))
    if mode == "full":
        return np.arange(n)
    if q == 2:
        return np.arange(0, n, 10)
    ij = np.rint(front_nodes(2) * 44).astype(int)
    return np.flatnonzero((ij[:, 0] % 4 == 0) & (ij[:, 1] % 4 == 0))


def _one(args: tuple) -> dict:
    name, setting, seed, eval_episodes, dam_front = args
    dom = make_domain(name)
    cfg = algorithm_config(dom, "pmga", setting)
    if "eval_episodes" in cfg.keys():
        cfg = cfg.replace(eval_episodes=eval_episodes)
    t0 = time.perf_counter()
    res = run_pmga(dom, cfg, setting=setting, seed=seed)
    wall = time.perf_counter() - t0
    out = {"iterations": res.iterations, "samples": res.samples, "wall": wall}
    structure = res.extra["structure"]
    W, F = reference_front(dom)
    if name.startswith("lqg"):
        J = bindings.evaluate(dom, res.theta, cfg, seed=seed, structure=structure)
        out["loss"] = metrics.loss(metrics.nondominated(J), F, W)
        if setting == "exact":  # loss after each update, from the ρ history
            m, _ = pmga_manifold(dom, cfg)
            t, oracle = front_nodes(dom.n_obj - 1), bindings.oracle(dom, cfg, "exact", structure)[0]
            out["loss_path"] = [
                metrics.loss(
                    metrics.nondominated(front_at(m, np.array(h["rho"]), t, oracle)[1]), F, W
                )
                for h in res.history
            ]
    else:
        rows = _dam_rows(dom.n_obj, dam_front)
        t1 = time.perf_counter()
        J = bindings.evaluate(dom, res.theta[rows], cfg, seed=seed, structure=structure)
        out["eval_wall"] = time.perf_counter() - t1
        out["loss"] = metrics.loss(metrics.nondominated(J), F, W)
        out["points"] = len(rows)
    return out


def _fmt(x: float) -> str:
    return f"{x:.4e}" if abs(x) < 1e-2 else f"{x:.4f}"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--workers", type=int, default=min(5, os.cpu_count() or 1))
    ap.add_argument("--skip-dam", action="store_true")
    ap.add_argument("--eval-episodes", type=int, default=10_000)
    ap.add_argument("--dam-front", choices=("coarse", "full"), default="coarse")
    a = ap.parse_args(argv)

    print(f"# PMGA vs. paper Tables I-II  (python {platform.python_version()}, "
          f"numpy {np.__version__}, {a.seeds} seeds, {a.workers} workers)\n")  # fmt: skip

    print("## Exact LQG (Table I, PMGA ex.)\n")
    print("| domain | loss | paper loss | #updates | paper #iter. | first update with loss ≤ paper "
          "| wall s |")  # fmt: skip
    print("|---|---|---|---|---|---|---|")
    for name in ("lqg2", "lqg3"):
        r = _one((name, "exact", 0, 0, "coarse"))
        p = PAPER[(name, "exact")]
        first = next((j for j, v in enumerate(r["loss_path"]) if v <= p[0]), None)
        print(f"| {name} | {_fmt(r['loss'])} | {_fmt(p[0])} | {r['iterations']} | {p[2]} | "
              f"{first if first is not None else '—'} | {r['wall']:.2f} |")  # fmt: skip
    sys.stdout.flush()

    runs = [("lqg2", "sampled"), ("lqg3", "sampled")]
    if not a.skip_dam:
        runs += [("dam2", "sampled"), ("dam3", "sampled")]
    print(f"\n## Sampled setting (Table I PMGA apx., Table II PMGA), {a.seeds} seeds\n")
    print("| domain | loss mean ± std | paper | #updates | paper #iter. | samples | "
          "s/run | front points |")  # fmt: skip
    print("|---|---|---|---|---|---|---|---|")
    with ProcessPoolExecutor(max_workers=a.workers) as pool:
        for name, setting in runs:
            print(f"[{name}] running {a.seeds} seeds ...", file=sys.stderr, flush=True)
            jobs = [(name, setting, s, a.eval_episodes, a.dam_front) for s in range(a.seeds)]
            rs = list(pool.map(_one, jobs))
            loss = np.array([r["loss"] for r in rs])
            p = PAPER[(name, setting)]
            its = sorted({r["iterations"] for r in rs})
            samples = np.mean([r["samples"] for r in rs])
            pts = rs[0].get("points", len(front_nodes(int(name[-1]) - 1)))
            print(f"| {name} | {_fmt(loss.mean())} ± {_fmt(loss.std())} | {_fmt(p[0])} ± "
                  f"{_fmt(p[1])} | {'/'.join(map(str, its))} | {p[2]} | {samples:.3g} | "
                  f"{np.mean([r['wall'] for r in rs]):.1f} | {pts} |", flush=True)  # fmt: skip
    return 0


if __name__ == "__main__":
    sys.exit(main())
