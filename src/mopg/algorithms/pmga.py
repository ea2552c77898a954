"""Policy-manifold gradient algorithm — PMGA (paper V, equation (2); docs/methods.md §9).

A manifold ``θ = φ_ρ(t)``, ``t ∈ T`` (the ``b``-simplex, ``b = q − 1``), is mapped by the returns
onto the approximate front ``J(φ_ρ(T))``. PMGA maximises (paper V-A)

    ``L(ρ) = ∫_T I(J(φ_ρ(t))) Vol(T(t)) dt``,   ``T = D_θJ · D_tφ_ρ``  (``q × b``),
    ``Vol(X) = √det(XᵀX)``,

with ``I`` a Pareto-optimality indicator (:mod:`mopg.indicators`, maximised), by normalised
gradient ascent on ``ρ``. The integral is a weighted sum over nodes ``t_n``:
``L ≈ Σ_n w_n I_n Vol_n`` — a deterministic quadrature (exact setting) or ``n_points`` random
points per iteration (sampled setting), :func:`mopg.manifolds.simplex_points` / ``simplex_sample``.

Gradient, equation (2) of the paper, for each ``ρ_i``::

    ∂L/∂ρ_i = ∫ ∂/∂ρ_i (I∘J∘φ_ρ) Vol(T) dt
            + ∫ (I∘J∘φ_ρ) Vol(T) vec((TᵀT)⁻ᵀ)ᵀ N_b (I_b ⊗ Tᵀ) D_ρi T dt

    D_ρi T = (D_tφᵀ ⊗ I_q) D_θ(DJ) D_ρi φ + (I_b ⊗ D_θJ) D_ρi(D_tφ)

with ``N_b = ½(I_{b²} + K_bb)`` (``K_bb`` the commutation matrix, ``K vec(A) = vec(Aᵀ)``),
``D_ρi T`` and ``D_ρi(D_tφ)`` column-major vectorised (``vec``), and ``D_θ(DJ)`` the
``(q·d × d)`` Jacobian of ``vec(DJ)``: row ``i + q·(m − 1)`` holds ``∂²J_i/∂θ_m∂θ_·`` (objective
index fastest, :func:`stack_hessian`). The reference toolbox's sampled code stacked the Hessians
block-wise per objective, which is wrong whenever ``q > 1`` and ``d > 1`` (docs/methods.md §9, §14).

The first term is ``(dI/dθ) · D_ρi φ`` where ``dI/dθ = (dI/dJ) · D_θJ`` for the indicators of
``J`` only; :class:`~mopg.indicators.ParetoNorm` also depends on ``D_θJ`` and gives ``dI/dθ``
through the Hessian (``value_and_grad_theta(J, DJ, HJ)``), so every indicator takes one path.

Update (docs/methods.md §9): a step rule of :mod:`mopg.steps` — ``ρ ← ρ + α ∇L/‖∇L‖``
(``Unit``, the reference's), ``α ∇L`` (``Fixed``) or Adam — with the reference's in-learning
step-size tuning (``tuning="revert_halve"``: when ``L`` at the trial point is lower than at the
current point, the trial is rejected, ``ρ`` stays, ``α`` is halved and the step is retried with
the stored gradient). See :func:`pmga` for exactly what is counted.

Shapes (batch axis first): ``t[N, b]``, ``rho[k]``, ``theta[N, d]``, ``J[N, q]``,
``DJ[N, q, d]``, ``HJ[N, q, d, d]``.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np

from mopg.directions import Metric, fisher_metric
from mopg.estimators import step_weights as _step_weights
from mopg.indicators import describe_indicator
from mopg.manifolds import ManifoldJet, describe_manifold, simplex_points, simplex_sample
from mopg.oracles import Estimate, Oracle
from mopg.results import Result
from mopg.steps import IterateAverage, StepRule, step_rule

__all__ = [
    "ImportanceOracle",
    "PMGAInfo",
    "commutation_matrix",
    "equation2",
    "front_at",
    "front_nodes",
    "objective_and_gradient",
    "pmga",
    "stack_hessian",
    "volume",
]

Integration = Literal["quadrature", "monte_carlo"]
Tuning = Literal["revert_halve", "none"]


# --------------------------------------------------------------------------------- linear algebra
def stack_hessian(HJ: np.ndarray, *, layout: str = "interleaved") -> np.ndarray:
    """The stacked Hessian ``D_θ(DJ)[N, q·d, d]`` of ``HJ[N, q, d, d]`` (paper V-A).

    ``layout="interleaved"`` (correct): row ``i + q·m`` (0-based) holds ``∂²J_i/∂θ_m∂θ_·``, i.e.
    the Jacobian of the column-major ``vec(DJ)``. ``layout="blockwise"`` reproduces the reference
    toolbox's sampled code (row ``m + d·i``), kept only to show that it is wrong (docs/methods.md §14).
    """
    HJ = np.asarray(HJ, dtype=float)
    N, q, d, _ = HJ.shape
    if layout == "interleaved":
        return HJ.transpose(0, 2, 1, 3).reshape(N, d * q, d)
    if layout == "blockwise":
        return HJ.reshape(N, q * d, d)
    raise ValueError(f"unknown Hessian layout {layout!r}; expected 'interleaved' or 'blockwise'")


def commutation_matrix(b: int) -> np.ndarray:
    """``K_bb`` (``b² × b²``): ``K vec(A) = vec(Aᵀ)`` for ``A`` of shape ``b × b``."""
    K = np.zeros((b * b, b * b))
    for i in range(b):
        for j in range(b):
            K[i * b + j, j * b + i] = 1.0
    return K


def _vec(M: np.ndarray) -> np.ndarray:
    """Column-major ``vec`` of a batch ``M[N, r, c] -> [N, r·c]`` (index ``row + r·col``)."""
    return M.transpose(0, 2, 1).reshape(M.shape[0], -1)


def _kron(A: np.ndarray, B: np.ndarray) -> np.ndarray:
    """Batched Kronecker product ``A[N, a, c] ⊗ B[N, i, j] -> [N, a·i, c·j]`` (either may be 2-D)."""
    A = A if A.ndim == 3 else A[None]
    B = B if B.ndim == 3 else B[None]
    N = max(A.shape[0], B.shape[0])
    out = np.einsum("nac,nij->naicj", A, B)
    return out.reshape(N, A.shape[1] * B.shape[1], A.shape[2] * B.shape[2])


def volume(T: np.ndarray) -> np.ndarray:
    """``Vol(T) = √det(TᵀT)`` for a batch ``T[N, q, b]``."""
    G = np.einsum("nqa,nqc->nac", T, T)
    return np.sqrt(np.maximum(np.linalg.det(G), 0.0))


# --------------------------------------------------------------------------------- equation (2)
@dataclass(frozen=True)
class PMGAInfo:
    """Per-node quantities of one evaluation of ``L`` (``info`` of :func:`objective_and_gradient`)."""

    t: np.ndarray  # [N, b]
    weights: np.ndarray  # [N]
    theta: np.ndarray  # [N, d]
    J: np.ndarray  # [N, q]
    I: np.ndarray  # [N] indicator values
    vol: np.ndarray  # [N] Vol(T)
    grad_nodes: np.ndarray  # [N, k] integrand of ∂L/∂ρ
    samples: int  # environment steps spent by the oracle
    #: ``F_ρ = (1/N) Σ_n D_ρφ(t_n)ᵀ F(θ_n) D_ρφ(t_n)`` [k, k], the Fisher information of the
    #: manifold's policies pulled back to ρ (averaged over the nodes), when the oracle gives F
    F_rho: np.ndarray | None = None


def equation2(
    jet: ManifoldJet,
    est: Estimate,
    indicator: Any,
    *,
    D_theta_DJ: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Integrands of ``L`` and of its gradient at the nodes: ``(I[N], Vol[N], f[N], g[N, k])``
    with ``f = I·Vol`` and ``g[n, i]`` the integrand of ``∂L/∂ρ_i`` in equation (2).

    ``D_theta_DJ[N, q·d, d]`` overrides the stacked Hessian (default ``stack_hessian(est.HJ)``).
    """
    DJ, HJ = est.DJ, est.HJ
    if DJ is None or HJ is None:
        raise ValueError(
            "PMGA needs the Jacobian and the Hessian of J: call the oracle with order=2"
        )
    N, q, d = DJ.shape
    b = jet.D_t.shape[2]
    D_t_phi, D_rho_phi = jet.D_t, jet.D_rho  # [N, d, b], [N, d, k]
    if D_theta_DJ is None:
        D_theta_DJ = stack_hessian(HJ)  # [N, q·d, d], row i + q·m

    # T = D_θJ · D_tφ_ρ  (q × b) and its volume
    T = np.einsum("nqd,ndb->nqb", DJ, D_t_phi)
    TtT = np.einsum("nqa,nqc->nac", T, T)  # TᵀT (b × b)
    vol = np.sqrt(np.maximum(np.linalg.det(TtT), 0.0))

    # indicator and its θ-gradient (dI/dJ · D_θJ, or through HJ for ParetoNorm)
    I, dI_dtheta = indicator.value_and_grad_theta(est.J, DJ, HJ)  # [N], [N, d]

    # first term of (2): ∂/∂ρ_i (I∘J∘φ_ρ) Vol(T) = (dI/dθ · D_ρi φ) Vol
    first = np.einsum("nd,ndk->nk", dI_dtheta, D_rho_phi) * vol[:, None]

    # D_ρi T = (D_tφᵀ ⊗ I_q) D_θ(DJ) D_ρi φ + (I_b ⊗ D_θJ) D_ρi(D_tφ)   (vec'd, q·b × k)
    kron_Dt_Iq = _kron(D_t_phi.transpose(0, 2, 1), np.eye(q))  # [N, q·b, q·d]
    kron_Ib_DJ = _kron(np.eye(b), DJ)  # [N, q·b, d·b]
    vec_D_rho_D_t = jet.D_rho_D_t.transpose(0, 2, 1, 3).reshape(N, d * b, -1)  # [N, d·b, k]
    D_rho_T = kron_Dt_Iq @ (D_theta_DJ @ D_rho_phi) + kron_Ib_DJ @ vec_D_rho_D_t

    # second term of (2): I Vol vec((TᵀT)⁻ᵀ)ᵀ N_b (I_b ⊗ Tᵀ) D_ρi T
    N_b = 0.5 * (np.eye(b * b) + commutation_matrix(b))
    # (pseudo-inverse: where Vol = 0 the term vanishes anyway, and TᵀT is symmetric)
    vec_inv = _vec(np.linalg.pinv(TtT, hermitian=True).transpose(0, 2, 1))  # vec((TᵀT)⁻ᵀ) [N, b²]
    kron_Ib_Tt = _kron(np.eye(b), T.transpose(0, 2, 1))  # I_b ⊗ Tᵀ  [N, b², b·q]
    row = np.einsum("na,ac,ncx->nx", vec_inv, N_b, kron_Ib_Tt)  # [N, q·b]
    second = (I * vol)[:, None] * np.einsum("nx,nxk->nk", row, D_rho_T)

    return I, vol, I * vol, first + second


