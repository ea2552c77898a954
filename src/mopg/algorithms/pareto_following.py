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
from collections.abc import Callable
from dataclasses import dataclass, field, replace

import numpy as np

from mopg.directions import Metric, gradient_frame, gradient_se, pareto_direction, stop_threshold
from mopg.directions import unit_gradients as to_unit
from mopg.oracles import Estimate, Oracle, Tally
from mopg.results import Result
from mopg.steps import Fixed, IterateAverage, StepRule


@dataclass(frozen=True)
class Geometry:
    """How learning measures and moves (docs/methods.md §5, §7): vanilla or natural gradients
    (Fisher metric regularised by ``fisher_reg``), unit gradients in the phase 1 and the
    correction, the step rule of those two moves, and the statistical tests (``stop_z``: a
    correction stops when its direction is within ``tol_corr + stop_z`` standard errors of zero;
    ``improve_z``: a child counts as improving unless its ``J_k`` is ``improve_z`` standard
    errors below its parent's)."""

    natural: bool = False
    fisher_reg: float = 0.0
    unit_gradients: bool = False
    rule: StepRule = field(default_factory=Fixed)
    stop_z: float = 0.0
    improve_z: float = 0.0
    #: consecutive passes of its test that end the single-objective phase (noisy estimates pass
    #: it now and then far from the optimum)
    stop_patience: int = 1
    #: maps parameters back to a feasible set after every step of phase 1 and of the correction
    #: (e.g. a floor under the policy's variance)
    project: Callable[[np.ndarray], np.ndarray] | None = None
    #: ``β ∈ [0, 1)``: each correction returns the exponential average of its iterates (as RA's
    #: chains, docs/methods.md §6), its estimates staying the last iterate's; 0 returns the last
    average: float = 0.0

    def __post_init__(self) -> None:
        IterateAverage.check(self.average)

    def keep(self, theta: np.ndarray) -> np.ndarray:
        """``theta`` mapped by ``project`` (unchanged without one)."""
        return theta if self.project is None else self.project(theta)

    def frame(
        self, est: Estimate, *, unit: bool | None = None
    ) -> tuple[Metric, np.ndarray, np.ndarray]:
        u = self.unit_gradients if unit is None else unit
        return gradient_frame(est.DJ, est.F, natural=self.natural, reg=self.fisher_reg, unit=u)


@dataclass(frozen=True)
class Points:
    """Corrected points with their last estimates: ``J[n, q]``, its standard errors (zeros when
    exact), the gradients ``H[n, q, d]`` in the metric (not unit-scaled) and the metric's
    Cholesky factors (``None`` when vanilla)."""

    theta: np.ndarray
    J: np.ndarray
    J_se: np.ndarray
    H: np.ndarray
    chol: np.ndarray | None
    H_se: np.ndarray

    def take(self, index: np.ndarray) -> Points:
        chol = None if self.chol is None else self.chol[index]
        return Points(
            self.theta[index], self.J[index], self.J_se[index], self.H[index], chol,
            self.H_se[index],
        )  # fmt: skip


@dataclass(frozen=True)
class _Reordered:
    """``oracle`` with its objectives in the order ``perm`` (PFA's ``first``)."""

    oracle: Oracle
    perm: np.ndarray

    @property
    def n_obj(self) -> int:
        return self.oracle.n_obj

    @property
    def dim(self) -> int:
        return self.oracle.dim

    def __call__(
        self, theta: np.ndarray, *, order: int = 1, rng: np.random.Generator | None = None
    ) -> Estimate:
        est = self.oracle(theta, order=order, rng=rng)
        p = self.perm
        return replace(
            est, J=est.J[:, p],
            DJ=None if est.DJ is None else est.DJ[:, p],
            HJ=None if est.HJ is None else est.HJ[:, p],
            J_se=None if est.J_se is None else est.J_se[:, p],
            DJ_episodes=None if est.DJ_episodes is None else est.DJ_episodes[:, :, p],
        )  # fmt: skip


