"""``mopg bench``: throughput and scaling of mopg's hot paths, measured as ratios within one run.

Every figure is a ratio (or a slope) measured in the same process, so it depends little on the
speed of the machine; absolute rates are printed beside them for reference. Sections:

* **reservoir** (dam3, docs/methods.md §2; ``10⁴`` episodes × 100 steps, one linear-Gaussian
  policy on the paper's features, ``σ = 0.1``): the evaluation protocol's sampling
  (``Reservoir.evaluate_policies``), the batched rollout (:func:`mopg.estimators.rollout`,
  with trajectory scores and without; without, it hands off to the reservoir's own loop,
  ``Reservoir.simulate_returns``, with the same numbers), the **RNG floor** (the
  two normal draws per episode-step that any simulation of this model needs, from the same kind
  of generator, and nothing else) and **MO-Gymnasium's loop** (``water-reservoir-v0`` with
  ``nO=3`` stepped one step at a time, :func:`run_mogym`; timed before and after the mopg paths,
  the fastest run kept, so load that changes during the run cannot flatter mopg);
* **lqg sampling** (docs/methods.md §1, §4): the sampled oracle's rollout (G(PO)MDP online) against
  a per-episode, per-step Python loop computing the same statistics (:func:`plain_loop`);
* **exact oracle**: policies per second for ``J``, ``DJ`` and ``HJ`` (closed forms of
  docs/methods.md §1) at ``q = 2, 3, 5``;
* **runs**: one exact Table I row (RA on the 2-objective LQG, the paper's Table I) and one PMGA
  iteration (docs/methods.md §9; exact lqg3, sampled lqg2) through the runner;
* **scaling**: the sampled LQG oracle's time against ``q``, the policies ``P``, the episodes ``N``
  and the horizon ``H``, each varied alone, with the fitted log-log slope (1 = linear);
* **mujoco** (``mo-hopper-2d-v4``, :func:`bench_mujoco`): mopg's rollout of a batch of episodes
  on every core (the gym domain option ``workers="auto"``) and in-process, against one plain
  single-environment loop (``env.step`` in a Python loop, the same fixed action), in interleaved
  rounds; the headline ``mujoco_vs_loop`` is the all-cores rate over the loop's. Skipped, with a
  note, when MuJoCo is not importable.

The BLAS under numpy is kept to one thread while it runs (``threadpoolctl``), as MO-Gymnasium's
loop runs on one.
"""

from __future__ import annotations

import json
import os
import platform
import subprocess
import sys
import time
import warnings
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from mopg.domains.lqg import LQG
from mopg.domains.lqg_oracle import ExactLQGOracle, lqg_policy
from mopg.domains.reservoir import Reservoir
from mopg.estimators import rollout
from mopg.experiments.configs import apply_sets, default_config
from mopg.experiments.runner import run_config
from mopg.oracles import SampledOracle
from mopg.pgpe import deterministic_returns
from mopg.policies import LinearGaussianPolicy

#: the dam3 release policy used by every reservoir path (a release that grows with the storage)
THETA_DAM = np.array([50.0, -40.0, -10.0, 30.0, 80.0])
SIGMA_DAM = 0.1


def _best(fn: Callable[[], Any], repeats: int) -> float:
    """Best wall time of ``repeats`` calls of ``fn``."""
    best = float("inf")
    for _ in range(max(1, repeats)):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def _median_ratio(numerators: list[float], denominators: list[float]) -> float:
    """The median over rounds of each round's own ratio: runs of one round met the same load,
    so a round where the whole machine was slow moves it less than a ratio of the best runs."""
    return float(np.median(np.asarray(numerators) / np.asarray(denominators)))


# --------------------------------------------------------------------------------------------
# reservoir
# --------------------------------------------------------------------------------------------
def rng_floor(episodes: int, horizon: int, seed: int = 0) -> float:
    """Wall time of the draws alone: two ``standard_normal(episodes)`` per step, one generator."""
    rng = np.random.default_rng(seed)
    out = np.empty(episodes)
    t0 = time.perf_counter()
    for _ in range(horizon):
        rng.standard_normal(out=out)
        rng.standard_normal(out=out)
    return time.perf_counter() - t0