def objective_and_gradient(
    manifold: Any,
    rho: np.ndarray,
    t: np.ndarray,
    weights: np.ndarray,
    oracle: Oracle,
    indicator: Any,
    *,
    rng: np.random.Generator | None = None,
) -> tuple[float, np.ndarray, PMGAInfo]:
    """``L(ρ) ≈ Σ_n w_n I(J(φ_ρ(t_n))) Vol(T_n)`` and ``∂L/∂ρ`` from equation (2).

    With a set indicator (``indicator.set_valued``, e.g. :class:`mopg.indicators.Hypervolume`)
    ``L(ρ) = I({J(φ_ρ(t_n))}_n)`` and ``∂L/∂ρ = Σ_n ∂I/∂J_n · DJ(θ_n) · D_ρφ(t_n)``: the
    weights are unused (a node indicator, ``uses_nodes``, such as
    :class:`mopg.indicators.WeightedSum`, is given ``t`` and the weights as well), the oracle
    is asked for ``J`` and ``DJ`` only (``order=1``),
    ``info.I`` holds each node's exclusive contribution and ``info.vol`` ones.

    ``t[N, b]`` and ``weights[N]`` are integration nodes (a quadrature, or random points with
    Monte-Carlo weights ``vol(T)/N``); the oracle is asked for ``J``, ``DJ`` and ``HJ`` at
    ``θ_n = φ_ρ(t_n)`` in one batch (``order=2``). Returns ``(L, dL/dρ[k], info)``.
    """
    rho = np.asarray(rho, dtype=float)
    t = np.asarray(t, dtype=float)
    weights = np.asarray(weights, dtype=float)
    if weights.shape != (t.shape[0],):
        raise ValueError(f"weights must have shape ({t.shape[0]},), got {weights.shape}")
    jet = manifold.jet(rho, t)
    if getattr(indicator, "set_valued", False):
        # a set indicator (the hypervolume): L is a function of the nodes' images, not an
        # integral, so the weights and the volume play no part and no Hessian is needed
        est = oracle(jet.theta, order=1, rng=rng)
        if getattr(indicator, "uses_nodes", False):  # the weighted sum: λ(t_n), w_n
            L, dL_dJ = indicator.value_and_grad(est.J, t, weights)
            I = indicator.contributions(est.J, t)
        else:
            L, dL_dJ = indicator.value_and_grad(est.J)
            I = indicator.contributions(est.J)
        g = np.einsum("nq,nqd,ndk->nk", dL_dJ, est.DJ, jet.D_rho)
        vol, dL = np.ones(len(t)), g.sum(axis=0)
        L = float(L)
    else:
        est = oracle(jet.theta, order=2, rng=rng)
        I, vol, f, g = equation2(jet, est, indicator)
        L = float(weights @ f)
        dL = weights @ g
    F_rho = None
    if est.F is not None:
        F_rho = np.einsum("ndk,nde,nel->kl", jet.D_rho, est.F, jet.D_rho) / len(t)
    info = PMGAInfo(
        t=t, weights=weights, theta=jet.theta, J=est.J, I=I, vol=vol, grad_nodes=g,
        samples=int(est.samples), F_rho=F_rho,
    )  # fmt: skip
    return L, dL, info