def correct(
    oracle: Oracle,
    theta: np.ndarray,
    *,
    alpha_corr: float,
    tol_corr: float,
    max_corr_iter: int,
    geometry: Geometry,
    rng: np.random.Generator | None,
    tally: Tally,
    lam: np.ndarray | None = None,
    patience: int = 1,
) -> Points:
    """``Γ``: follow the min-norm Pareto direction from each row of ``theta[n, d]`` to the front.

    With ``lam[n, q]`` (the weighted correction, docs/methods.md §7) row ``i`` follows
    ``S(λ_i, θ) = Σ_j λ_ij ∇J_j`` instead, until that direction is within ``tol_corr + stop_z``
    standard errors of zero on ``patience`` consecutive estimates: the correction then ends at
    the stationary point of its own weighted objective, where the min-norm direction of a noisy
    estimate would end at whatever Pareto-critical point it meets first.
    Returns the corrected points with their last estimates (reused by the caller, so no point is
    evaluated twice); ``tally`` counts the evaluations.
    """
    theta = theta.copy()
    n, q, dim = len(theta), oracle.n_obj, theta.shape[1]
    J, J_se, H = np.empty((n, q)), np.zeros((n, q)), np.empty((n, q, dim))
    H_se = np.zeros((n, q))
    chol = np.empty((n, dim, dim)) if geometry.natural else None
    active = np.ones(n, dtype=bool)
    passed = np.zeros(n, dtype=int)
    avg = IterateAverage.start(geometry.average, theta)
    for it in range(max_corr_iter + 1):
        idx = np.flatnonzero(active)
        if idx.size == 0:
            break
        est = tally(oracle, theta[idx], rng)
        metric, Hu, norms = geometry.frame(est)
        J[idx], H[idx] = est.J, metric.whiten(est.DJ)
        if est.J_se is not None:
            J_se[idx] = est.J_se
        if chol is not None:
            chol[idx] = metric.chol
        if geometry.stop_z > 0 and est.DJ_episodes is not None:
            H_se[idx] = gradient_se(est.DJ_episodes, metric)
        if lam is None:
            d, w = pareto_direction(Hu)
        else:
            w = lam[idx]
            d = np.einsum("pi,pid->pd", w, Hu)
        threshold = stop_threshold(tol_corr, geometry.stop_z, est.DJ_episodes, metric, w, norms)
        passed[idx] = np.where(np.linalg.norm(d, axis=-1) < threshold, passed[idx] + 1, 0)
        done = passed[idx] >= patience
        if it == max_corr_iter:
            done[:] = True
        move = ~done
        if move.any():
            sub = metric.take(move)
            delta = geometry.rule.update(
                sub.ascent(d[move]), None, alpha_corr, norm2=(d[move] ** 2).sum(-1)
            )[0]
            rows = idx[move]
            theta[rows] = geometry.keep(theta[rows] + delta)
            avg.update(rows, theta)
        active[idx[done]] = False
    return Points(avg.result(theta), J, J_se, H, chol, H_se)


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
    geometry: Geometry | None = None,
    widen: Callable[[np.ndarray], np.ndarray] | None = None,
    divisions: int = 0,
    weights: Callable[[np.ndarray], np.ndarray] | None = None,
    first: int = 0,
    widen_every: bool = False,
    archive_coordinates: tuple[
        Callable[[np.ndarray], np.ndarray], Callable[[np.ndarray], np.ndarray]
    ]
    | None = None,
    rng: np.random.Generator | None = None,
) -> Result:
    """Run PFA from ``theta0[d]``; see the module docstring.

    ``unit_gradients`` uses unit-length gradients in the min-norm direction of the correction and in
    the single-objective phase (sampled setting, docs/methods.md §5); ``unit_step`` makes the step of (1) a
    step of length ``alpha`` along ``∇J_k/‖∇J_k‖`` (evenly spaced points in parameter space instead
    of steps proportional to the gradient, which crowd the points where the gradient is small).
    ``require_improvement`` ends a branch whose corrected point does not improve ``J_k`` (by more
    than ``geometry.improve_z`` standard errors of the difference, when estimated). The walk
    ends at a generation whose corrections spent no samples although the run had spent some:
    a sampled oracle's step budget is spent (a gym run's ``max_steps``) and its estimates are
    zero from then on; that generation's children that moved by (1) are kept, and every later
    child would be a copy of its parent.
    ``geometry`` (:class:`Geometry`; its ``unit_gradients`` is replaced by the argument) chooses
    vanilla or natural gradients, the step rule and the statistical tests. ``widen`` maps the
    point reached by the single-objective phase before the front is followed (the paper's
    variance widening, IV-B: e.g. reset the policy's variance parameters).

    ``divisions > 0`` selects the weighted correction (docs/methods.md §7): every point carries a
    weight ``λ`` of the grid ``simplex_grid(q, divisions)``, the end of phase 1 ``e_1``; the child
    that follows objective ``k`` moves ``1/divisions`` of the weight from objective 1 to ``k`` and
    is corrected along ``S(λ, θ)`` (``geometry.stop_patience`` consecutive passes end it). The
    recursion then visits every grid weight exactly once — ``λ_2`` steps along objective 2, then
    ``λ_3`` along 3, … — and a branch ends where objective 1's weight is spent. ``weights`` maps
    grid weights ``[n, q]`` to the weights of the objectives learned (e.g. the box-normalised
    preferences of RA); identity when ``None``. ``first`` is the objective of phase 1 (the paper's
    is objective 1, index 0); the others are followed in their order after it. ``widen_every``
    applies ``widen`` to every child's start, before its correction, as well.
    ``archive_coordinates = (freeze, thaw)``: each point is kept as ``freeze(θ)`` when it is found
    and returned as ``thaw`` of that at the end (RA's archive: a gym domain's running
    observation normalisation moves on while the walk goes on).
    """
    freeze, thaw = archive_coordinates or (lambda t: t, lambda t: t)
    t0 = time.perf_counter()
    q = oracle.n_obj
    if not 0 <= first < q:
        raise ValueError(f"first must be an objective index in [0, {q - 1}], got {first}")
    perm = np.array([first] + [j for j in range(q) if j != first])
    inv = np.argsort(perm)
    if first:  # run in the order (first, the others): objective `first` becomes index 0
        oracle = _Reordered(oracle, perm)
    geo = replace(geometry or Geometry(), unit_gradients=unit_gradients)
    tally = Tally()
    # ---- phase 1: single-objective ascent on J_1
    theta = np.asarray(theta0, dtype=float).reshape(1, -1).copy()
    passed = 0
    for _ in range(max_opt_iter):
        est = tally(oracle, theta, rng)
        metric, Hu, _ = geo.frame(est)
        threshold = tol_opt
        if geo.stop_z > 0 and est.DJ_episodes is not None:
            threshold += geo.stop_z * float(gradient_se(est.DJ_episodes, metric)[0, 0])
        passed = passed + 1 if np.linalg.norm(metric.whiten(est.DJ)[:, 0]) < threshold else 0
        if passed >= geo.stop_patience:
            break
        h = Hu[:, 0]
        step = geo.rule.update(metric.ascent(h), None, alpha_opt, norm2=(h * h).sum(-1))[0]
        theta = geo.keep(theta + step)
    if widen is not None:
        theta = widen(theta)
    weighted = divisions > 0
    to_lam = weights if weights is not None else (lambda w: w)
    # the weighted correction's grid weights, as integer counts of 1/divisions
    counts = np.zeros((1, q), dtype=int)
    counts[0, 0] = divisions

    def lam_of(c: np.ndarray) -> np.ndarray | None:
        if not weighted:
            return None
        return np.asarray(to_lam(c[:, inv] / divisions), dtype=float)[:, perm]

    patience = geo.stop_patience if weighted else 1
    pts = correct(
        oracle, theta, alpha_corr=alpha_corr, tol_corr=tol_corr, max_corr_iter=max_corr_iter,
        geometry=geo, rng=rng, tally=tally, lam=lam_of(counts), patience=patience,
    )  # fmt: skip
    points_theta, points_J, points_counts = [freeze(pts.theta)], [pts.J], [counts]
    # frontier: points with the index of the last objective followed and their estimates
    front = pts
    front_i = np.zeros(1, dtype=int)
    n_points, generations = 1, 0
    history: list[dict] = []
    while len(front.theta) and n_points < max_points:
        generations += 1
        grad_norm = np.linalg.norm(front.H, axis=-1)  # (n, q)
        rows = np.arange(len(front_i))
        optimal = grad_norm[rows, front_i] < tol_opt + geo.stop_z * front.H_se[rows, front_i]
        if generations == 1:
            optimal[:] = True  # the end of phase 1 is the optimum of objective 1 by construction
        start = front_i + optimal
        if weighted:  # the grid decides: continue along k and branch to k+1..q while λ_1 > 0
            start = np.maximum(front_i, 1)
            start[counts[:, 0] == 0] = q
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
        h = front.H[parent_a, k_a]
        h = to_unit(h) if unit_step else h
        metric = Metric(front.chol).take(parent_a)
        step = Fixed().update(metric.ascent(h), None, alpha)[0]  # (1): α ∇J_k, or unit length
        kid_counts = counts[parent_a].copy()
        kid_counts[:, 0] -= 1
        kid_counts[np.arange(len(k_a)), k_a] += 1
        start_theta = front.theta[parent_a] + step
        if widen_every and widen is not None:
            start_theta = widen(start_theta)
        spent = tally.samples
        kids = correct(
            oracle, start_theta, alpha_corr=alpha_corr, tol_corr=tol_corr,
            max_corr_iter=max_corr_iter, geometry=geo, rng=rng, tally=tally,
            lam=lam_of(kid_counts), patience=patience,
        )  # fmt: skip
        # a sampled oracle's budget is spent (the docstring); an exact one never spends
        exhausted = spent > 0 and tally.samples == spent
        # a child that does not improve the objective it followed ends its branch
        rows = np.arange(len(k_a))
        gain = kids.J[rows, k_a] - front.J[parent_a, k_a]
        noise = np.hypot(kids.J_se[rows, k_a], front.J_se[parent_a, k_a])
        improved = gain > -geo.improve_z * noise if geo.improve_z > 0 else gain > 0
        keep = improved if require_improvement else np.ones(len(k_a), dtype=bool)
        if exhausted:
            keep &= np.any(step != 0, axis=1)
        if keep.any():  # (freeze needs at least one row: a gym domain's archive coordinates)
            points_theta.append(freeze(kids.theta[keep]))
            points_J.append(kids.J[keep])
            points_counts.append(kid_counts[keep])
        n_points += int(keep.sum())
        history.append({"generation": generations, "expanded": len(k_a), "kept": int(keep.sum())})
        front, front_i, counts = kids.take(np.flatnonzero(keep)), k_a[keep], kid_counts[keep]
        if exhausted:
            break
    theta_all = thaw(np.concatenate(points_theta))
    extra: dict = {"generations": generations}
    if weighted:
        extra["lam"] = np.concatenate(points_counts)[:, inv] / divisions
    return Result(
        algorithm="pfa",
        theta=theta_all,
        J=np.concatenate(points_J)[:, inv],
        iterations=tally.iterations,
        samples=tally.samples,
        wall_seconds=time.perf_counter() - t0,
        history=tuple(history),
        extra=extra,
    )
