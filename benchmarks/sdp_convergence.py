"""Grid convergence of the reservoir's SDP reference front (docs/methods.md §10, docs/sdp.md).

For each rung of a refinement ladder of (storage, release, inflow) node counts, the SDP front of
``damQ`` is computed with :func:`mopg.algorithms.sdp.sdp_policies` and evaluated with
:func:`mopg.algorithms.sdp.evaluate_tables` under the evaluation protocol of docs/methods.md §2
(10,000 episodes × 100 steps by default), every rung with the same evaluation seed (common random
numbers, so the differences are those of the policies, not of the evaluation noise). Each row
reports the wall seconds of the SDP and of the evaluation, the loss (``mopg.metrics.loss``) of the
rung's front against the finest front with the finest front's loss weights, and the hypervolume
of docs/methods.md §12.
With several ``--seeds`` the loss is also given as its maximum over the seeds (both fronts
evaluated with the same seed each time). With several ``--quadrature`` rules, every rule's ladder is
measured against the same reference: the finest grid with the default rule.

``--criteria`` adds a table comparing the SDP criteria (average reward by RVI, discounted with
several γ) at the default grid; ``--front`` prints the default front point by point; ``--kinks``
shows, on dam2, how the loss depends on whether the storage grid can release exactly the demand
50, with and without the kink candidates of :func:`mopg.algorithms.sdp.kink_releases`.

    python benchmarks/sdp_convergence.py [--q 2 3] [--ladder S,R,E ...] [--finest S,R,E]
        [--episodes N] [--seeds 0 1 2] [--quadrature equiprobable gauss-hermite]
        [--criteria] [--front] [--kinks]

Prints markdown tables on stdout (progress on stderr). Nothing is read from or written to the
SDP cache.
"""

from __future__ import annotations

import argparse
import platform
import sys
import time

import numpy as np

from mopg import metrics
from mopg.algorithms import sdp
from mopg.domains.reservoir import Reservoir

LADDER = ("21,11,5", "41,21,11", "81,41,21", "161,81,41", "321,161,81", "641,321,161")
FINEST = "1281,641,161"


def _grid(text: str) -> tuple[int, int, int]:
    try:
        s, r, e = (int(x) for x in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"grid {text!r} must be three comma-separated integers storage,release,inflow"
        ) from None
    return s, r, e


def _front(domain, weights, grid, *, episodes, seeds, **solver):
    t0 = time.perf_counter()
    pol = sdp.sdp_policies(
        domain, weights, storage_nodes=grid[0], release_nodes=grid[1], inflow_nodes=grid[2],
        **solver,
    )  # fmt: skip
    t_sdp = time.perf_counter() - t0
    fronts, t_eval = [], 0.0
    for seed in seeds:
        t1 = time.perf_counter()
        J, _ = sdp.evaluate_tables(
            domain, pol.tables, pol.grid, episodes=episodes, horizon=100,
            rng=np.random.default_rng(seed),
        )  # fmt: skip
        t_eval = t_eval or time.perf_counter() - t1  # time of one evaluation
        fronts.append(J)
    return pol, fronts, t_sdp, t_eval


def _solver_defaults(q: int) -> dict:
    d = sdp.defaults(q)
    keys = ("storage_max", "quadrature", "criterion", "discount", "normalisation", "tie_break",
            "tolerance", "max_iterations")  # fmt: skip
    return {k: d[k] for k in keys}


