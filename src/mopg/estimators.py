"""Batched rollouts and the policy-gradient / Hessian estimators of docs/methods.md §4 (paper III, V-A).

Everything is vectorised over policies ``P`` × episodes ``N`` × objectives ``q``; the only Python
loop is over the ``H`` time steps of the simulation. Notation: ``G_n = Σ_t ∇log π(a_t|s_t)`` (the
trajectory score), ``C_{n,t} = Σ_{τ≤t} ∇log π(a_τ|s_τ)`` (the cumulative score), ``ω_t`` the return
weight of step ``t`` (``γ^t`` for discounted domains, ``1/H`` for per-step-average ones) and
``R_n = Σ_t ω_t r_t`` the return of episode ``n``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np

from mopg.policies import LinearGaussianPolicy
from mopg.simulator import FastReturns, FastScores, FusedPolicyStep, Pooled, Transposed
from mopg.simulator import Simulator as Domain

GradientEstimator = Literal["reinforce", "gpomdp", "enac"]
GRADIENT_ESTIMATORS: tuple[str, ...] = ("reinforce", "gpomdp", "enac")


@dataclass(frozen=True)
class Batch:
    """Sufficient statistics of ``N`` episodes for each of ``P`` policies.

    ``returns[P,N,q]``, ``score_sum[P,N,d]`` (``G_n``); optional ``step_rewards[P,N,H,q]``
    (``ω_t r_t``) and ``cum_score[P,N,H,d]`` (``C_{n,t}``) for G(PO)MDP; optional
    ``hess_sum[P,N,d,d]`` (``Σ_t ∇²log π``) for the Hessian estimator; optional
    ``gpomdp_grad[P,q,d]``, the G(PO)MDP estimate accumulated during the rollout, and optional
    ``gpomdp_episodes[P,N,q,d]``, its per-episode terms (their mean over ``N`` is the estimate);
    ``steps`` the environment steps that really happened (docs/methods.md §8), ``None`` when no
    episode can end early (then it is ``P·N·H``).
    """

    returns: np.ndarray
    score_sum: np.ndarray
    step_rewards: np.ndarray | None = None
    cum_score: np.ndarray | None = None
    hess_sum: np.ndarray | None = None
    gpomdp_grad: np.ndarray | None = None
    gpomdp_episodes: np.ndarray | None = None
    steps: int | None = None

    @property
    def episodes(self) -> int:
        return self.returns.shape[1]


def step_weights(domain: Domain, horizon: int) -> np.ndarray:
    """Return weights ``ω_t``: ``γ^t`` (discounted) or ``1/H`` (per-step average, docs/methods.md §2)."""
    if domain.averaged:
        return np.full(horizon, 1.0 / horizon)
    return domain.discount ** np.arange(horizon)


def rollout(
    domain: Domain,
    policy: LinearGaussianPolicy,
    theta: np.ndarray,
    *,
    episodes: int,
    horizon: int,
    rng: np.random.Generator,
    per_step: bool = False,
    hessian: bool = False,
    scores: bool = True,
    gpomdp: bool = False,
    contributions: bool = False,
) -> Batch:
    """Simulate ``episodes`` episodes of ``horizon`` steps for each row of ``theta[P, d]``.

    All ``P·N`` episodes advance together; the score uses the raw sampled action (docs/methods.md §2).
    A domain whose ``step`` also returns ``done[n]`` ends episodes early: after the step that ends
    an episode, its rewards and scores no longer count, ``Batch.steps`` counts only the steps
    before it, and the loop stops once every episode has ended (what is left of it would add
    only zeros). Such a domain may bound how many episodes run at once (``max_envs``, e.g. a pool
    of environments): then the policies are simulated in consecutive groups of at most
    ``max(max_envs, N)`` episodes, each group a rollout of its own on the same ``rng``.

    ``per_step`` stores ``ω_t r_t`` and ``C_t`` for every step (memory ``P·N·H·(q + d)``);
    ``gpomdp`` instead accumulates the G(PO)MDP estimate online, step by step, from the four sums
    over episodes it needs (``Σ_n C r``, ``Σ_n C² r``, ``Σ_n C²``, ``Σ_n C``) — the same number as
    :func:`gpomdp` on a ``per_step`` batch, in memory ``P·N·(q + d)``; with ``contributions``
    it also keeps each episode's term ``Σ_t C_nt (ω_t r_nt − b_t)`` (memory ``P·N·q·d``).

    With ``scores=False`` (and no ``per_step``, ``hessian`` or ``gpomdp``) a domain may take
    over: ``domain.simulate_returns(policy, theta, episodes=N, horizon=H, rng=rng)`` returns
    ``R[P, N, q]`` (or this loop's whole :class:`Batch`, with its ``steps``), which must be the
    numbers of this loop bit for bit (the same draws from ``rng`` in the same order), or ``None``
    to let the loop run; with scores (and no ``per_step`` or ``hessian``) likewise
    ``domain.simulate_with_scores(...)`` returns this loop's :class:`Batch` (``gpomdp=True`` and
    ``contributions`` are passed only with G(PO)MDP).
    """
    theta = policy.check_theta(theta)
    P, N, H = theta.shape[0], int(episodes), int(horizon)
    if N < 1 or H < 1:
        raise ValueError(f"episodes and horizon must be >= 1, got {N} and {H}")
    max_envs = domain.max_envs if isinstance(domain, Pooled) else None
    if max_envs is not None and P > 1 and P * N > max_envs:
        group = max(1, int(max_envs) // N)
        parts = [
            rollout(
                domain, policy, theta[i : i + group], episodes=N, horizon=H, rng=rng,
                per_step=per_step, hessian=hessian, scores=scores, gpomdp=gpomdp,
                contributions=contributions,
            )
            for i in range(0, P, group)
        ]  # fmt: skip
        return _concatenate(parts)
    if not (scores or per_step or hessian or gpomdp):
        # a domain's own simulation of the returns alone, with these draws and this arithmetic
        # (e.g. Reservoir.simulate_returns): the same numbers, several times faster
        fast = domain.simulate_returns if isinstance(domain, FastReturns) else None
        R = None if fast is None else fast(policy, theta, episodes=N, horizon=H, rng=rng)
        if isinstance(R, Batch):  # the whole batch, with the steps of episodes that end early
            return R
        if R is not None:
            return Batch(returns=R, score_sum=np.zeros((P, N, policy.d)))
    if scores and not (per_step or hessian):
        # a domain's own simulation of the returns and scores (Reservoir.simulate_with_scores)
        fast = domain.simulate_with_scores if isinstance(domain, FastScores) else None
        kw = {"gpomdp": True, "contributions": contributions} if gpomdp else {}
        batch = None if fast is None else fast(policy, theta, episodes=N, horizon=H, rng=rng, **kw)
        if batch is not None:
            return batch
    omega = step_weights(domain, H)
    if scores and not (per_step or hessian) and _transposable(domain, policy):
        return _rollout_transposed(
            domain, policy, theta, N, H, rng, omega, gpomdp=gpomdp, contributions=contributions
        )
    s = domain.reset(P * N, rng)
    s = s.reshape(P, N, *s.shape[1:])
    q, d = domain.n_obj, policy.d
    R = np.zeros((P, N, q))
    # the score sum takes the memory layout of the per-step scores (e.g. feature-major when the
    # features are), allocated at the first step: accumulating across layouts is a strided loop,
    # several times slower
    G: np.ndarray | None = None if scores else np.zeros((P, N, d))
    rw = np.empty((P, N, H, q)) if per_step else None
    C = np.empty((P, N, H, d)) if per_step else None
    Hs = np.zeros((P, N, d, d)) if hessian else None
    g_online = np.zeros((P, q, d)) if gpomdp else None
    g_episodes = np.zeros((P, N, q, d)) if gpomdp and contributions else None
    alive: np.ndarray | None = None  # (P, N, 1) mask, only for domains that end episodes early
    steps = 0  # real steps, counted only when the domain can end episodes early
    vt = policy.variance_terms(theta)  # constant over the rollout
    for t in range(H):
        phi = policy.phi(s)  # once per step, shared by the sample and the score
        a, e = policy.sample(theta, s, rng, phi=phi, residual=True, var_terms=vt)
        if scores:
            g, h = policy.score_and_hessian(
                theta, s, a, hessian=hessian, phi=phi, residual=e, var_terms=vt
            )
            if alive is not None:
                g = g * alive
                h = None if h is None else h * alive[..., None]
            if G is None:
                G = np.zeros_like(g)
            G += g
            if hessian:
                Hs += h
        out = domain.step(s.reshape(P * N, -1), a.reshape(P * N, -1), rng)
        s_next, r = out[0], out[1].reshape(P, N, q) * omega[t]
        if alive is not None:
            r = r * alive
        if len(out) > 2:
            steps += P * N if alive is None else int(alive.sum())
            done = np.asarray(out[2], dtype=bool).reshape(P, N, 1)
            alive = (~done if alive is None else alive * ~done).astype(float)
        R += r
        if per_step:
            rw[:, :, t] = r
            C[:, :, t] = G
        if gpomdp:
            Gc = np.ascontiguousarray(G)
            b = _optimal_baseline(Gc, r)
            g_online += np.einsum("pnk,pni->pik", Gc, r) - Gc.sum(1)[:, None, :] * b
            if g_episodes is not None:
                g_episodes += Gc[:, :, None, :] * (r[:, :, :, None] - b[:, None, :, :])
        s = s_next.reshape(s.shape)
        if alive is not None and not alive.any():  # every episode has ended: only zeros remain
            if per_step:
                rw[:, :, t + 1 :] = 0.0
                C[:, :, t + 1 :] = G[:, :, None]
            break
    if gpomdp:
        g_online /= N
    G = np.ascontiguousarray(G)
    return Batch(
        returns=R, score_sum=G, step_rewards=rw, cum_score=C, hess_sum=Hs, gpomdp_grad=g_online,
        gpomdp_episodes=g_episodes, steps=None if alive is None else steps,
    )  # fmt: skip


def _transposable(domain: Domain, policy: LinearGaussianPolicy) -> bool:
    """Whether :func:`rollout` may run in the component-major layout: a domain whose episodes
    never end early and that steps such batches (``step_transposed``, e.g. the LQG), and a
    policy on the raw state."""
    return isinstance(domain, Transposed) and policy.features is None


def _rollout_transposed(
    domain: Domain,
    policy: LinearGaussianPolicy,
    theta: np.ndarray,
    N: int,
    H: int,
    rng: np.random.Generator,
    omega: np.ndarray,
    *,
    gpomdp: bool,
    contributions: bool,
) -> Batch:
    """:func:`rollout` with scores (no ``per_step``, no ``hessian``), the same numbers bit for bit,
    in a component-major layout: every per-step array is ``[P, component, N]``, so that each
    elementwise operation is one contiguous loop over the episodes, however small the state,
    action and parameter dimensions are.

    The draws are those of the loop (``standard_normal((P, N, m))`` per step, used transposed);
    the products and the sums are the loop's: the same operations on the same operands, and
    the four G(PO)MDP sums over the episodes are accumulated in episode order, as the loop's
    ``einsum`` and ``sum`` do (both add ``n = 0, 1, …`` in turn), by the compiled
    :func:`mopg._gpomdp_kernel.gpomdp_step`, which also accumulates the per-episode G(PO)MDP
    terms (``[P, N, q, d]``). Buffers are reused between steps.
    """
    if gpomdp:
        from mopg._gpomdp_kernel import gpomdp_step  # deferred: numba, for G(PO)MDP only
    P, q, d, m = theta.shape[0], domain.n_obj, policy.d, policy.n_actions
    s0 = domain.reset(P * N, rng)
    s = np.ascontiguousarray(s0.reshape(P, N, -1).transpose(0, 2, 1))
    vt = policy.variance_terms(theta)
    sd = np.sqrt(vt[0])[:, :, None]
    R = np.zeros((P, q, N))
    C = np.zeros((P, d, N))
    z = np.empty((P, N, m))
    g_online = np.zeros((P, q, d)) if gpomdp else None
    g_episodes = np.zeros((P, N, q, d)) if gpomdp and contributions else np.empty((0, 0, 0, 0))
    fused = (
        domain.policy_step_transposed(policy, vt) if isinstance(domain, FusedPolicyStep) else None
    )
    if fused is None:
        g, e = np.empty((P, d, N)), np.empty((P, m, N))
    r = np.empty((P, q, N))
    for t in range(H):
        mu = policy.action_mean_transposed(theta, s)
        rng.standard_normal(out=z)
        if fused is not None:  # the same operations, compiled (e.g. LQG.policy_step_transposed)
            fused(mu, z, s, C, R, r, omega[t])
        else:
            np.multiply(sd, z.transpose(0, 2, 1), out=e)
            a = mu + e
            C += policy.score_transposed(s, e, vt, out=g)
            s, r = domain.step_transposed(s, a)
            r *= omega[t]
            R += r
        if gpomdp:
            gpomdp_step(C, r, g_online, g_episodes, contributions)
    if g_online is not None:
        g_online /= N
    return Batch(
        returns=np.ascontiguousarray(R.transpose(0, 2, 1)),
        score_sum=np.ascontiguousarray(C.transpose(0, 2, 1)),
        gpomdp_grad=g_online,
        gpomdp_episodes=g_episodes if gpomdp and contributions else None,
    )


def _concatenate(parts: list[Batch]) -> Batch:
    """One :class:`Batch` of the policies of consecutive rollouts (policy axis first)."""

    def cat(name: str) -> np.ndarray | None:
        arrays = [getattr(b, name) for b in parts]
        return None if arrays[0] is None else np.concatenate(arrays, axis=0)

    steps = [b.steps for b in parts]
    return Batch(
        returns=cat("returns"), score_sum=cat("score_sum"), step_rewards=cat("step_rewards"),
        cum_score=cat("cum_score"), hess_sum=cat("hess_sum"), gpomdp_grad=cat("gpomdp_grad"),
        gpomdp_episodes=cat("gpomdp_episodes"),
        steps=None if any(x is None for x in steps) else int(sum(steps)),
    )  # fmt: skip


def _optimal_baseline(G: np.ndarray, R: np.ndarray) -> np.ndarray:
    """The component-wise optimal baseline ``b[P, q, d] = Σ_n G_nk² R_ni / Σ_n G_nk²`` of scores
    ``G[P, N, d]`` and returns ``R[P, N, q]`` (REINFORCE; G(PO)MDP step by step)."""
    G2 = G * G
    return _safe_ratio(np.einsum("pnk,pni->pik", G2, R), G2.sum(1)[:, None, :])


def _safe_ratio(num: np.ndarray, den: np.ndarray) -> np.ndarray:
    """``num / den`` with 0 where ``den == 0`` (a score component that never varies)."""
    return np.divide(
        num, den, out=np.zeros(np.broadcast_shapes(num.shape, den.shape)), where=den > 0
    )


def reinforce(batch: Batch) -> np.ndarray:
    """REINFORCE with the component-wise optimal baseline ``b_{ik} = Σ_n G_nk² R_ni / Σ_n G_nk²``.

    ``ĝ_ik = (1/N) Σ_n G_nk (R_ni − b_ik)``. Returns ``DJ[P, q, d]``.
    """
    G, R = batch.score_sum, batch.returns
    b = _optimal_baseline(G, R)
    N = batch.episodes
    return (np.einsum("pnk,pni->pik", G, R) - G.sum(1)[:, None, :] * b) / N


def gpomdp(batch: Batch) -> np.ndarray:
    """G(PO)MDP with the time- and component-wise optimal baseline.

    ``ĝ_ik = (1/N) Σ_n Σ_t C_ntk (ω_t r_nti − b_tik)``,
    ``b_tik = Σ_n C_ntk² ω_t r_nti / Σ_n C_ntk²``. Returns ``DJ[P, q, d]``.
    """
    if batch.gpomdp_grad is not None:
        return batch.gpomdp_grad
    if batch.cum_score is None or batch.step_rewards is None:
        raise ValueError("G(PO)MDP needs a rollout with per_step=True or gpomdp=True")
    C, rw = batch.cum_score, batch.step_rewards
    C2 = C * C
    b = _safe_ratio(np.einsum("pnhk,pnhi->phik", C2, rw), C2.sum(1)[:, :, None, :])
    N = batch.episodes
    return (np.einsum("pnhk,pnhi->pik", C, rw) - np.einsum("phk,phik->pik", C.sum(1), b)) / N


def fisher(batch: Batch) -> np.ndarray:
    """Estimated Fisher information ``F̂[P, d, d] = Cov(G)`` of the trajectory score (the matrix
    eNAC inverts; ``E[G] = 0`` so it estimates ``E[G Gᵀ]``)."""
    G = batch.score_sum
    Gc = G - G.mean(1, keepdims=True)
    return np.einsum("pnk,pnl->pkl", Gc, Gc) / batch.episodes


def episode_terms(batch: Batch, estimator: str) -> np.ndarray:
    """Per-episode terms ``x[P, N, q, d]`` of the gradient estimate (their mean over ``N`` is it):
    G(PO)MDP from the rollout, REINFORCE ``G_n (R_n − b)``, and for eNAC the terms
    ``(G_n − Ḡ)(R_n − R̄)`` of the matching vanilla gradient ``F̂ w``. Standard errors of any
    linear function of the gradients follow from their covariance over ``N``."""
    G, R = batch.score_sum, batch.returns
    if estimator == "gpomdp":
        if batch.gpomdp_episodes is None:
            raise ValueError("per-episode G(PO)MDP terms need a rollout with contributions=True")
        return batch.gpomdp_episodes
    if estimator == "reinforce":
        b = _optimal_baseline(G, R)
        return G[:, :, None, :] * (R[:, :, :, None] - b[:, None])
    if estimator == "enac":
        Gc = G - G.mean(1, keepdims=True)
        Rc = R - R.mean(1, keepdims=True)
        return Gc[:, :, None, :] * Rc[:, :, :, None]
    raise ValueError(
        f"unknown gradient estimator {estimator!r}; expected one of {', '.join(GRADIENT_ESTIMATORS)}"
    )


def enac(batch: Batch) -> tuple[np.ndarray, np.ndarray]:
    """Episodic natural actor-critic with its optimal (constant) baseline (Peters & Schaal 2008).

    Solves the least-squares problem ``R_n ≈ G_nᵀ w + J`` for each objective; ``w`` estimates the
    natural gradient ``F⁻¹∇J``. Returns ``(w[P, q, d], F̂[P, d, d])`` with ``F̂ = Cov(G)`` the
    centred Fisher estimate, so that ``F̂ w`` is the matching vanilla-gradient estimate.
    """
    G, R = batch.score_sum, batch.returns
    Gc = G - G.mean(1, keepdims=True)
    Rc = R - R.mean(1, keepdims=True)
    N = batch.episodes
    F = np.einsum("pnk,pnl->pkl", Gc, Gc) / N
    g = np.einsum("pnk,pni->pki", Gc, Rc) / N
    # a diverged policy (non-finite scores) gets nan, which the runner reports in one line
    ok = np.isfinite(F).all(axis=(1, 2)) & np.isfinite(g).all(axis=(1, 2))
    w = np.full(g.shape, np.nan)
    w[ok] = np.linalg.pinv(F[ok], hermitian=True) @ g[ok]  # (P, d, q)
    return w.transpose(0, 2, 1), F


def hessian(batch: Batch) -> np.ndarray:
    """Hessian estimator of paper [5] with the element-wise optimal baseline (docs/methods.md §4).

    ``X_n = G_n G_nᵀ + Σ_t ∇²log π(a_t|s_t)``, ``b_{i,kl} = Σ_n X_nkl² R_ni / Σ_n X_nkl²`` and
    ``Ĥ_i = (1/N) Σ_n (R_ni − b_i) ∘ X_n``. Returns ``HJ[P, q, d, d]``.
    """
    if batch.hess_sum is None:
        raise ValueError("the Hessian estimator needs a rollout with hessian=True")
    G, R = batch.score_sum, batch.returns
    X = np.einsum("pnk,pnl->pnkl", G, G) + batch.hess_sum
    X2 = X * X
    b = _safe_ratio(np.einsum("pnkl,pni->pikl", X2, R), X2.sum(1)[:, None])
    N = batch.episodes
    HJ = (np.einsum("pnkl,pni->pikl", X, R) - X.sum(1)[:, None] * b) / N
    return 0.5 * (HJ + HJ.swapaxes(-1, -2))


def gradient(batch: Batch, estimator: str) -> np.ndarray:
    """Dispatch to the named gradient estimator; returns ``DJ[P, q, d]`` (eNAC: natural gradient)."""
    if estimator == "reinforce":
        return reinforce(batch)
    if estimator == "gpomdp":
        return gpomdp(batch)
    if estimator == "enac":
        return enac(batch)[0]
    raise ValueError(
        f"unknown gradient estimator {estimator!r}; expected one of {', '.join(GRADIENT_ESTIMATORS)}"
    )