def front_at(
    manifold: Any,
    rho: np.ndarray,
    t: np.ndarray,
    oracle: Oracle,
    *,
    rng: np.random.Generator | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """The continuous front queried at ``t[N, b]``: ``(θ = φ_ρ(t) [N, d], J(θ) [N, q])``."""
    theta = manifold.phi(np.asarray(rho, dtype=float), np.asarray(t, dtype=float))
    return theta, oracle(theta, order=0, rng=rng).J


def front_nodes(b: int, n: int | None = None) -> np.ndarray:
    """Discretisation of ``T`` for the returned front: ``n`` (default 1001) equispaced points on
    ``[0, 1]`` (``b = 1``); the triangular grid whose size is nearest ``n`` (default step 1/44,
    1035 points) for ``b = 2``; a Sobol' set of ``n`` (default 1024) points otherwise."""
    if n is not None and n < 2:
        raise ValueError(f"a front needs at least 2 points, got {n}")
    if b == 1:
        return np.linspace(0.0, 1.0, n or 1001)[:, None]
    if b == 2:
        k = 44 if n is None else max(1, round((np.sqrt(8 * n + 1) - 3) / 2))
        return simplex_points(2, (k + 1) * (k + 2) // 2, "grid")[0]
    return simplex_points(b, n or 1024, "sobol")[0]


# --------------------------------------------------------------------------------- sample reuse
def _logsumexp(x: np.ndarray, axis: int) -> np.ndarray:
    m = np.max(x, axis=axis, keepdims=True)
    return np.squeeze(m, axis) + np.log(np.exp(x - m).sum(axis))


def _weighted_baseline(w: np.ndarray, X2: np.ndarray, Y: np.ndarray) -> np.ndarray:
    """``Σ_τ w X² Y / Σ_τ w X²`` over the trajectory axis 1 (0 where the denominator is 0)."""
    num = np.einsum("pn,pn...k,pni->pi...k", w, X2, Y)
    den = np.einsum("pn,pn...k->p...k", w, X2)[:, None]
    return np.divide(num, den, out=np.zeros_like(num), where=den > 0)


class ImportanceOracle:
    """Sampled ``J``, ``DJ`` (G(PO)MDP) and ``HJ`` at every ``θ_n`` of a call from the trajectories
    of all of them — and of the last ``memory − 1`` calls — through self-normalised multiple
    importance sampling with the balance heuristic (docs/methods.md §9, "Sample reuse").

    Each call draws ``episodes × horizon`` fresh steps per ``θ_n`` (the only ``samples``
    counted). Pooling the ``K`` behaviour policies ``θ_j`` of the stored calls, each with the
    same number ``M`` of episodes, a trajectory ``τ`` gets for target ``θ_n`` the weight
    ``w_n(τ) = p(τ|θ_n) / ((1/K) Σ_j p(τ|θ_j))`` (``≤ K``), normalised to sum to one over the
    pool; the transition densities cancel, so only the policy's log-likelihoods are needed.
    The estimators are the plain ones with ``1/N`` replaced by these weights and the scores
    taken under ``θ_n``: ``Ĵ_n = Σ w̄ R``, G(PO)MDP with the weighted per-step baseline and the
    Hessian estimator with the weighted element-wise baseline. ``order=0`` is the plain oracle.
    """

    def __init__(self, base: Any, *, memory: int = 1) -> None:
        self.base = base
        self.domain, self.policy = base.domain, base.policy
        self.episodes, self.horizon = int(base.episodes), int(base.horizon)
        self.memory = int(memory)
        self._pool: list[tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]] = []
        if getattr(base, "estimator", "gpomdp") != "gpomdp":
            raise ValueError("reuse=importance implements the G(PO)MDP estimator only")

    @property
    def n_obj(self) -> int:
        return int(self.base.n_obj)

    @property
    def dim(self) -> int:
        return int(self.base.dim)

    def _simulate(
        self, theta: np.ndarray, rng: np.random.Generator
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """States ``s[H, T, ·]``, actions ``a[H, T, m]`` and weighted rewards ``r[H, T, q]`` of
        ``T = P·M`` fresh episodes, episode ``p·M + i`` drawn from ``theta[p]``."""
        P, M, H = theta.shape[0], self.episodes, self.horizon
        dom, pol = self.domain, self.policy
        omega = _step_weights(dom, H)
        s = dom.reset(P * M, rng)
        S, A, R = [], [], []
        for t in range(H):
            sp = s.reshape(P, M, *s.shape[1:])
            a = pol.sample(theta, sp, rng).reshape(P * M, -1)
            out = dom.step(s, a, rng)
            if len(out) > 2:
                raise ValueError("reuse=importance needs a domain whose episodes never end early")
            S.append(s)
            A.append(a)
            R.append(np.asarray(out[1]).reshape(P * M, -1) * omega[t])
            s = out[0]
        return np.stack(S), np.stack(A), np.stack(R)

    def __call__(
        self, theta: np.ndarray, *, order: int = 2, rng: np.random.Generator | None = None
    ) -> Estimate:
        if order < 1:
            return self.base(theta, order=order, rng=rng)
        if rng is None:
            raise ValueError("a sampled oracle needs an explicit numpy Generator (rng=...)")
        theta = self.policy.check_theta(np.atleast_2d(np.asarray(theta, dtype=float)))
        S, A, R = self._simulate(theta, rng)
        behaviour = np.repeat(theta, self.episodes, axis=0)  # [T, d]
        self._pool = [*self._pool, (behaviour, S, A, R)][-self.memory :]
        Bh = np.concatenate([p[0] for p in self._pool])
        S = np.concatenate([p[1] for p in self._pool], axis=1)
        A = np.concatenate([p[2] for p in self._pool], axis=1)
        R = np.concatenate([p[3] for p in self._pool], axis=1)
        J, DJ, HJ = self._estimates(theta, np.unique(Bh, axis=0), S, A, R, order)
        samples = theta.shape[0] * self.episodes * self.horizon
        return Estimate(J=J, DJ=DJ, HJ=HJ, samples=samples)

    def _estimates(
        self, theta: np.ndarray, behaviours: np.ndarray, S: np.ndarray, A: np.ndarray,
        R: np.ndarray, order: int,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:  # fmt: skip
        pol = self.policy
        H, T = A.shape[0], A.shape[1]
        P, K = theta.shape[0], behaviours.shape[0]
        # log-likelihoods of every pooled trajectory under the targets and the behaviours
        ll_t = np.zeros((P, T))
        ll_b = np.zeros((K, T))
        for t in range(H):
            ll_t += pol.log_prob(theta, np.broadcast_to(S[t], (P, *S[t].shape)),
                                 np.broadcast_to(A[t], (P, *A[t].shape)))  # fmt: skip
            ll_b += pol.log_prob(behaviours, np.broadcast_to(S[t], (K, *S[t].shape)),
                                 np.broadcast_to(A[t], (K, *A[t].shape)))  # fmt: skip
        log_w = ll_t - (_logsumexp(ll_b, 0) - np.log(K))[None]
        w = np.exp(log_w - log_w.max(1, keepdims=True))
        w /= w.sum(1, keepdims=True)  # self-normalised, [P, T]
        Rtot = R.sum(0)  # [T, q]
        J = w @ Rtot
        # G(PO)MDP with weights: Σ_t Σ_τ w C_t (r_t − b_t), b_t = Σ w C_t² r_t / Σ w C_t²
        d = pol.d
        C = np.zeros((P, T, d))
        Hs = np.zeros((P, T, d, d)) if order >= 2 else None
        DJ = np.zeros((P, self.n_obj, d))
        for t in range(H):
            st = np.broadcast_to(S[t], (P, *S[t].shape))
            at = np.broadcast_to(A[t], (P, *A[t].shape))
            g, h = pol.score_and_hessian(theta, st, at, hessian=order >= 2)
            C += g
            if Hs is not None:
                Hs += h
            r = np.broadcast_to(R[t], (P, *R[t].shape))  # [P, T, q]
            b = _weighted_baseline(w, C * C, r)  # [P, q, d]: per objective and parameter
            DJ += (
                np.einsum("pn,pnk,pni->pik", w, C, r)
                - np.einsum("pn,pnk->pk", w, C)[:, None, :] * b
            )
        HJ = None
        if Hs is not None:
            X = np.einsum("pnk,pnl->pnkl", C, C) + Hs
            Rb = np.broadcast_to(Rtot, (P, *Rtot.shape))
            bH = _weighted_baseline(w, X * X, Rb)  # [P, q, d, d]
            HJ = (
                np.einsum("pn,pnkl,pni->pikl", w, X, Rb)
                - np.einsum("pn,pnkl->pkl", w, X)[:, None] * bH
            )
            HJ = 0.5 * (HJ + HJ.swapaxes(-1, -2))
        return J, DJ, HJ


# --------------------------------------------------------------------------------- algorithm
def _equal_weights(
    nodes: Callable[[], tuple[np.ndarray, np.ndarray]],
) -> Callable[[], tuple[np.ndarray, np.ndarray]]:
    """``nodes`` with each evaluation's total weight ``Σ w`` shared equally among its nodes."""

    def equal() -> tuple[np.ndarray, np.ndarray]:
        t, w = nodes()
        return t, np.full(len(w), float(np.sum(w)) / len(w))

    return equal


def integration_nodes(
    b: int,
    integration: Integration,
    n_points: int | None,
    quadrature: str | None,
    rng: np.random.Generator,
) -> Callable[[], tuple[np.ndarray, np.ndarray]]:
    """The nodes and weights ``(t[N, b], w[N])`` of each evaluation of ``L`` (see :func:`pmga`):
    the same quadrature every time, or ``n_points`` fresh uniform points drawn from ``rng``."""
    if integration == "quadrature":
        n = n_points if n_points is not None else {1: 512, 2: 1326}.get(b, 1024)
        kind = quadrature if quadrature is not None else {1: "trapezoid", 2: "grid"}.get(b, "sobol")
        t_fixed, w_fixed = simplex_points(b, n, kind)
        return lambda: (t_fixed, w_fixed)
    if integration == "monte_carlo":
        n = n_points if n_points is not None else 5
        return lambda: simplex_sample(b, n, rng)
    raise ValueError(f"unknown integration {integration!r}; expected 'quadrature' or 'monte_carlo'")


def pmga(
    oracle: Oracle,
    manifold: Any,
    rho0: np.ndarray,
    indicator: Any,
    *,
    alpha: float,
    iterations: int,
    integration: Integration = "quadrature",
    n_points: int | None = None,
    quadrature: str | None = None,
    step: StepRule | str = "unit",
    tuning: Tuning = "revert_halve",
    tol: float = 0.0,
    min_alpha: float = 1e-10,
    rel_tol: float = 0.0,
    alpha_decay: float = 0.0,
    monitor: Callable[[np.ndarray], float] | None = None,
    target_loss: float = 0.0,
    front_t: np.ndarray | None = None,
    natural: bool = False,
    fisher_reg: float = 1e-6,
    average: float = 0.0,
    node_weights: str = "quadrature",
    rng: np.random.Generator | None = None,
) -> Result:
    """Run PMGA from ``rho0`` for ``iterations`` updates of ``ρ`` (docs/methods.md §9).

    Integration of ``L`` and ``∇L`` over ``T``:

    * ``"quadrature"`` (exact setting): fixed nodes ``simplex_points(b, n_points, quadrature)``
      — default ``b = 1`` the trapezoid rule on 512 nodes (the reference code), ``b = 2`` the
      piecewise-linear cubature on the triangular grid of step 1/50 (1326 nodes). (A Gauss rule
      is no better on the triangle: near its optimum the 3-objective LQG manifold folds, and
      ``Vol = |det|^{1/2}`` has a kink along the fold, so every rule converges slowly there;
      ``b ≥ 3``: 1024 Sobol' points);
    * ``"monte_carlo"`` (sampled setting): ``n_points`` (default 5) fresh uniform points per
      iteration, ``simplex_sample``. The oracle's ``L`` and ``∇L`` are then estimated at random
      ``t``; it is the same code path for the exact and the sampled oracle.

    Update of ``ρ`` (ascent, ``L`` is maximised): ``ρ ← ρ + Δ`` with ``Δ`` from the step rule
    ``step`` (a :class:`mopg.steps.StepRule` or its name: ``"unit"`` ``α g/‖g‖``, ``"fixed"``
    ``α g``, ``"adam"``); a rejected trial keeps the rule's previous state. Update ``k``
    (0-based) uses ``α_k = α / (1 + alpha_decay·k)``: large steps first, small ones once the
    noise of sampled estimates dominates (``alpha_decay = 0``: a constant ``α``).
    ``natural``: the direction is ``F_ρ⁻¹ ∇L`` with ``F_ρ`` the Fisher information of the
    manifold's policies pulled back to ``ρ`` (:class:`PMGAInfo`; the oracle must give ``F``,
    regularised by ``fisher_reg`` as in RA), and the rules measure it in that metric: ``kl`` takes
    ``√(ε / ∇LᵀF_ρ⁻¹∇L) F_ρ⁻¹∇L``, the step whose mean KL divergence over the manifold's
    policies is ``ε/2`` (docs/methods.md §9).

    ``tuning="revert_halve"`` (the reference's in-learning tuning, exact PMGA): after a step, if
    ``L`` at the new ``ρ`` is lower than at the previous one, the step is rejected (``ρ`` reverts),
    ``α`` is halved and the step is retried from the previous ``ρ`` with its stored gradient.
    (The reference sets a step of length ``√lrate`` and halves ``lrate``; here ``α`` is the step
    length itself and is halved.) ``tuning="none"``: every step is taken with a fixed ``α``.
    Under Monte-Carlo integration the two values of ``L`` are estimated at different random
    nodes, so ``"revert_halve"`` then compares noisy estimates.

    ``node_weights="equal"``: every node of the quadrature counts the same (weights
    ``vol(T)/N``) instead of its cubature weight. On the triangular grid a vertex's cubature
    weight is a sixth of an interior node's, so a node indicator such as the weighted sum —
    whose maximiser is node by node, not an integral — would otherwise step the vertices and
    edges, where the front's ends are, 6× and 2× slower (docs/methods.md §9).

    ``average`` ``β ∈ [0, 1)``: the front is written from the bias-corrected exponential
    average of the accepted iterates of ``ρ`` (:class:`mopg.steps.IterateAverage`, as RA's and
    PFA's chains), which averages out the jitter of noisy steps; ``extra["rho"]`` is that
    average and ``extra["rho_last"]`` (written only when ``β > 0``) the last iterate; ``history``
    keeps the iterates. ``β = 0``: the last iterate. Not with ``target_loss``, which monitors the
    iterates.

    Stopping (docs/methods.md §9): after ``iterations`` accepted updates (a cap), or earlier
    when ``‖∇L‖ < tol``, when ``α < min_alpha`` (which also bounds the number of consecutive
    rejections), when an accepted update improves ``L`` by less than ``rel_tol·|L|``
    (relative-improvement test), or when ``monitor(ρ)`` — the loss of the current manifold
    against a reference front, a measurement that spends no learning samples — falls below
    ``target_loss > 0`` (the paper's Table III protocol). ``monitor`` is called at ``ρ0`` and
    after every accepted update; with ``tuning="none"`` it is called on the candidate ``ρ``
    before its estimates are drawn, so ``samples_to_target`` counts only the samples needed to
    produce the manifold that reaches the target. ``extra`` then has ``reached_target``,
    ``iterations_to_target`` and ``samples_to_target`` (``None`` when not reached) and
    ``history[j]["loss"]`` the monitored loss.

    Counters (docs/methods.md §8): ``iterations`` = accepted ``ρ`` updates; ``samples`` = environment steps
    spent by the oracle during learning (every evaluation, rejected trials included; the final
    front's evaluation is not learning and is not counted); ``extra["evaluations"]`` = oracle
    calls during learning. ``history[j]`` (one per accepted update, then the final point) has
    ``L`` and ``grad_norm`` at the point the update started from (``rho``), the step size ``alpha``
    used, and the cumulative ``samples``.

    Output: ``theta``/``J`` the front discretised at ``front_t`` (default :func:`front_nodes`),
    evaluated with the oracle; ``extra`` = ``rho`` (final, a list), ``manifold`` and
    ``indicator`` (JSON-able descriptions, see :func:`manifold_from_description`), ``t``
    (the nodes of the returned front), ``evaluations``, ``rejected`` (count of rejected trials).
    ``wall_seconds`` covers the whole call, the front's evaluation included.
    """
    if rng is None:
        rng = np.random.default_rng()
    if iterations < 0:
        raise ValueError(f"iterations must be >= 0, got {iterations}")
    if not alpha > 0:
        raise ValueError(f"alpha must be > 0, got {alpha}")
    rule = step_rule(step) if isinstance(step, str) else step
    if tuning not in ("revert_halve", "none"):
        raise ValueError(f"unknown tuning {tuning!r}; expected 'revert_halve' or 'none'")
    IterateAverage.check(average)
    target = monitor is not None and target_loss > 0
    if average > 0 and target:
        raise ValueError("average > 0 writes the average of the iterates, and target_loss stops "
                         "on the loss of the iterates: use one of them")  # fmt: skip
    if node_weights not in ("quadrature", "equal"):
        raise ValueError(f"unknown node_weights {node_weights!r}; expected 'quadrature' or 'equal'")
    b = manifold.b
    nodes = integration_nodes(b, integration, n_points, quadrature, rng)
    if node_weights == "equal":
        nodes = _equal_weights(nodes)

    # independent streams: learning draws (oracle, random t) and the final front's evaluation
    learn_rng, front_rng = rng, np.random.default_rng(rng.integers(2**63 - 1))
    samples = evaluations = rejected = 0

    def evaluate(r: np.ndarray) -> tuple[float, np.ndarray, Metric | None]:
        """``L``, ``∇L`` at ``r`` and, for natural steps, the Fisher metric of ``F_ρ`` there."""
        nonlocal samples, evaluations
        t, w = nodes()
        L, g, info = objective_and_gradient(manifold, r, t, w, oracle, indicator, rng=learn_rng)
        samples += info.samples
        evaluations += 1
        if not (np.isfinite(L) and np.all(np.isfinite(g))):
            raise FloatingPointError(f"PMGA: non-finite L or gradient at rho = {r.tolist()}")
        if not natural:
            return L, g, None
        F = None if info.F_rho is None else info.F_rho[None]
        return L, g, fisher_metric(F, fisher_reg)

    def update(
        g: np.ndarray, metric: Metric | None, state: Any, a: float
    ) -> tuple[np.ndarray, Any]:
        """The step rule on ``∇L``, or on ``F_ρ⁻¹∇L`` with its norm in the Fisher metric."""
        if metric is None:
            return rule.update(g, state, a)
        h = metric.whiten(g[None])  # L⁻¹ ∇L
        return rule.update(metric.ascent(h)[0], state, a, norm2=np.array([float(np.sum(h * h))]))

    t0 = time.perf_counter()
    rho = np.asarray(rho0, dtype=float).copy()
    reached: dict[str, Any] = {"reached_target": False, "iterations_to_target": None,
                               "samples_to_target": None}  # fmt: skip
    loss = monitor(rho) if monitor is not None else None

    def hit(value: float | None) -> bool:
        if not target or value is None or not value < target_loss:
            return False
        reached.update(reached_target=True, iterations_to_target=done, samples_to_target=samples)
        return True

    done = 0
    history: list[dict[str, Any]] = []
    L: float | None = None
    g: np.ndarray | None = None
    m: Metric | None = None
    if not hit(loss):
        L, g, m = evaluate(rho)
    state = rule.init(rho)
    avg = IterateAverage.start(average, rho[None])  # one row: ρ
    row = np.zeros(1, dtype=int)
    while g is not None and done < iterations:
        g_norm = float(np.linalg.norm(g))
        if g_norm < tol or alpha < min_alpha or g_norm == 0.0:
            break
        alpha_k = alpha / (1.0 + alpha_decay * done)
        delta, new_state = update(g, m, state, alpha_k)
        rho_new = rho + delta
        entry = {"L": L, "grad_norm": g_norm, "alpha": alpha_k, "samples": samples,
                 "rho": rho.tolist(), "loss": loss}  # fmt: skip
        if tuning == "none" and monitor is not None:
            loss_new = monitor(rho_new)
            if target and loss_new < target_loss:  # reached: its estimates are not needed
                history.append(entry)
                rho, state, loss, L, g = rho_new, new_state, loss_new, None, None
                avg.update(row, rho[None])
                done += 1
                hit(loss)
                break
        L_new, g_new, m_new = evaluate(rho_new)
        if tuning == "revert_halve" and L_new < L:
            rejected += 1
            alpha *= 0.5  # reject: keep ρ and its gradient, retry with half the step
            continue
        history.append(entry)
        improvement = L_new - L
        rho, L, g, m, state = rho_new, L_new, g_new, m_new, new_state
        avg.update(row, rho[None])
        done += 1
        if monitor is not None:
            loss = loss_new if tuning == "none" else monitor(rho)
            if hit(loss):
                break
        if rel_tol > 0 and improvement < rel_tol * abs(L):
            break
    history.append(
        {"L": L, "grad_norm": None if g is None else float(np.linalg.norm(g)), "alpha": alpha,
         "samples": samples, "rho": rho.tolist(), "loss": loss}
    )  # fmt: skip

    rho_last = rho
    rho = avg.result(rho[None].copy())[0]
    t_front = front_nodes(b) if front_t is None else np.asarray(front_t, dtype=float)
    theta, J = front_at(manifold, rho, t_front, oracle, rng=front_rng)
    wall = time.perf_counter() - t0
    return Result(
        algorithm="pmga",
        theta=theta,
        J=np.asarray(J, dtype=float),
        iterations=done,
        samples=samples,
        wall_seconds=wall,
        history=tuple(history),
        extra={
            "rho": rho.tolist(),
            **({"rho_last": rho_last.tolist()} if average > 0 else {}),
            "manifold": describe_manifold(manifold),
            "indicator": describe_indicator(indicator),
            "t": t_front.tolist(),
            "evaluations": evaluations,
            "rejected": rejected,
            **(reached if target else dict.fromkeys(reached)),
        },
    )
