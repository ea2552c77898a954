"""Policy-class limit on the reservoir: the best front the gradient presets' policy class reaches
(issue 10, docs/methods.md §10).

For every weight ``w`` of the SDP reference front, a derivative-free optimiser (Nelder-Mead,
scipy) maximises the normalised weighted sum ``wᵀJ(θ) / wᵀ(max F* − min F*)`` of the
*deterministic* linear release ``a = θᵀφ(s)`` on the paper's radial features (the mean of the
RA/PFA/PMGA policies with its variance taken to zero). ``J`` is estimated under the learning
protocol's initial storages (``s0 ~ U(0, 160)``, no penalty; 100-step episodes by default: with
the 10 steps of RA/PFA's learning episodes the hydropower trade-off of dam3 is out of reach, loss
0.0088 against 0.0037) with common random numbers: one draw of
initial storages and inflows, reused by every evaluation, so the objective is a deterministic
function of ``θ`` and the simplex moves are not swamped by sampling noise. Each weight starts from
the best of the PMGA vertex policies, the RA/PFA start and the previous weight's optimum. The
optimised policies are then measured like every learned policy: evaluation protocol, fresh
draws. Its loss against SDP says how much of a method's loss the policy class alone explains.
"""

from __future__ import annotations

import time

import numpy as np
from scipy.optimize import minimize

from mopg.algorithms.sdp import reference_front
from mopg.domains.reservoir import DETERMINISTIC_SIGMA, THETA0, VERTICES, Reservoir
from mopg.results import Result


def policy_class_front(
    domain: Reservoir,
    *,
    episodes: int,
    horizon: int,
    max_evaluations: int,
    eval_episodes: int,
    seed: int,
) -> Result:
    """Weighted-sum optimum of the linear release class per SDP weight (module docstring).

    ``episodes`` × ``horizon`` learning-protocol steps per objective evaluation (common random
    numbers from ``seed``), at most ``max_evaluations`` evaluations per weight; the front is then
    evaluated with ``eval_episodes`` fresh evaluation-protocol episodes per policy (stream
    ``[seed, 1]``, as the learned policies). ``samples`` counts the simulated learning steps.
    """
    t0 = time.perf_counter()
    weights, reference = reference_front(domain)
    span = reference.max(axis=0) - reference.min(axis=0)
    policy = domain.policy(sigma=DETERMINISTIC_SIGMA)
    sim = domain.learning(penalty="none", normalise=False, horizon=horizon)
    shared_seed, noise_seed = (
        int(x) for x in np.random.default_rng([seed, 2]).integers(2**62, size=2)
    )
    calls = 0

    def J(theta: np.ndarray) -> np.ndarray:
        nonlocal calls
        calls += 1
        shared = np.random.default_rng(shared_seed)  # the same storages and inflows every call
        noise = [np.random.default_rng(noise_seed)]
        return sim._simulate(policy, theta.reshape(1, -1), episodes, shared, noise)[0].mean(0)

    starts = [np.asarray(v, dtype=float) for v in VERTICES.get(domain.q, [])]
    starts.append(np.asarray(THETA0[: policy.d_mean], dtype=float))
    thetas: list[np.ndarray] = []
    for w in weights:
        scale = float(w @ span)

        def f(theta: np.ndarray, w: np.ndarray = w, scale: float = scale) -> float:
            return -float(w @ J(theta)) / scale

        best = None
        for x0 in starts + thetas[-1:]:
            opt = minimize(
                f, x0, method="Nelder-Mead",
                options={"maxfev": max_evaluations, "xatol": 1e-3, "fatol": 1e-7, "adaptive": True},
            )  # fmt: skip
            if best is None or opt.fun < best.fun:
                best = opt
        thetas.append(np.asarray(best.x, dtype=float))
    theta = np.array(thetas)
    J_eval = domain.evaluate_policies(
        policy, theta, episodes=eval_episodes, rng=np.random.default_rng([seed, 1]), crn=True
    )
    return Result(
        algorithm="limit",
        theta=theta,
        J=J_eval,
        iterations=calls,
        samples=calls * episodes * horizon,
        wall_seconds=time.perf_counter() - t0,
        extra={"weights": np.asarray(weights), "structure": "policy"},
    )
