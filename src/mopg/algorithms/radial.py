"""Radial algorithm — RA (paper IV-A, Algorithm 1; docs/methods.md §6).

From ``θ^(0)``, ``p`` preference vectors ``λ_i`` uniformly on the simplex; chain ``i`` follows

    ``θ_i ← θ_i + α S(λ_i, θ_i)``,   ``S(λ, θ) = Σ_j λ_j ∇J_j(θ)``,

until ``θ_i`` is Pareto-optimal (the min-norm Pareto direction has norm < ``tol``, plus
``stop_z`` standard errors when the gradients are estimated) or its step is shorter than
``step_tol``, or ``max_iter`` iterations. ``stop_on="direction"`` tests the chain's own direction
``S(λ_i, θ_i)`` instead of the Pareto direction: a chain then stops where its λ-weighted
objective is stationary (a Pareto-critical point, since ``Σ_j λ_j ∇J_j = 0``), not at the first
Pareto-critical point of its path, which is what a noisy sampled chain needs to spread over the
front (docs/methods.md §6). With natural gradients ``∇J_j`` is replaced by
``F⁻¹∇J_j`` and norms are taken in the Fisher metric. All chains advance together as one batch
through the oracle, so the exact and the sampled setting share this code.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import replace

import numpy as np

from mopg.directions import gradient_frame, pareto_direction, stop_threshold
from mopg.oracles import Estimate, Oracle, Tally
from mopg.results import Result
from mopg.steps import Fixed, IterateAverage, StepRule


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
    natural: bool = False,
    fisher_reg: float = 0.0,
    step: StepRule | None = None,
    stop_z: float = 0.0,
    stop_on: str = "pareto",
    stop_patience: int = 1,
    average: float = 0.0,
    max_samples: int = 0,
    parents: np.ndarray | None = None,
    warm_iter: int = 0,
    top_pairs: int = 0,
    archive_every: int = 0,
    archive_coordinates: tuple[
        Callable[[np.ndarray], np.ndarray], Callable[[np.ndarray], np.ndarray]
    ]
    | None = None,
    rng: np.random.Generator | None = None,
    project: Callable[[np.ndarray], np.ndarray] | None = None,
) -> Result:
    """Run RA from ``theta0[d]`` along the preferences ``lam[p, q]`` (rows on the simplex).

    ``unit_gradients`` scales each gradient to unit length before combining them (sampled
    setting, docs/methods.md §5). ``natural`` takes the steps and the Pareto direction in the
    Fisher metric of the oracle's ``Estimate.F`` (regularised by ``fisher_reg``): the chain
    follows ``F⁻¹ Σ_j λ_j ∇J_j``. ``step`` is the step rule (default :class:`~mopg.steps.Fixed`,
    ``α S``). A chain stops when the norm of its min-norm Pareto direction is below
    ``tol + stop_z · se``, ``se`` its standard error from the oracle's per-episode gradient terms
    (sampled oracles built with ``contributions=True``; 0 otherwise), so that a noisy estimate
    stops a chain only where the direction is not significantly above zero.
    ``stop_on`` is ``"pareto"`` (the paper's test) or ``"direction"`` (the same test on
    ``S(λ, θ)``, its standard error with ``λ`` fixed). ``stop_patience``: the test must pass
    that many consecutive iterations (a noisy estimate passes it now and then far from the end).
    ``average`` ``β ∈ [0, 1)``: each chain returns the exponential average of its iterates
    ``θ̄ ← β θ̄ + (1 − β) θ`` (bias-corrected, Polyak–Ruppert style) instead of its last iterate,
    which removes most of the jitter constant noisy steps leave around the optimum.
    ``max_samples > 0``: a budget of environment steps shared by all chains — an iteration runs
    only if its expected cost (the last iteration's cost per chain times the active chains) fits
    in what is left, so the chains the stopping test ends leave their budget to the others
    (instead of a fixed step budget per chain).
    ``parents[p]`` (e.g. :func:`~mopg.simplex.warm_start_tree`; ``-1``: a root) warm-starts the
    chains: a root chain starts from ``theta0``, every other chain waits until its parent has
    ended (stopped or ``max_iter`` steps) and starts from the parent's result, with at most
    ``warm_iter`` steps of its own (0: ``max_iter``) — a neighbour's end is closer to a chain's
    optimum than ``theta0`` is, as in PFA's walk (docs/methods.md §6). Without ``parents`` every
    chain starts from ``theta0`` at once.
    ``top_pairs = b > 0`` (parameter exploration, an oracle that gives ``DJ_episodes`` and
    ``R_pairs``): each chain estimates its gradients from the ``b`` antithetic pairs whose better
    episode has the largest weighted return ``max(λ·R⁺, λ·R⁻)`` — the top directions of ARS
    (Mania et al. 2018, V2-t), which spend the step on the perturbations that improve the
    chain's own objective. The stopping test still uses every pair (with a few pairs the
    objectives' gradients span only as many directions, and the min-norm Pareto direction of
    that estimate vanishes where no real one does).
    ``archive_every = k > 0``: besides each chain's end, the result holds every chain's iterate
    (its average with ``average > 0``) after each ``k``-th step of its own short of its last,
    as PGMORL keeps an archive of the policies it passes; the run's non-dominated filter then
    picks among them (``extra["chain"]`` names each row's chain, the ends first, in chain order).
    ``archive_coordinates = (freeze, thaw)``: an iterate is archived as ``freeze(θ)`` and returned
    as ``thaw`` of that at the end — for coordinates that move while learning (a gym domain's
    running observation normalisation with affine features), so that a kept iterate stays the
    controller it was; so is the end of a chain that ends before the others.
    ``project`` optionally maps parameters back to a feasible set after each step.
    ``iterations`` counts gradient evaluations at one θ, summed over the chains (docs/methods.md §8).
    """
    lam = np.asarray(lam, dtype=float)
    IterateAverage.check(average)
    if stop_patience < 1:
        raise ValueError(f"stop_patience must be >= 1, got {stop_patience}")
    if stop_on not in ("pareto", "direction"):
        raise ValueError(f"unknown stop_on {stop_on!r}; expected 'pareto' or 'direction'")
    rule = Fixed() if step is None else step  # θ ← θ + α S(λ, θ)
    by_direction = stop_on == "direction"
    theta = np.tile(np.asarray(theta0, dtype=float).reshape(1, -1), (len(lam), 1))
    parents = np.full(len(lam), -1) if parents is None else np.asarray(parents, dtype=int)
    if parents.shape != (len(lam),) or not ((parents >= -1) & (parents < len(lam))).all():
        raise ValueError(f"parents must hold one chain index (or -1) per preference, got "
                         f"{parents.tolist()}")  # fmt: skip
    if warm_iter < 0:
        raise ValueError(f"warm_iter must be >= 0, got {warm_iter}")
    if top_pairs < 0:
        raise ValueError(f"top_pairs must be >= 0, got {top_pairs}")
    if archive_every < 0:
        raise ValueError(f"archive_every must be >= 0, got {archive_every}")
    freeze, thaw = archive_coordinates or (lambda t: t, lambda t: t)
    archive: list[np.ndarray] = []  # iterates kept on the way (archive_every), frozen
    frozen_ends: dict[int, tuple[int, np.ndarray]] = {}  # chain -> (iteration it ended, frozen)
    archive_chain: list[np.ndarray] = []
    waiting = parents >= 0
    if len(lam) and waiting.all():
        raise ValueError("parents: at least one chain must be a root (-1)")
    active = ~waiting
    cap = np.where(waiting, warm_iter or max_iter, max_iter)  # steps each chain may take
    count = np.zeros(len(lam), dtype=int)
    converged = np.zeros(len(lam), dtype=bool)
    passed = np.zeros(len(lam), dtype=int)  # consecutive passes of the stopping test
    avg = IterateAverage.start(average, theta)
    tally = Tally()
    history: list[dict] = []
    t0 = time.perf_counter()
    per_chain = 0.0  # environment steps of one chain's estimate, from the last iteration
    while True:
        idx = np.flatnonzero(active)
        if idx.size == 0:
            break
        if max_samples > 0 and tally.samples + per_chain * idx.size > max_samples:
            break
        before = tally.samples
        est = tally(oracle, theta[idx], rng)
        per_chain = (tally.samples - before) / idx.size
        metric, H, norms = gradient_frame(
            est.DJ, est.F, natural=natural, reg=fisher_reg, unit=unit_gradients
        )
        d_pareto, lam_star = pareto_direction(H)
        pareto_norm = np.linalg.norm(d_pareto, axis=-1)
        S_h = np.einsum("pi,pid->pd", lam[idx], H)  # S(λ, θ) in the step's metric
        test_norm = np.linalg.norm(S_h, axis=-1) if by_direction else pareto_norm
        test_lam = lam[idx] if by_direction else lam_star
        threshold = stop_threshold(tol, stop_z, est.DJ_episodes, metric, test_lam, norms)
        if top_pairs:  # the step from the top pairs; the test above from every pair
            top = top_pair_estimate(est, lam[idx], top_pairs)
            metric, H_top, _ = gradient_frame(
                top.DJ, top.F, natural=natural, reg=fisher_reg, unit=unit_gradients
            )
            S_h = np.einsum("pi,pid->pd", lam[idx], H_top)
        delta, _ = rule.update(metric.ascent(S_h), None, alpha, norm2=(S_h * S_h).sum(-1))
        passed[idx] = np.where(test_norm < threshold, passed[idx] + 1, 0)
        done = (passed[idx] >= stop_patience) | (np.linalg.norm(delta, axis=-1) < step_tol)
        move = idx[~done]
        theta[move] += delta[~done]
        if project is not None and move.size:
            theta[move] = project(theta[move])
        avg.update(move, theta)
        count[idx] += 1
        history.append(
            {
                "active": int(idx.size),
                "pareto_norm_max": float(pareto_norm.max()),
                "pareto_norm_median": float(np.median(pareto_norm)),
            }
        )
        converged[idx[done]] = True
        ended = idx[done | (count[idx] >= cap[idx])]
        due = move[:0]  # the chains whose iterate the archive keeps after this step
        if archive_every:
            due = move[(count[move] % archive_every == 0) & (count[move] < cap[move])]
        if not (due.size or ended.size):
            continue
        now = avg.result(theta.copy())  # the chains' results (their averages) after this step
        if due.size:
            archive.append(freeze(now[due]))
            archive_chain.append(due)
        if archive_coordinates is not None and ended.size:  # kept as it is now (see below)
            frozen_ends.update(
                {int(c): (len(history) - 1, row)
                 for c, row in zip(ended, freeze(now[ended]), strict=True)}
            )  # fmt: skip
        active[ended] = False
        if waiting.any():  # the ended chains' children start from their results
            for c in ended:
                children = np.flatnonzero(waiting & (parents == c))
                theta[children] = now[c]
                waiting[children] = False
                active[children] = True
    theta = avg.result(theta)
    # a chain that ended before the last iteration is thawed from when it ended: the
    # coordinates moved on while the others learned (the last iteration's ends are as they are)
    early = [c for c, (g, _) in frozen_ends.items() if g < len(history) - 1]
    if early:
        theta[early] = thaw(np.stack([frozen_ends[c][1] for c in early]))
    extra = {"lam": lam, "steps": avg.steps, "converged": converged}
    if archive_every:
        extra["chain"] = np.concatenate([np.arange(len(lam)), *archive_chain])
        if archive:
            theta = np.concatenate([theta, thaw(np.concatenate(archive))])
    return Result(
        algorithm="ra",
        theta=theta,
        J=oracle(theta, order=0, rng=rng).J,
        iterations=tally.iterations,
        samples=tally.samples,
        wall_seconds=time.perf_counter() - t0,
        history=tuple(history),
        extra=extra,
    )


def top_pair_estimate(est: Estimate, lam: np.ndarray, b: int) -> Estimate:
    """``est`` with each row's gradients (and per-pair terms) taken over its ``b`` antithetic
    pairs of largest ``max(λ·R⁺, λ·R⁻)`` (ties: the earlier pair), ``lam[P, q]`` the rows'
    weights; ARS's top-``b`` directions (:func:`radial`)."""
    if est.DJ_episodes is None or est.R_pairs is None:
        raise ValueError("top_pairs needs the per-pair terms and returns of parameter-space "
                         "exploration (exploration=parameter)")  # fmt: skip
    n = est.DJ_episodes.shape[1]
    if b > n:
        raise ValueError(f"top_pairs must be at most the {n} antithetic pairs of an estimate, "
                         f"got {b}")  # fmt: skip
    score = np.einsum("pq,pnsq->pns", lam, est.R_pairs).max(-1)  # (P, n)
    keep = np.sort(np.argsort(-score, axis=1, kind="stable")[:, :b], axis=1)  # in pair order
    terms = np.take_along_axis(est.DJ_episodes, keep[:, :, None, None], axis=1)
    return replace(
        est,
        DJ=terms.mean(1),
        DJ_episodes=terms,
        R_pairs=np.take_along_axis(est.R_pairs, keep[:, :, None, None], axis=1),
    )
