"""Pareto-following algorithm — PFA (paper IV-B, Algorithm 2; docs/methods.md §7).

1. Optimise objective 1 alone from ``θ^(0)``: ``θ ← θ + α_opt ∇J_1(θ)`` until ``‖∇J_1‖ < tol_opt``
   (an extreme point of the front).
2. From a front point ``θ`` reached by following objective ``i`` last, set ``c = i``, or ``c = i + 1``
   when ``θ`` is optimal for objective ``i`` (``‖∇J_i(θ)‖ < tol_opt``), and for ``k = c … q`` take

       ``θ̄^[k] = Γ(θ + α ∇J_k(θ))``                                                        (1)

   where the correction ``Γ`` follows the min-norm Pareto direction (docs/methods.md §5) with step
   ``α_corr`` until its norm is below ``tol_corr``; then recurse on every ``θ̄^[k]`` with ``i = k``.
   Every corrected point is kept; the non-dominated filter is applied by the caller.

The recursion is run breadth-first and batched: all pending points of one generation are stepped
and corrected together through the oracle (the same set of points as the paper's depth-first
recursion, in another order). A branch also stops when the step no longer improves ``J_k`` (the
extreme is reached within the step size; optional) or after ``max_points`` points in all.
"""

from __future__ import annotations

import time

import numpy as np

from mopg.directions import pareto_direction
from mopg.oracles import Oracle, Tally
from mopg.results import Result
from mopg.steps import Fixed, Unit


def correct(
    oracle: Oracle,
    theta: np.ndarray,
    *,
    alpha_corr: float,
    tol_corr: float,
    max_corr_iter: int,
    unit_gradients: bool,
    rng: np.random.Generator | None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, int, int]:
    """``Γ``: follow the min-norm Pareto direction from each row of ``theta[n, d]`` to the front.

    Returns ``(theta, J, DJ, iterations, samples)`` with ``J``, ``DJ`` the last estimates at the
    returned points (reused by the caller, so no point is evaluated twice).
    """
    theta = theta.copy()
    n = len(theta)
    J = np.empty((n, oracle.n_obj))
    DJ = np.empty((n, oracle.n_obj, theta.shape[1]))
    active = np.ones(n, dtype=bool)
    tally = Tally()
    for it in range(max_corr_iter + 1):
        idx = np.flatnonzero(active)
        if idx.size == 0:
            break
        est = tally(oracle, theta[idx], rng)
        J[idx], DJ[idx] = est.J, est.DJ
        d, _ = pareto_direction(est.DJ, normalize=unit_gradients)
        done = np.linalg.norm(d, axis=-1) < tol_corr
        if it == max_corr_iter:
            done[:] = True
        theta[idx[~done]] += Fixed().update(d[~done], None, alpha_corr)[0]
        active[idx[done]] = False
    return theta, J, DJ, tally.iterations, tally.samples


def pareto_following(
    oracle: Oracle,
    theta0: np.ndarray,
    *,
    alpha_opt: float,
    alpha: float,
    alpha_corr: float,
    tol_opt: float,
    tol_corr: float,
    max_opt_iter: int = 10_000,
    max_corr_iter: int = 100,
    max_points: int = 20_000,
    unit_gradients: bool = False,
    unit_step: bool = False,
    require_improvement: bool = True,
    rng: np.random.Generator | None = None,
) -> Result:
    """Run PFA from ``theta0[d]``; see the module docstring.

    ``unit_gradients`` uses unit-length gradients in the min-norm direction of the correction and in
    the single-objective phase (sampled setting, docs/methods.md §5); ``unit_step`` makes the step of (1) a
    step of length ``alpha`` along ``∇J_k/‖∇J_k‖`` (evenly spaced points in parameter space instead
    of steps proportional to the gradient, which crowd the points where the gradient is small).
    ``require_improvement`` ends a branch whose corrected point does not improve ``J_k`` (exact
    setting); with noisy estimates a branch ends only by ``‖∇J_k‖ < tol_opt`` or ``max_points``.
    """
    t0 = time.perf_counter()
    q = oracle.n_obj
    opt_rule = Unit() if unit_gradients else Fixed()
    move_rule = Unit() if unit_step else Fixed()
    iterations = samples = 0
    # ---- phase 1: single-objective ascent on J_1
    theta = np.asarray(theta0, dtype=float).reshape(1, -1).copy()
    for _ in range(max_opt_iter):
        est = oracle(theta, order=1, rng=rng)
        iterations += 1
        samples += est.samples
        g = est.DJ[:, 0]
        if np.linalg.norm(g) < tol_opt:
            break
        theta = theta + opt_rule.update(g, None, alpha_opt)[0]
    theta, J, DJ, it, sm = correct(
        oracle, theta, alpha_corr=alpha_corr, tol_corr=tol_corr, max_corr_iter=max_corr_iter,
        unit_gradients=unit_gradients, rng=rng,
    )  # fmt: skip
    iterations, samples = iterations + it, samples + sm
    points_theta, points_J = [theta], [J]
    # frontier: points with the index of the last objective followed and their estimates
    front_theta, front_J, front_DJ = theta, J, DJ
    front_i = np.zeros(1, dtype=int)
    n_points, generations = 1, 0
    history: list[dict] = []
    while len(front_theta) and n_points < max_points:
        generations += 1
        grad_norm = np.linalg.norm(front_DJ, axis=-1)  # (n, q)
        optimal = grad_norm[np.arange(len(front_i)), front_i] < tol_opt
        if generations == 1:
            optimal[:] = True  # the end of phase 1 is the optimum of objective 1 by construction
        start = front_i + optimal
        parent, objective = [], []
        for n_idx in range(len(front_i)):
            for k in range(start[n_idx], q):
                parent.append(n_idx)
                objective.append(k)
        if not parent:
            break
        parent_a, k_a = np.array(parent), np.array(objective)
        room = max_points - n_points
        parent_a, k_a = parent_a[:room], k_a[:room]
        g = front_DJ[parent_a, k_a]
        step = move_rule.update(g, None, alpha)[0]
        child, cJ, cDJ, it, sm = correct(
            oracle, front_theta[parent_a] + step, alpha_corr=alpha_corr, tol_corr=tol_corr,
            max_corr_iter=max_corr_iter, unit_gradients=unit_gradients, rng=rng,
        )  # fmt: skip
        iterations, samples = iterations + it, samples + sm
        # a child that does not improve the objective it followed ends its branch
        improved = cJ[np.arange(len(k_a)), k_a] > front_J[parent_a, k_a]
        keep = improved if require_improvement else np.ones(len(k_a), dtype=bool)
        points_theta.append(child[keep])
        points_J.append(cJ[keep])
        n_points += int(keep.sum())
        history.append({"generation": generations, "expanded": len(k_a), "kept": int(keep.sum())})
        front_theta, front_J, front_DJ, front_i = child[keep], cJ[keep], cDJ[keep], k_a[keep]
    theta_all = np.concatenate(points_theta)
    return Result(
        algorithm="pfa",
        theta=theta_all,
        J=np.concatenate(points_J),
        iterations=iterations,
        samples=samples,
        wall_seconds=time.perf_counter() - t0,
        history=tuple(history),
        extra={"generations": generations},
    )