def convergence_table(q: int, ladder, finest, *, episodes: int, seeds, quadratures) -> str:
    """One row per (quadrature, rung); the reference is the finest grid with the default rule."""
    domain = Reservoir(q=q)
    W = sdp.default_weights(q)
    solver = _solver_defaults(q)
    lw = sdp.loss_weights(W, sdp.objective_scale(domain, solver["normalisation"]))
    d = sdp.defaults(q)
    default = (d["storage_nodes"], d["release_nodes"], d["inflow_nodes"], d["quadrature"])
    print(f"dam{q}: finest {finest} ...", file=sys.stderr, flush=True)
    pol_f, ref, t_sdp_f, t_eval_f = _front(
        domain, W, finest, episodes=episodes, seeds=seeds, **solver
    )
    rows = []
    for rule in quadratures:
        for grid in [*ladder, finest]:
            if grid == finest and rule == solver["quadrature"]:
                pol, fronts, t_sdp, t_eval = pol_f, ref, t_sdp_f, t_eval_f
            else:
                print(f"dam{q}: {grid} {rule} ...", file=sys.stderr, flush=True)
                pol, fronts, t_sdp, t_eval = _front(
                    domain, W, grid, episodes=episodes, seeds=seeds,
                    **{**solver, "quadrature": rule},
                )  # fmt: skip
            losses = [metrics.loss(J, R, lw) for J, R in zip(fronts, ref, strict=True)]
            hv = metrics.hypervolume(fronts[0], utopia=domain.utopia, antiutopia=domain.antiutopia)
            distinct = len(metrics.nondominated(fronts[0]))
            tag = ""
            if (*grid, rule) == default:
                tag = " **(default)**"
            elif grid == finest and rule == solver["quadrature"]:
                tag = " (finest = reference)"
            cells = [f"{grid[0]}, {grid[1]}, {grid[2]}{tag}", rule, str(pol.iterations),
                     f"{t_sdp:.2f}", f"{t_eval:.2f}", f"{t_sdp + t_eval:.2f}",
                     f"{losses[0]:.5f}"]  # fmt: skip
            if len(seeds) > 1:
                cells.append(f"{max(losses):.5f}")
            cells += [f"{hv:.4f}", str(distinct)]
            rows.append(cells)
    loss_head = "loss vs finest" + (f" (seed {seeds[0]})" if len(seeds) > 1 else "")
    head = ["storage, release, inflow nodes", "inflow rule", "sweeps", "SDP s", "evaluation s",
            "total s", loss_head]  # fmt: skip
    if len(seeds) > 1:
        head.append(f"max loss, seeds {','.join(map(str, seeds))}")
    head += ["hypervolume", "non-dominated points"]
    title = f"dam{q}, {len(W)} weights, {episodes} evaluation episodes"
    return _markdown(title, head, rows)


def kinks_table(*, episodes: int, seed: int) -> str:
    """dam2: storage grids whose nodes do / do not allow a release of exactly 50, ± kinks."""
    domain = Reservoir(q=2)
    W = sdp.default_weights(2)
    solver = _solver_defaults(2)
    lw = sdp.loss_weights(W, sdp.objective_scale(domain, solver["normalisation"]))
    print("dam2: kinks reference ...", file=sys.stderr, flush=True)
    _, (ref,), _, _ = _front(domain, W, (641, 321, 161), episodes=episodes, seeds=[seed], **solver)
    rows = []
    for grid in [(101, 101, 41), (161, 101, 41), (201, 101, 41), (321, 101, 41)]:
        row = [f"{grid[0]}, {grid[1]}, {grid[2]}", f"{200 / (grid[0] - 1):g}"]
        for kinks in (False, True):
            print(f"dam2: kinks={kinks} {grid} ...", file=sys.stderr, flush=True)
            pol = sdp.sdp_policies(
                domain, W, storage_nodes=grid[0], release_nodes=grid[1], inflow_nodes=grid[2],
                kinks=kinks, **solver,
            )  # fmt: skip
            J, _ = sdp.evaluate_tables(
                domain, pol.tables, pol.grid, episodes=episodes, horizon=100,
                rng=np.random.default_rng(seed),
            )  # fmt: skip
            row.append(f"{metrics.loss(J, ref, lw):.5f}")
        rows.append(row)
    head = ["storage, release, inflow nodes", "storage spacing", "loss without kink candidates",
            "loss with them (default)"]  # fmt: skip
    return _markdown("dam2: the release-50 candidate vs grid alignment (ref. 641, 321, 161)",
                     head, rows)  # fmt: skip


