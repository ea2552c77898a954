"""Reservoir (dam3) sampling throughput: mopg's batched ``rollout`` vs MO-Gymnasium one step at a time.

Both paths simulate the 3-objective water reservoir (docs/methods.md §2; MO-Gymnasium's
``water-reservoir-v0`` with ``nO=3``, which has the same dynamics, see ``tests/test_gym.py``)
under the same linear-Gaussian policy ``a = θᵀφ(s) + σ ξ`` with mopg's paper features
``φ(s) = [1, exp(−|s − c_i|/w_i)]`` and fixed ``σ = 0.1`` (``Reservoir(3).policy()``):

1. **mopg** — one call of ``mopg.estimators.rollout(Reservoir(3), ...)`` per batch size in
   ``--episodes`` (default 1,000 and 10,000, the evaluation protocol's episodes per policy): all
   episodes advance together (numpy), the only Python loop is over the ``horizon`` steps. Each
   size is timed twice: sampling only (``scores=False``, the same work as path 2) and with the
   trajectory scores ``Σ_t ∇log π`` that a gradient estimate needs (``scores=True``, more work
   than path 2); then ``Reservoir.evaluate_policies`` (the evaluation protocol's own loop, the
   same numbers as the sampling-only rollout, bit for bit, with every array allocated once);
2. **MO-Gymnasium** — the usual Gymnasium loop: ``env.reset(seed=...)`` then ``env.step`` one step
   at a time, the action computed from the observation with the same ``φ`` and ``θ``; timed
   before and after the mopg paths, and the ratio uses the fastest of those runs;
3. (information only) **adapter** — ``rollout`` on ``make_gym_domain("water-reservoir-v0")``,
   i.e. MO-Gymnasium's environments in a ``MOSyncVectorEnv``, to show that a vector of Python
   environments does not remove the per-step cost.

Throughput is environment steps per second: ``episodes × horizon`` over the best wall time of
``--mopg-repeats`` runs (path 1), or the steps of ``--gym-steps`` over the best of
``2 × --repeats`` runs (path 2; path 3 ``--repeats``).
One core: ``OMP_NUM_THREADS=1`` and ``OPENBLAS_NUM_THREADS=1`` are set before numpy is imported
(numpy runs one thread); ``--pin CPU`` also pins the process to one CPU (on a shared machine pick
an idle one). The paths run one after the other in the same process, so the ratio does not depend
on the machine's speed, but it does on load that changes during the run. The script prints every
rate, its ratio to path 2, the like-for-like verdicts against the 1,000× target, and the mean
per-step-average returns of the largest mopg batch and of path 2 with z-scores (independent random
streams: statistical, not bit-for-bit, agreement).

    python benchmarks/bench_reservoir_vs_mogym.py [--episodes 1000 10000] [--horizon 100]
        [--gym-steps 20000] [--repeats 3] [--mopg-repeats 10] [--seed 0] [--no-adapter]
        [--pin CPU]

Needs MO-Gymnasium (``pip install 'mopg[gym]'``).
"""

from __future__ import annotations

import os

os.environ["OMP_NUM_THREADS"] = "1"
os.environ["OPENBLAS_NUM_THREADS"] = "1"
os.environ["MKL_NUM_THREADS"] = "1"

import argparse
import platform
import sys
import time

import numpy as np

from mopg.bench import SIGMA_DAM as SIGMA
from mopg.bench import THETA_DAM as THETA
from mopg.bench import run_evaluation, run_mogym, run_mopg  # the paths `mopg bench` measures
from mopg.estimators import rollout


def pin_one_core(cpu: int | None) -> str:
    if cpu is None:
        return "single-threaded BLAS, not pinned (--pin CPU pins the process)"
    if not hasattr(os, "sched_setaffinity"):
        return "not pinned (no sched_setaffinity on this OS)"
    os.sched_setaffinity(0, {cpu})
    return f"pinned to CPU {cpu}"