def run_mogym(steps: int, horizon: int, seed: int) -> tuple[float, np.ndarray, int]:
    """MO-Gymnasium's ``water-reservoir-v0`` (``nO=3``) one step at a time, in a Python loop.

    The action is computed from the observation with mopg's features and :data:`THETA_DAM`
    plus ``σ = 0.1`` Gaussian noise. Returns ``(wall seconds, per-step-average returns
    [episodes, 3], steps simulated)``.
    """
    import mo_gymnasium as mo_gym

    with warnings.catch_warnings():  # DamEnv's float64 reward bounds in a float32 Box
        warnings.simplefilter("ignore", UserWarning)
        env = mo_gym.make("water-reservoir-v0", nO=3, time_limit=horizon)
    phi = Reservoir(3).phi
    rng = np.random.default_rng(seed)
    episodes = max(1, steps // horizon)
    returns = np.zeros((episodes, 3))
    t0 = time.perf_counter()
    for n in range(episodes):
        obs, _ = env.reset(seed=int(rng.integers(2**31 - 1)))
        for _ in range(horizon):
            a = (
                float(phi(np.asarray(obs, dtype=float)) @ THETA_DAM)
                + SIGMA_DAM * rng.standard_normal()
            )
            obs, r, _, _, _ = env.step(np.array([a]))
            returns[n] += r
    wall = time.perf_counter() - t0
    env.close()
    return wall, returns / horizon, episodes * horizon


def run_mopg(
    episodes: int, horizon: int, seed: int, scores: bool = True
) -> tuple[float, np.ndarray]:
    """One :func:`mopg.estimators.rollout` of the dam3 policy: ``(wall seconds, R[N, 3])``."""

    dom = Reservoir(3, horizon=horizon)
    policy = dom.policy(sigma=SIGMA_DAM)
    rng = np.random.default_rng(seed)
    t0 = time.perf_counter()
    batch = rollout(
        dom, policy, THETA_DAM[None], episodes=episodes, horizon=horizon, rng=rng, scores=scores
    )
    return time.perf_counter() - t0, batch.returns[0]


def run_evaluation(episodes: int, seed: int, crn: bool = False) -> float:
    """Wall time of ``Reservoir(3).evaluate_policies`` of the dam3 policy (100-step episodes)."""

    dom = Reservoir(3)
    policy = dom.policy(sigma=SIGMA_DAM)
    t0 = time.perf_counter()
    dom.evaluate_policies(
        policy, THETA_DAM[None], episodes=episodes, rng=np.random.default_rng(seed), crn=crn
    )
    return time.perf_counter() - t0


def bench_reservoir(
    quick: bool,
    *,
    episodes: int = 10_000,
    repeats: int | None = None,
    gym_steps: int | None = None,
) -> dict[str, Any]:
    """Evaluation sampling, rollouts, the RNG floor and MO-Gymnasium, dam3, 10⁴ episodes of the
    evaluation protocol's 100 steps.

    ``repeats`` rounds each run the floor, the evaluation (then the floor again, the faster
    kept) and the two rollouts back to back; a ratio to the floor is the median of the rounds'
    ratios, a rate the best round's. MO-Gymnasium runs ``gym_steps`` steps, 2 (quick) or 3
    times before the rounds and as many after them, the fastest kept.
    """
    N, H = int(episodes), 100
    reps = (10 if quick else 25) if repeats is None else int(repeats)
    gym_reps = 2 if quick else 3
    if gym_steps is None:
        gym_steps = 3_000 if quick else 20_000
    try:
        import mo_gymnasium  # noqa: F401

        have_gym = True
    except ImportError:
        have_gym = False
    run_evaluation(min(N, 100), 0)  # warm-up
    run_mopg(min(N, 100), H, 0)
    gym = [run_mogym(gym_steps, H, 100 + i) for i in range(gym_reps)] if have_gym else []
    # rounds of back-to-back runs: each round's ratios compare like with like under the same
    # load; the reported ratio to the floor is the median over rounds, the rates the best runs
    t: dict[str, list[float]] = {"floor": [], "evaluation": [], "sampling": [], "scores": []}
    for i in range(reps):
        t["floor"].append(rng_floor(N, H, i))
        t["evaluation"].append(run_evaluation(N, i))
        t["floor"][-1] = min(t["floor"][-1], rng_floor(N, H, i))
        t["sampling"].append(run_mopg(N, H, i, scores=False)[0])
        t["scores"].append(run_mopg(N, H, i, scores=True)[0])
    floor, evaluation = min(t["floor"]), min(t["evaluation"])
    sampling, scores = min(t["sampling"]), min(t["scores"])

    def vs_floor(key: str) -> float:
        return _median_ratio(t["floor"], t[key])

    gym += [run_mogym(gym_steps, H, 200 + i) for i in range(gym_reps)] if have_gym else []
    steps = N * H
    out: dict[str, Any] = {
        "episodes": N,
        "horizon": H,
        "steps_per_s": {
            "rng_floor": steps / floor,
            "evaluation": steps / evaluation,
            "rollout_sampling": steps / sampling,
            "rollout_scores": steps / scores,
        },
        "reservoir_vs_rng_floor": vs_floor("evaluation"),
        "rollout_vs_rng_floor": vs_floor("sampling"),
        "rollout_scores_vs_rng_floor": vs_floor("scores"),
    }
    if gym:
        t_gym, _, n_gym = min(gym, key=lambda g: g[0])
        rate = n_gym / t_gym
        out["steps_per_s"]["mogym_loop"] = rate
        out["reservoir_vs_mogym"] = steps / evaluation / rate
        out["rollout_vs_mogym"] = steps / sampling / rate
        out["rollout_scores_vs_mogym"] = steps / scores / rate
    else:
        out["reservoir_vs_mogym"] = None
        out["note"] = "MO-Gymnasium is not installed (pip install 'mopg[gym]'): no gym ratio"
    return out


# --------------------------------------------------------------------------------------------
# LQG
# --------------------------------------------------------------------------------------------
def lqg_policy_batch(domain: Any, n: int, structure: str = "diagonal") -> np.ndarray:
    """``n`` stable gains spread between the single-objective optima (weighted-sum gains)."""
    w = np.zeros((n, domain.q))
    t = np.linspace(0.0, 1.0, n)
    w[:, 0] = t
    w[:, 1:] = ((1.0 - t) / (domain.q - 1))[:, None]
    k = domain.weighted_sum_gains(w)
    if structure == "diagonal":
        return k
    K = np.zeros((n, domain.q, domain.q))
    idx = np.arange(domain.q)
    K[:, idx, idx] = k
    K[:, 0, 1] = 0.02  # a small off-diagonal entry so the full structure is exercised
    return K.transpose(0, 2, 1).reshape(n, -1)  # column-major vec(K)


def plain_loop(
    domain: Any, structure: str, theta: np.ndarray, episodes: int, horizon: int, seed: int
) -> tuple[np.ndarray, np.ndarray]:
    """One episode at a time, one step at a time: the textbook implementation of the LQG
    sampling a G(PO)MDP estimate needs (returns ``R[P, N, q]`` and scores ``G[P, N, d]``).

    The reward uses the cost matrices ``Q_i``, ``R_i`` directly (not ``LQG.step``), the score is
    ``∇_K log N(a; K s, σ²I) = (a − Ks) sᵀ / σ²`` (diagonal part or column-major vec).
    """
    rng = np.random.default_rng(seed)
    q, g, sig = domain.q, domain.gamma, domain.sigma
    v = sig * sig
    Qm, Rm, s0 = domain.Q, domain.R, domain.s0
    P = theta.shape[0]
    d = theta.shape[1]
    R = np.zeros((P, episodes, q))
    G = np.zeros((P, episodes, d))
    rw = np.empty((P, episodes, horizon, q))
    C = np.empty((P, episodes, horizon, d))
    for p in range(P):
        K = np.diag(theta[p]) if structure == "diagonal" else theta[p].reshape(q, q).T
        for n in range(episodes):
            s = s0.copy()
            ret = np.zeros(q)
            gsum = np.zeros(d)
            for t in range(horizon):
                mu = K @ s
                a = mu + sig * rng.standard_normal(q)
                e = (a - mu) / v
                score = e * s if structure == "diagonal" else np.outer(e, s).ravel(order="F")
                gsum += score
                r = -(Qm @ s @ s + Rm @ a @ a) * g**t
                ret += r
                rw[p, n, t] = r
                C[p, n, t] = gsum
                s = s + a
            R[p, n] = ret
            G[p, n] = gsum
    return R, G


def lqg_batched(
    domain: Any, structure: str, theta: np.ndarray, episodes: int, horizon: int, seed: int
) -> tuple[np.ndarray, np.ndarray]:
    """What the sampled oracle does for a first-order G(PO)MDP estimate: one batched rollout."""

    batch = rollout(
        domain, lqg_policy(domain, structure), theta, episodes=episodes, horizon=horizon,
        rng=np.random.default_rng(seed), gpomdp=True, scores=True,
    )  # fmt: skip
    return batch.returns, batch.score_sum


def bench_lqg_sampling(quick: bool) -> dict[str, Any]:
    """Batched LQG sampling against :func:`plain_loop` (q = 2, diagonal gains, H = 50)."""

    P, H = (2, 50) if quick else (5, 50)
    n_loop, n_batch = (40, 2_000) if quick else (200, 5_000)
    dom = LQG(q=2, horizon=H)
    theta = lqg_policy_batch(dom, P)
    t_batch = _best(lambda: lqg_batched(dom, "diagonal", theta, n_batch, H, 0), 3)
    t_loop = _best(lambda: plain_loop(dom, "diagonal", theta, n_loop, H, 1), 1 if quick else 2)
    rate_b, rate_l = P * n_batch * H / t_batch, P * n_loop * H / t_loop
    return {
        "policies": P, "horizon": H, "episodes_batched": n_batch, "episodes_loop": n_loop,
        "steps_per_s": {"batched": rate_b, "loop": rate_l}, "lqg_vs_loop": rate_b / rate_l,
    }  # fmt: skip


def bench_exact(quick: bool) -> dict[str, Any]:
    """Exact-oracle policies per second for J (order 0), DJ (1) and HJ (2), full K."""

    P = 20 if quick else 100
    out: dict[str, Any] = {"policies": P, "structure": "full"}
    for q in (2, 3, 5):
        dom = LQG(q=q)
        oracle = ExactLQGOracle(dom, structure="full")
        k = lqg_policy_batch(dom, P)
        theta = np.zeros((P, q, q))
        theta[:, np.arange(q), np.arange(q)] = k
        theta = theta.transpose(0, 2, 1).reshape(P, -1)
        row = {}
        for order, name in ((0, "J"), (1, "DJ"), (2, "HJ")):
            t = _best(lambda o=order, f=oracle, th=theta: f(th, order=o), 3)
            row[name] = P / t
        out[f"q{q}"] = row
    return out


# --------------------------------------------------------------------------------------------
# whole runs and scaling
# --------------------------------------------------------------------------------------------
def _run_wall(domain: str, algorithm: str, setting: str, sets: list[str]) -> dict[str, Any]:

    config = apply_sets(default_config(domain, algorithm, setting), sets)
    t0 = time.perf_counter()
    out = run_config(config)
    s = out.summary
    return {
        "wall_seconds": time.perf_counter() - t0,
        "loss": s["loss"],
        "iterations": s["iterations"],
    }


def bench_runs(quick: bool) -> dict[str, Any]:
    """One exact Table I row (RA ex. 2-obj) and the time of one PMGA iteration (exact lqg3 and
    sampled lqg2): the wall-time difference of two runs, ``k`` iterations apart, over ``k``."""
    row = _run_wall("lqg2", "ra", "exact", [])
    k = 10 if quick else 40
    out: dict[str, Any] = {"table1_ra_exact_2obj": row}
    for domain, setting in (("lqg3", "exact"), ("lqg2", "sampled")):
        _run_wall(domain, "pmga", setting, ["iterations=1"])  # warm-up (imports, caches)
        a = _run_wall(domain, "pmga", setting, ["iterations=1"])
        b = _run_wall(domain, "pmga", setting, [f"iterations={1 + k}"])
        per_it = max(b["wall_seconds"] - a["wall_seconds"], 0.0) / k
        out[f"pmga_{setting}_{domain}_seconds_per_iteration"] = per_it
    return out


def _slope(x: list[float], t: list[float]) -> float:
    """Least-squares slope of ``log t`` against ``log x``."""
    return float(np.polyfit(np.log(x), np.log(t), 1)[0])


def bench_scaling(quick: bool) -> dict[str, Any]:
    """Sampled LQG oracle (G(PO)MDP, diagonal K) time against q, P, N and H, one at a time."""

    base = {"q": 2, "P": 4, "N": 500, "H": 50}
    grids = {
        "q": [2, 3, 5, 8],
        "P": [2, 8, 32],
        "N": [250, 1_000, 4_000],
        "H": [25, 50, 100, 200],
    }
    if quick:
        grids = {"q": [2, 3, 5], "P": [2, 8], "N": [250, 1_000], "H": [25, 100]}
    out: dict[str, Any] = {"base": base}
    for name, values in grids.items():
        times = []
        for v in values:
            c = {**base, name: v}
            dom = LQG(q=c["q"], horizon=c["H"])
            oracle = SampledOracle(
                dom, lqg_policy(dom, "diagonal"), episodes=c["N"], horizon=c["H"],
                estimator="gpomdp",
            )  # fmt: skip
            theta = lqg_policy_batch(dom, c["P"])
            rng = np.random.default_rng(0)
            times.append(_best(lambda o=oracle, th=theta, g=rng: o(th, order=1, rng=g), 3))
        out[name] = {"values": values, "seconds": times, "slope": _slope(values, times)}
    return out


# --------------------------------------------------------------------------------------------
# MuJoCo
# --------------------------------------------------------------------------------------------
#: the MuJoCo environment of :func:`bench_mujoco` (MORL-Baselines' published hopper runs)
MUJOCO_ENV = "mo-hopper-2d-v4"


def run_gym_loop(env_id: str, steps: int, seed: int) -> float:
    """Steps per second of one MO-Gymnasium environment stepped ``steps`` times in a Python
    loop with the zero action, reset (seeded) whenever its episode ends."""
    import mo_gymnasium as mo_gym

    env = mo_gym.make(env_id)
    action = np.zeros(env.action_space.shape, dtype=env.action_space.dtype)
    rng = np.random.default_rng(seed)
    env.reset(seed=int(rng.integers(2**31 - 1)))
    t0 = time.perf_counter()
    for _ in range(steps):
        _, _, terminated, truncated, _ = env.step(action)
        if terminated or truncated:
            env.reset(seed=int(rng.integers(2**31 - 1)))
    wall = time.perf_counter() - t0
    env.close()
    return steps / wall


def run_gym_loops(env_id: str, steps: int, count: int, seed: int) -> float:
    """The summed steps per second of ``count`` :func:`run_gym_loop` s run at once, each in a
    process of its own: what the machine's cores give to independent loops (the ceiling of a
    parallel rollout)."""
    root = str(Path(__file__).resolve().parents[1])  # the directory holding the mopg package
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(
        p for p in (root, os.environ.get("PYTHONPATH", "")) if p)}  # fmt: skip
    code = ("import sys; from mopg.bench import run_gym_loop; print('ready', flush=True); "
            "sys.stdin.readline(); print(run_gym_loop(sys.argv[1], int(sys.argv[2]), "
            "int(sys.argv[3])), flush=True)")  # fmt: skip
    procs = [
        subprocess.Popen([sys.executable, "-c", code, env_id, str(steps), str(seed + k)],
                         stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True, env=env)
        for k in range(count)
    ]  # fmt: skip
    try:
        for proc in procs:  # every loop imported, then all start together
            assert proc.stdout is not None and proc.stdout.readline().strip() == "ready"
        for proc in procs:
            assert proc.stdin is not None
            proc.stdin.write("go\n")
            proc.stdin.flush()
        rates = [float(proc.communicate(timeout=600)[0]) for proc in procs]
    finally:
        for proc in procs:
            if proc.poll() is None:
                proc.kill()
                proc.wait()
    return float(sum(rates))