def criteria_table(q: int, *, episodes: int, seed: int) -> str:
    """Compare SDP criteria at the default grid: mean/worst Δ of the scalarised return."""
    domain = Reservoir(q=q)
    W = sdp.default_weights(q)
    d = sdp.defaults(q)
    grid = (d["storage_nodes"], d["release_nodes"], d["inflow_nodes"])
    base_solver = _solver_defaults(q)
    scale = sdp.objective_scale(domain, base_solver["normalisation"])
    lw = sdp.loss_weights(W, scale)
    variants = [("average", 1.0), ("discounted", 0.98), ("discounted", 0.99),
                ("discounted", 0.995), ("discounted", 0.999)]  # fmt: skip
    fronts = {}
    for crit, gamma in variants:
        print(f"dam{q}: criterion {crit} {gamma} ...", file=sys.stderr, flush=True)
        solver = {**base_solver, "criterion": crit, "discount": gamma}
        _, (J,), _, _ = _front(domain, W, grid, episodes=episodes, seeds=[seed], **solver)
        fronts[(crit, gamma)] = J
    base = fronts[(base_solver["criterion"], base_solver["discount"])]
    rows = []
    for (crit, gamma), J in fronts.items():
        delta = np.einsum("wq,wq->w", (J - base) / scale, W)
        name = "average reward (RVI)" if crit == "average" else f"discounted, γ = {gamma}"
        if (crit, gamma) == (base_solver["criterion"], base_solver["discount"]):
            name += " (default)"
        hv = metrics.hypervolume(J, utopia=domain.utopia, antiutopia=domain.antiutopia)
        rows.append([name, f"{delta.mean():+.5f}", f"{delta.min():+.5f}",
                     f"{metrics.loss(J, base, lw):+.5f}", f"{hv:.4f}"])  # fmt: skip
    head = ["criterion", "mean Δ wᵀ(J⊘c)", "worst-weight Δ", "loss vs default", "hypervolume"]
    return _markdown(f"dam{q}: SDP criterion at grid {grid}", head, rows)


def front_table(q: int, *, episodes: int, seed: int) -> str:
    domain = Reservoir(q=q)
    res = sdp.sdp_front(domain, eval_episodes=episodes, seed=seed, cache=False)
    head = [f"w{i + 1}" for i in range(q)] + [f"J{i + 1}" for i in range(q)]
    head += [f"se(J{i + 1})" for i in range(q)]
    rows = [
        [f"{x:.4f}" for x in w] + [f"{x:.4f}" for x in j] + [f"{x:.4f}" for x in se]
        for w, j, se in zip(res.extra["weights"], res.J, res.extra["J_se"], strict=True)
    ]
    return _markdown(f"dam{q}: default SDP front ({res.wall_seconds:.1f} s)", head, rows)


def _markdown(title: str, head, rows) -> str:
    lines = [f"**{title}**", "", "| " + " | ".join(head) + " |",
             "| " + " | ".join("---" for _ in head) + " |"]  # fmt: skip
    lines += ["| " + " | ".join(r) + " |" for r in rows]
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--q", type=int, nargs="+", default=[2, 3], choices=[2, 3, 4])
    ap.add_argument("--ladder", type=_grid, nargs="+", default=[_grid(g) for g in LADDER])
    ap.add_argument("--finest", type=_grid, default=_grid(FINEST))
    ap.add_argument("--episodes", type=int, default=10000)
    ap.add_argument("--seeds", type=int, nargs="+", default=[0])
    ap.add_argument(
        "--quadrature", nargs="+", default=["equiprobable"],
        choices=["equiprobable", "gauss-hermite"], help="inflow rules to tabulate",
    )  # fmt: skip
    ap.add_argument("--criteria", action="store_true", help="also compare the SDP criteria")
    ap.add_argument("--front", action="store_true", help="also print the default fronts")
    ap.add_argument(
        "--kinks", action="store_true", help="also show the effect of the kink candidates (dam2)"
    )
    args = ap.parse_args(argv)
    print(
        f"python {platform.python_version()}, numpy {np.__version__}, "
        f"{platform.machine()}, {platform.processor() or 'unknown cpu'}\n"
    )
    for q in args.q:
        table = convergence_table(
            q, args.ladder, args.finest, episodes=args.episodes, seeds=args.seeds,
            quadratures=args.quadrature,
        )  # fmt: skip
        print(table, flush=True)
        if args.criteria:
            print(criteria_table(q, episodes=args.episodes, seed=args.seeds[0]))
        if args.front:
            print(front_table(q, episodes=args.episodes, seed=args.seeds[0]))
        if args.kinks and q == 2:
            print(kinks_table(episodes=args.episodes, seed=args.seeds[0]))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