def run_adapter(steps: int, horizon: int, seed: int) -> tuple[float, int]:
    from mopg.domains.gym import make_gym_domain
    from mopg.domains.reservoir import PAPER_CENTRES, PAPER_WIDTHS

    dom = make_gym_domain(
        "water-reservoir-v0", env_kwargs={"nO": 3}, horizon=horizon, features="rbf",
        centres=list(PAPER_CENTRES), widths=list(PAPER_WIDTHS),
    )  # fmt: skip
    episodes = max(1, steps // horizon)
    rng = np.random.default_rng(seed)
    dom.reset(episodes, rng)  # build the vector env outside the timing
    t0 = time.perf_counter()
    rollout(
        dom, dom.policy(sigma=SIGMA), THETA[None], episodes=episodes, horizon=horizon, rng=rng,
        scores=True,
    )  # fmt: skip
    wall = time.perf_counter() - t0
    dom.close()
    return wall, episodes * horizon


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument(
        "--episodes", type=int, nargs="+", default=[1000, 10000],
        help="mopg batch sizes, episodes side by side (default 1000 10000)",
    )  # fmt: skip
    ap.add_argument("--horizon", type=int, default=100, help="steps per episode (default 100)")
    ap.add_argument(
        "--gym-steps", type=int, default=20000, help="MO-Gymnasium steps timed (default 20000)"
    )
    ap.add_argument(
        "--repeats", type=int, default=3, help="MO-Gymnasium paths: best of R runs (default 3)"
    )
    ap.add_argument(
        "--mopg-repeats", type=int, default=10, help="mopg paths: best of R runs (default 10)"
    )
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--no-adapter", action="store_true", help="skip the adapter measurement")
    ap.add_argument("--pin", type=int, metavar="CPU", help="pin the process to this CPU")
    args = ap.parse_args(argv)
    try:
        import mo_gymnasium
    except ImportError:
        print("this benchmark needs MO-Gymnasium: pip install 'mopg[gym]'", file=sys.stderr)
        return 2

    pinned = pin_one_core(args.pin)
    H = args.horizon
    print(
        f"dam3, linear-Gaussian policy on the paper features, sigma={SIGMA}, horizon {H}; "
        f"python {platform.python_version()}, numpy {np.__version__}, "
        f"mo-gymnasium {mo_gymnasium.__version__}; {pinned}"
    )
    run_mopg(10, H, args.seed)  # warm-up
    # MO-Gymnasium first and last: the ratio uses the faster of the two, so load that changes
    # during the run cannot flatter mopg
    gym_runs = [run_mogym(args.gym_steps, H, args.seed + 100 + i) for i in range(args.repeats)]
    mopg_rows = []
    for n_ep in args.episodes:
        for scores in (False, True):
            t, R = min(
                (run_mopg(n_ep, H, args.seed + i, scores) for i in range(args.mopg_repeats)),
                key=lambda x: x[0],
            )
            mopg_rows.append((n_ep, scores, t, R))
    evals = {n: min(run_evaluation(n, args.seed + i) for i in range(args.mopg_repeats))
             for n in args.episodes}  # fmt: skip
    gym_runs += [run_mogym(args.gym_steps, H, args.seed + 200 + i) for i in range(args.repeats)]
    t_gym, R_gym, gym_steps = min(gym_runs, key=lambda x: x[0])
    rate_gym = gym_steps / t_gym

    print(f"\n{'path':62s} {'steps':>9s} {'best s':>9s} {'steps/s':>11s} {'ratio':>7s}")
    print(
        f"{'MO-Gymnasium water-reservoir-v0, one step at a time':62s} {gym_steps:9d} "
        f"{t_gym:9.4f} {rate_gym:11.4g} {'1x':>7s}"
    )
    ratios = {}
    for n_ep, scores, t, _ in mopg_rows:
        what = "sampling + scores (learning)" if scores else "sampling only (as MO-Gym)"
        label = f"mopg rollout, {n_ep} episodes batched, {what}"
        ratio = n_ep * H / t / rate_gym
        ratios[n_ep, scores] = ratio
        print(f"{label:62s} {n_ep * H:9d} {t:9.4f} {n_ep * H / t:11.4g} {ratio:6.0f}x")
    for n_ep, t in evals.items():
        label = f"mopg evaluate_policies, {n_ep} episodes (evaluation protocol)"
        ratio = n_ep * 100 / t / rate_gym
        ratios[n_ep, "evaluation"] = ratio
        print(f"{label:62s} {n_ep * 100:9d} {t:9.4f} {n_ep * 100 / t:11.4g} {ratio:6.0f}x")
    if not args.no_adapter:
        t_ad, ad_steps = min(
            (run_adapter(args.gym_steps, H, args.seed + 300 + i) for i in range(args.repeats)),
            key=lambda x: x[0],
        )
        label = "mopg rollout on the gym adapter (MOSyncVectorEnv)"
        print(
            f"{label:62s} {ad_steps:9d} {t_ad:9.4f} {ad_steps / t_ad:11.4g} "
            f"{ad_steps / t_ad / rate_gym:6.1f}x"
        )
    print("\nlike-for-like (sampling only) against the 1,000x target:")
    for n_ep in args.episodes:
        for kind, name in ((False, "rollout"), ("evaluation", "evaluate_policies")):
            ratio = ratios[n_ep, kind]
            verdict = "meets" if ratio >= 1000 else "misses"
            print(f"  {n_ep:>6d} episodes, {name}: {ratio:,.0f}x ({verdict} it)")

    R_mopg = mopg_rows[-1][3]  # the largest batch, with scores
    se = np.sqrt(R_mopg.var(0, ddof=1) / len(R_mopg) + R_gym.var(0, ddof=1) / len(R_gym))
    z = (R_mopg.mean(0) - R_gym.mean(0)) / np.maximum(se, 1e-12)
    print("\nmean per-step-average returns (flooding, irrigation, hydropower):")
    print(f"  mopg          {np.array2string(R_mopg.mean(0), precision=4)}")
    print(f"  MO-Gymnasium  {np.array2string(R_gym.mean(0), precision=4)}")
    print(f"  z             {np.array2string(z, precision=2)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