def run_gym_rollout(domain: Any, episodes: int, seed: int) -> tuple[int, float]:
    """One batch of ``episodes`` episodes of the deterministic controller ``θ = 0`` (the zero
    action, the plain loop's) through mopg's rollout (the parameter-exploring oracle's
    :func:`~mopg.pgpe.deterministic_returns`): ``(environment steps, wall seconds)``."""
    policy: LinearGaussianPolicy = domain.policy(variance="fixed")
    theta = np.zeros((int(episodes), policy.d))
    t0 = time.perf_counter()
    _, steps = deterministic_returns(domain, policy, theta, horizon=domain.horizon,
                                     rng=np.random.default_rng(seed))  # fmt: skip
    return steps, time.perf_counter() - t0


def bench_mujoco(
    quick: bool,
    *,
    episodes: int | None = None,
    loop_steps: int | None = None,
    repeats: int | None = None,
    workers: int | str = "auto",
) -> dict[str, Any]:
    """``mo-hopper-2d-v4``: mopg's rollout of ``episodes`` episodes (default 64, the pool's
    ``max_envs``) of the zero-action controller with ``workers`` processes (default one per
    core) and in-process, against one plain loop of the same action.

    After a warm-up (which makes the environments and starts the workers), ``repeats`` rounds
    each run the loop for ``loop_steps`` steps (about as many as a rollout takes), the
    in-process rollout and the parallel one, back to back, so that every kind meets the same
    machine; the fastest run of each kind is kept. ``mujoco_vs_loop`` is the all-cores rate
    over the loop's, ``parallel_vs_serial`` the speed-up over the in-process rollout,
    ``per_core_vs_loop`` the all-cores rate per process over the loop's; ``rounds`` lists every
    round's rates. Each round also runs one loop per process at once, in processes of their own
    (:func:`run_gym_loops`): ``loops_vs_loop``, their summed rate over one loop's, is what the
    machine gives independent loops, the ceiling of ``mujoco_vs_loop``.

    On a shared (virtual) machine the rate of a second-long run moves by a third from one round
    to the next, so the fastest of 9 rounds is kept by default, and ``paired`` gives the
    medians over the rounds of each round's own ratios (the all-cores rollout over that round's
    loop, and over that round's independent loops: ``of_ceiling``), with ``loop_spread``, the
    fastest loop's rate over the slowest's: how steady the machine was."""
    try:
        import mo_gymnasium  # noqa: F401
        import mujoco  # noqa: F401
    except ImportError as exc:
        return {
            "env": MUJOCO_ENV,
            "mujoco_vs_loop": None,
            "note": f"MuJoCo is not importable ({exc}; pip install 'mopg[mujoco]'): skipped",
        }
    from mopg.domains.gym import make_gym_domain  # deferred: only this section builds one

    N = (16 if quick else 64) if episodes is None else int(episodes)
    steps = (3_000 if quick else 10_000) if loop_steps is None else int(loop_steps)
    reps = (2 if quick else 9) if repeats is None else int(repeats)
    serial = make_gym_domain(MUJOCO_ENV)
    parallel = make_gym_domain(MUJOCO_ENV, workers=workers)
    rounds: dict[str, list[float]] = {"loop": [], "rollout_serial": [], "rollout_parallel": [],
                                      "loops": []}  # fmt: skip
    try:
        run_gym_loop(MUJOCO_ENV, min(steps, 1_000), 0)  # warm-up
        for domain in (serial, parallel):
            run_gym_rollout(domain, N, 0)
        for i in range(reps):
            rounds["loop"].append(run_gym_loop(MUJOCO_ENV, steps, 10 + i))
            for key, domain in (("rollout_serial", serial), ("rollout_parallel", parallel)):
                n, t = run_gym_rollout(domain, N, 1 + i)
                rounds[key].append(n / t)
            rounds["loops"].append(run_gym_loops(MUJOCO_ENV, steps, int(parallel.workers), 20))
    finally:
        serial.close()
        parallel.close()
    rates = {key: max(values) for key, values in rounds.items()}
    n_workers = int(parallel.workers)
    par, loop = rates["rollout_parallel"], rates["loop"]
    return {
        "env": MUJOCO_ENV,
        "episodes": N,
        "workers": n_workers,
        "cpus": os.cpu_count(),
        "steps_per_s": rates,
        "mujoco_vs_loop": par / loop,
        "parallel_vs_serial": par / rates["rollout_serial"],
        "per_core_vs_loop": par / n_workers / loop,
        "serial_vs_loop": rates["rollout_serial"] / loop,
        "loops_vs_loop": rates["loops"] / loop,
        "paired": {
            "mujoco_vs_loop": _median_ratio(rounds["rollout_parallel"], rounds["loop"]),
            "of_ceiling": _median_ratio(rounds["rollout_parallel"], rounds["loops"]),
            "loop_spread": rates["loop"] / min(rounds["loop"]),
        },
        "rounds": rounds,
    }


