"""LQG sampling throughput: batched ``mopg.estimators.rollout`` vs a plain per-step Python loop.

Both simulate the same ``P`` policies x ``N`` episodes x ``H = 50`` steps of the q-objective LQG
(docs/methods.md §1) and accumulate the same statistics the sampled oracle needs for a G(PO)MDP
gradient: the discounted returns ``R_n``, the trajectory score ``G_n = Σ_t ∇log π(a_t|s_t)`` and
the per-step weighted rewards and cumulative scores. The batched path is one call of ``rollout``
(numpy over all ``P·N`` episodes, a Python loop over ``H`` only); the plain path loops over
policies, episodes and steps in Python with small numpy operations per step.

Throughput is environment steps per second (``P·N·H`` divided by the best wall time of
``--repeats`` runs). The mean returns of both paths are compared with each other and with the
exact finite-horizon value ``LQG.finite_horizon`` (z-scores from the sample standard errors).

    python benchmarks/bench_lqg_sampling.py [--episodes N] [--repeats R] [--q Q] [--policies P]
"""

from __future__ import annotations

import argparse
import platform
import time

import numpy as np

from mopg.bench import lqg_batched as batched
from mopg.bench import lqg_policy_batch as policy_batch
from mopg.bench import plain_loop  # the measured paths live in mopg.bench (mopg bench)
from mopg.domains.lqg import LQG


def best_time(fn, repeats: int):
    best, out = float("inf"), None
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t0)
    return best, out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--episodes", type=int, default=500, help="episodes per policy (default 500)")
    ap.add_argument("--repeats", type=int, default=3, help="timing repeats, best kept (default 3)")
    ap.add_argument("--q", type=int, default=2, help="number of objectives (default 2)")
    ap.add_argument("--policies", type=int, default=5, help="policies in the batch (default 5)")
    ap.add_argument("--horizon", type=int, default=50, help="episode length (default 50)")
    ap.add_argument(
        "--structure", choices=("diagonal", "full"), default="diagonal", help="gain structure"
    )
    ap.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    args = ap.parse_args(argv)
    if min(args.episodes, args.repeats, args.policies, args.horizon) < 1 or args.episodes < 2:
        ap.error("--episodes must be >= 2 and --repeats, --policies, --horizon >= 1")
    if args.q < 2:
        ap.error("--q must be >= 2")

    domain = LQG(q=args.q, horizon=args.horizon)
    theta = policy_batch(domain, args.policies, args.structure)
    P, N, H = theta.shape[0], args.episodes, args.horizon
    steps = P * N * H

    t_b, (R_b, G_b) = best_time(
        lambda: batched(domain, args.structure, theta, N, H, args.seed), args.repeats
    )
    t_l, (R_l, G_l) = best_time(
        lambda: plain_loop(domain, args.structure, theta, N, H, args.seed + 1), args.repeats
    )

    print(
        f"LQG q={args.q}, {args.structure} K, {P} policies x {N} episodes x {H} steps "
        f"= {steps} steps per run, best of {args.repeats}"
    )
    print(f"python {platform.python_version()}, numpy {np.__version__}, {platform.machine()}")
    print()
    print(f"{'method':<34}{'best time [s]':>15}{'steps/s':>15}")
    print(f"{'batched rollout (mopg)':<34}{t_b:>15.4f}{steps / t_b:>15.4g}")
    print(f"{'plain per-episode per-step loop':<34}{t_l:>15.4f}{steps / t_l:>15.4g}")
    print(f"{'speed-up (batched / loop)':<34}{'':>15}{t_l / t_b:>15.1f}")
    print()

    # statistical agreement: mean returns per policy and objective, and mean score (should be ~0)
    J_exact = domain.finite_horizon(theta, args.structure, horizon=H)
    m_b, se_b = R_b.mean(1), R_b.std(1, ddof=1) / np.sqrt(N)
    m_l, se_l = R_l.mean(1), R_l.std(1, ddof=1) / np.sqrt(N)
    z_bl = (m_b - m_l) / np.sqrt(se_b**2 + se_l**2)
    z_be = (m_b - J_exact) / se_b
    z_le = (m_l - J_exact) / se_l
    print("mean returns ± standard error per policy and objective; exact = LQG.finite_horizon")
    print(f"{'policy':>6}{'obj':>5}{'batched':>24}{'loop':>24}{'exact':>12}{'z(b-l)':>9}")
    for p in range(P):
        for i in range(domain.q):
            print(
                f"{p:>6}{'J' + str(i + 1):>5}{m_b[p, i]:>14.3f} ± {se_b[p, i]:<7.3f}"
                f"{m_l[p, i]:>14.3f} ± {se_l[p, i]:<7.3f}{J_exact[p, i]:>12.3f}{z_bl[p, i]:>9.2f}"
            )
    print(
        f"max |z| over policies x objectives: batched-vs-loop {np.abs(z_bl).max():.2f}, "
        f"batched-vs-exact {np.abs(z_be).max():.2f}, loop-vs-exact {np.abs(z_le).max():.2f}"
    )
    gz_b = np.abs(G_b.mean(1) / (G_b.std(1, ddof=1) / np.sqrt(N))).max()
    gz_l = np.abs(G_l.mean(1) / (G_l.std(1, ddof=1) / np.sqrt(N))).max()
    print(f"max |z| of the mean score (E[G] = 0): batched {gz_b:.2f}, loop {gz_l:.2f}")
    n_tests = z_bl.size
    limit = 4.0
    ok = max(np.abs(z_bl).max(), np.abs(z_be).max(), np.abs(z_le).max()) < limit
    print(
        f"agreement ({n_tests} returns each, |z| < {limit:g}): "
        + ("OK" if ok else "MISMATCH — investigate")
    )
    return 0 if ok else 1


if __name__ == "__main__":
    raise SystemExit(main())
