"""Radial algorithm — RA (paper IV-A, Algorithm 1; docs/methods.md §6).

From ``θ^(0)``, ``p`` preference vectors ``λ_i`` uniformly on the simplex; chain ``i`` follows

    ``θ_i ← θ_i + α S(λ_i, θ_i)``,   ``S(λ, θ) = Σ_j λ_j ∇J_j(θ)``,

until ``θ_i`` is Pareto-optimal (the min-norm Pareto direction has norm < ``tol``) or its step is
shorter than ``step_tol``, or ``max_iter`` iterations. All chains advance together as one batch
through the oracle, so the exact and the sampled setting share this code.
"""

from __future__ import annotations

import time
from collections.abc import Callable

import numpy as np

from mopg.directions import pareto_direction
from mopg.directions import unit_gradients as to_unit
from mopg.oracles import Oracle, Tally
from mopg.results import Result
from mopg.steps import Fixed


def radial(
    oracle: Oracle,
    theta0: np.ndarray,
    lam: np.ndarray,
    *,
    alpha: float,
    tol: float,
    step_tol: float = 0.0,
    max_iter: int = 1000,
    unit_gradients: bool = False,
    rng: np.random.Generator | None = None,
    project: Callable[[np.ndarray], np.ndarray] | None = None,
) -> Result:
    """Run RA from ``theta0[d]`` along the preferences ``lam[p, q]`` (rows on the simplex).

    ``unit_gradients`` scales each gradient to unit length before combining them (sampled
    setting, docs/methods.md §5); ``project`` optionally maps parameters back to a feasible set after each step.
    ``iterations`` counts gradient evaluations at one θ, summed over the chains (docs/methods.md §8).
    """
    lam = np.asarray(lam, dtype=float)
    rule = Fixed()  # θ ← θ + α S(λ, θ)
    theta = np.tile(np.asarray(theta0, dtype=float).reshape(1, -1), (len(lam), 1))
    active = np.ones(len(lam), dtype=bool)
    steps = np.zeros(len(lam), dtype=int)
    tally = Tally()
    history: list[dict] = []
    t0 = time.perf_counter()
    for _ in range(max_iter):
        idx = np.flatnonzero(active)
        if idx.size == 0:
            break
        est = tally(oracle, theta[idx], rng)
        DJ = est.DJ
        if unit_gradients:
            DJ = to_unit(DJ)
        d_pareto, _ = pareto_direction(DJ)
        pareto_norm = np.linalg.norm(d_pareto, axis=-1)
        step, _ = rule.update(np.einsum("pi,pid->pd", lam[idx], DJ), None, alpha)  # α S(λ, θ)
        done = (pareto_norm < tol) | (np.linalg.norm(step, axis=-1) < step_tol)
        move = idx[~done]
        theta[move] += step[~done]
        if project is not None and move.size:
            theta[move] = project(theta[move])
        steps[move] += 1
        active[idx[done]] = False
        history.append(
            {
                "active": int(idx.size),
                "pareto_norm_max": float(pareto_norm.max()),
                "pareto_norm_median": float(np.median(pareto_norm)),
            }
        )
    return Result(
        algorithm="ra",
        theta=theta,
        J=oracle(theta, order=0, rng=rng).J,
        iterations=tally.iterations,
        samples=tally.samples,
        wall_seconds=time.perf_counter() - t0,
        history=tuple(history),
        extra={"lam": lam, "steps": steps, "converged": ~active},
    )