# --------------------------------------------------------------------------------------------
# command
# --------------------------------------------------------------------------------------------
def run(quick: bool = False) -> dict[str, Any]:
    """Every section; the top level holds the two headline ratios."""
    t0 = time.perf_counter()
    res = bench_reservoir(quick)
    mujoco = bench_mujoco(quick)
    out: dict[str, Any] = {
        "reservoir_vs_rng_floor": res["reservoir_vs_rng_floor"],
        "reservoir_vs_mogym": res["reservoir_vs_mogym"],
        "mujoco_vs_loop": mujoco["mujoco_vs_loop"],
        "quick": quick,
        "machine": {
            "python": platform.python_version(),
            "numpy": np.__version__,
            "cpus": os.cpu_count(),
            "platform": platform.platform(),
        },
        "reservoir": res,
        "lqg_sampling": bench_lqg_sampling(quick),
        "exact_oracle_theta_per_s": bench_exact(quick),
        "runs": bench_runs(quick),
        "scaling": bench_scaling(quick),
        "mujoco": mujoco,
    }
    out["wall_seconds"] = time.perf_counter() - t0
    return out


def _fmt(x: float | None, spec: str = ".3g") -> str:
    return "n/a" if x is None else format(x, spec)


def report(out: dict[str, Any]) -> str:
    """The human-readable form of :func:`run`'s result."""
    r = out["reservoir"]
    rate = r["steps_per_s"]
    lines = [
        f"mopg bench{' --quick' if out['quick'] else ''}: python {out['machine']['python']}, "
        f"numpy {out['machine']['numpy']}, {out['machine']['cpus']} CPUs, numpy on one thread",
        "",
        f"reservoir dam3, {r['episodes']:,} episodes x {r['horizon']} steps (steps/s, ratios):",
        f"  RNG floor (2 normal draws/step)     {rate['rng_floor']:10.3g}",
        f"  evaluation protocol sampling        {rate['evaluation']:10.3g}   "
        f"{r['reservoir_vs_rng_floor']:6.1%} of the floor, "
        f"{_fmt(r['reservoir_vs_mogym'], ',.0f')}x MO-Gymnasium",
        f"  rollout, sampling only              {rate['rollout_sampling']:10.3g}   "
        f"{r['rollout_vs_rng_floor']:6.1%} of the floor, "
        f"{_fmt(r.get('rollout_vs_mogym'), ',.0f')}x MO-Gymnasium",
        f"  rollout, with scores                {rate['rollout_scores']:10.3g}   "
        f"{r['rollout_scores_vs_rng_floor']:6.1%} of the floor, "
        f"{_fmt(r.get('rollout_scores_vs_mogym'), ',.0f')}x MO-Gymnasium",
        f"  MO-Gymnasium, one step at a time    {_fmt(rate.get('mogym_loop'), '10.3g')}",
    ]
    lq = out["lqg_sampling"]
    lines += [
        "",
        f"LQG sampling (q = 2, {lq['policies']} policies, H = {lq['horizon']}): batched "
        f"{lq['steps_per_s']['batched']:.3g} steps/s, per-episode loop "
        f"{lq['steps_per_s']['loop']:.3g}: {lq['lqg_vs_loop']:,.0f}x",
        "",
        f"exact oracle, policies/s (full K, batches of {out['exact_oracle_theta_per_s']['policies']}):",
    ]
    for q in (2, 3, 5):
        row = out["exact_oracle_theta_per_s"][f"q{q}"]
        lines.append(
            f"  q = {q}:  J {row['J']:10.3g}   DJ {row['DJ']:10.3g}   HJ {row['HJ']:10.3g}"
        )
    runs = out["runs"]
    t1 = runs["table1_ra_exact_2obj"]
    lines += [
        "",
        f"Table I row RA ex. 2-obj: {t1['wall_seconds']:.2f} s ({t1['iterations']} iterations, "
        f"loss {t1['loss']:.3g})",
        f"one PMGA iteration: exact lqg3 {runs['pmga_exact_lqg3_seconds_per_iteration'] * 1e3:.1f}"
        f" ms, sampled lqg2 {runs['pmga_sampled_lqg2_seconds_per_iteration'] * 1e3:.1f} ms",
        "",
        "scaling of the sampled LQG oracle (G(PO)MDP; log-log slope of time, 1 = linear):",
    ]
    sc = out["scaling"]
    for name in ("q", "P", "N", "H"):
        s = sc[name]
        pts = ", ".join(
            f"{v}: {t * 1e3:.1f} ms" for v, t in zip(s["values"], s["seconds"], strict=True)
        )
        lines.append(f"  {name}: slope {s['slope']:5.2f}   ({pts})")
    mj = out.get("mujoco") or {}
    lines.append("")
    if mj.get("mujoco_vs_loop") is None:
        lines.append(f"MuJoCo ({mj.get('env', MUJOCO_ENV)}): {mj.get('note', 'not measured')}")
    else:
        rate = mj["steps_per_s"]
        lines += [
            f"MuJoCo {mj['env']}, {mj['episodes']} episodes of the zero action (steps/s):",
            f"  plain loop, one environment         {rate['loop']:10.3g}",
            f"  rollout, in-process                 {rate['rollout_serial']:10.3g}   "
            f"{mj['serial_vs_loop']:.2f}x the loop",
            f"  rollout, {mj['workers']} processes                "
            f"{rate['rollout_parallel']:10.3g}   {mj['mujoco_vs_loop']:.2f}x the loop "
            f"(mujoco_vs_loop), {mj['parallel_vs_serial']:.2f}x in-process, "
            f"{mj['per_core_vs_loop']:.2f}x the loop per process",
            f"  {mj['workers']} independent loops at once      "
            f"{rate['loops']:10.3g}   {mj['loops_vs_loop']:.2f}x one loop (the machine's ceiling)",
        ]
        if "paired" in mj:
            pr = mj["paired"]
            lines.append(
                f"  round by round (medians): {pr['mujoco_vs_loop']:.2f}x the loop, "
                f"{pr['of_ceiling']:.2f} of the ceiling; the loop's fastest round "
                f"{pr['loop_spread']:.2f}x its slowest"
            )
    lines += ["", f"total {out['wall_seconds']:.1f} s"]
    return "\n".join(lines)


def main(quick: bool = False, as_json: bool = False) -> int:
    """The ``mopg bench`` command: print :func:`report` or, with ``as_json``, one JSON object."""
    try:
        from threadpoolctl import threadpool_limits
    except ImportError:  # pragma: no cover - scikit-learn depends on it
        out = run(quick)
    else:
        with threadpool_limits(1):
            out = run(quick)
    if as_json:
        print(json.dumps(out))
    else:
        print(report(out))
    sys.stdout.flush()
    return 0
