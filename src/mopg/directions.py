"""The min-norm Pareto ascent direction (docs/methods.md §5, paper III; Désidéri's MGDA).

For gradients ``g_1..g_q`` (rows of ``DJ[P, q, d]``) the direction is ``Σ λ*_i g_i`` with

    ``λ* = argmin_{λ ∈ simplex} ‖Σ_i λ_i g_i‖² = argmin λᵀ G λ``,  ``G = DJ DJᵀ`` (the Gram matrix).

It is the smallest element of the convex hull of the gradients; it vanishes exactly at (locally)
Pareto-stationary points and otherwise improves every objective. Solvers, all batched over ``P``:

* ``q = 2``: the closed form ``λ1 = clip((g2 − g1)ᵀg2 / ‖g1 − g2‖², 0, 1)``;
* ``q = 3``: exact support enumeration over the 7 faces of the simplex (interior, 3 edges,
  3 vertices) — each face's equality-constrained optimum from its KKT system, the best feasible
  one kept. This is the constrained problem solved exactly (the reference toolbox's closed-form
  3-objective norm ignored ``λ ≥ 0``, docs/methods.md §14);
* ``q ≥ 4``: the QP solved by a maintained solver (``qpsolvers`` with DAQP), one θ at a time.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np


def unit_gradients(DJ: np.ndarray) -> np.ndarray:
    """Each gradient (last axis) scaled to unit length; zero gradients stay zero."""
    n = np.linalg.norm(DJ, axis=-1, keepdims=True)
    return np.divide(DJ, n, out=np.zeros_like(DJ), where=n > 0)


def _two(G: np.ndarray) -> np.ndarray:
    """Closed form for q = 2 from the Gram matrix ``G[P, 2, 2]``."""
    diff = G[:, 0, 0] - 2.0 * G[:, 0, 1] + G[:, 1, 1]  # ‖g1 − g2‖²
    num = G[:, 1, 1] - G[:, 0, 1]  # (g2 − g1)ᵀ g2
    lam1 = np.clip(np.divide(num, diff, out=np.full_like(num, 0.5), where=diff > 0), 0.0, 1.0)
    return np.stack([lam1, 1.0 - lam1], axis=-1)


def _faces(q: int) -> list[tuple[int, ...]]:
    return [s for r in range(1, q + 1) for s in itertools.combinations(range(q), r)]


def _enumerate(G: np.ndarray) -> np.ndarray:
    """Exact support enumeration: the best feasible equality-constrained optimum over all faces."""
    P, q = G.shape[0], G.shape[1]
    scale = np.maximum(np.abs(np.diagonal(G, axis1=1, axis2=2)).max(axis=1), 1e-300)
    Gs = G / scale[:, None, None]
    best_val = np.full(P, np.inf)
    best = np.full((P, q), 1.0 / q)
    for face in _faces(q):
        m = len(face)
        idx = np.array(face)
        if m == 1:
            lam_f = np.ones((P, 1))
        else:
            # KKT: [[2 G_ff, 1], [1ᵀ, 0]] [λ_f; −μ] = [0; 1] (least-squares for singular faces)
            kkt = np.zeros((P, m + 1, m + 1))
            kkt[:, :m, :m] = 2.0 * Gs[:, idx][:, :, idx]
            kkt[:, :m, m] = 1.0
            kkt[:, m, :m] = 1.0
            rhs = np.zeros((P, m + 1, 1))
            rhs[:, m, 0] = 1.0
            sol = (np.linalg.pinv(kkt) @ rhs)[:, :m, 0]
            lam_f = sol
        lam = np.zeros((P, q))
        lam[:, idx] = lam_f
        ok = (lam_f >= -1e-12).all(axis=1) & (np.abs(lam_f.sum(axis=1) - 1.0) < 1e-9)
        lam = np.clip(lam, 0.0, None)
        lam /= lam.sum(axis=1, keepdims=True)
        val = np.einsum("pi,pij,pj->p", lam, Gs, lam)
        better = ok & (val < best_val - 1e-15)
        best_val = np.where(better, val, best_val)
        best[better] = lam[better]
    return best


def _qp(G: np.ndarray) -> np.ndarray:
    """``q ≥ 4``: ``min λᵀGλ`` on the simplex with DAQP through qpsolvers, row by row."""
    try:
        from qpsolvers import solve_qp
    except ModuleNotFoundError as exc:  # pragma: no cover - a declared dependency
        raise ModuleNotFoundError("the q >= 4 Pareto direction needs qpsolvers[daqp]") from exc
    P, q = G.shape[0], G.shape[1]
    out = np.empty((P, q))
    for p in range(P):
        scale = max(float(np.abs(np.diag(G[p])).max()), 1e-300)
        H = G[p] / scale + 1e-12 * np.eye(q)
        lam = solve_qp(
            2.0 * H, np.zeros(q), A=np.ones((1, q)), b=np.ones(1), lb=np.zeros(q), solver="daqp"
        )
        if lam is None:  # pragma: no cover - DAQP failing on a feasible convex QP
            lam = _enumerate(G[p : p + 1])[0]
        lam = np.clip(lam, 0.0, None)
        out[p] = lam / lam.sum()
    return out


def min_norm_weights(
    DJ: np.ndarray, *, normalize: bool = False, solver: str = "auto"
) -> np.ndarray:
    """``λ*[P, q]`` of the min-norm element of the convex hull of the gradients ``DJ[P, q, d]``.

    ``normalize`` scales each gradient to unit length first (the sampled RA/PFA of docs/methods.md §5).
    ``solver``: ``"auto"`` (closed form q=2, enumeration q=3, QP beyond), ``"enumerate"`` or ``"qp"``.
    """
    DJ = np.asarray(DJ, dtype=float)
    if DJ.ndim != 3:
        raise ValueError(f"gradients must have shape (P, q, d), got {DJ.shape}")
    if normalize:
        DJ = unit_gradients(DJ)
    q = DJ.shape[1]
    G = np.einsum("pid,pjd->pij", DJ, DJ)
    if solver == "auto":
        solver = "closed" if q == 2 else ("enumerate" if q == 3 else "qp")
    if q == 1:
        return np.ones((DJ.shape[0], 1))
    if solver == "closed":
        if q != 2:
            raise ValueError("the closed-form solver is for q = 2 only")
        return _two(G)
    if solver == "enumerate":
        return _enumerate(G)
    if solver == "qp":
        return _qp(G)
    raise ValueError(f"unknown solver {solver!r}; expected 'auto', 'closed', 'enumerate' or 'qp'")


def pareto_direction(
    DJ: np.ndarray, *, normalize: bool = False, solver: str = "auto"
) -> tuple[np.ndarray, np.ndarray]:
    """The min-norm Pareto ascent direction ``d[P, d]`` and its weights ``λ*[P, q]``.

    ``d = Σ_i λ*_i g_i`` (with the normalised gradients when ``normalize``); ``‖d‖`` below a
    tolerance marks a (locally) Pareto-optimal θ.
    """
    DJ = np.asarray(DJ, dtype=float)
    lam = min_norm_weights(DJ, normalize=normalize, solver=solver)
    g = unit_gradients(DJ) if normalize else DJ
    return np.einsum("pi,pid->pd", lam, g), lam


@dataclass(frozen=True)
class Metric:
    """The geometry of a step (docs/methods.md §5): Euclidean (``chol is None``, vanilla
    gradients) or the Fisher metric ``F = L Lᵀ`` (natural gradients).

    :meth:`whiten` maps gradients to coordinates ``h = L⁻¹ g`` in which the metric is Euclidean:
    ``h_iᵀ h_j = g_iᵀ F⁻¹ g_j``, so the min-norm Pareto direction, norms and unit gradients are
    computed there; :meth:`ascent` maps a whitened direction back to the parameter step
    direction ``L⁻ᵀ h`` (``F⁻¹ g`` for ``h = L⁻¹ g``).
    """

    chol: np.ndarray | None = None

    def whiten(self, DJ: np.ndarray) -> np.ndarray:
        """``h[P, ..., d] = L⁻¹ g`` for gradients ``DJ[P, ..., d]`` (identity when Euclidean)."""
        if self.chol is None:
            return DJ
        shape = DJ.shape
        flat = DJ.reshape(shape[0], -1, shape[-1]).transpose(0, 2, 1)  # (P, d, m)
        h = np.linalg.solve(self.chol, flat)  # L is lower triangular; solve is exact here
        return h.transpose(0, 2, 1).reshape(shape)

    def take(self, index: np.ndarray) -> Metric:
        """The metric of the rows ``index`` of the batch."""
        return Metric(None if self.chol is None else self.chol[index])

    def ascent(self, h: np.ndarray) -> np.ndarray:
        """The parameter direction ``L⁻ᵀ h[P, d]`` of a whitened direction."""
        if self.chol is None:
            return h
        return np.linalg.solve(self.chol.transpose(0, 2, 1), h[..., None])[..., 0]


def fisher_metric(F: np.ndarray | None, reg: float) -> Metric:
    """The Fisher metric of ``F[P, d, d]`` regularised as ``F + reg · (tr F / d) · I`` (a
    Tikhonov term relative to the mean eigenvalue, so it is scale-free); ``None`` is an error."""
    if F is None:
        raise ValueError(
            "natural gradients need the Fisher information, which this oracle does not give"
        )
    d = F.shape[-1]
    scale = np.trace(F, axis1=-2, axis2=-1)[:, None, None] / d
    Fr = 0.5 * (F + F.transpose(0, 2, 1)) + reg * scale * np.eye(d)
    try:
        return Metric(np.linalg.cholesky(Fr))
    except np.linalg.LinAlgError:
        raise ValueError(
            "the Fisher information is singular; raise fisher_reg (e.g. 1e-6 or more)"
        ) from None


def gradient_frame(
    DJ: np.ndarray, F: np.ndarray | None, *, natural: bool, reg: float, unit: bool
) -> tuple[Metric, np.ndarray, np.ndarray]:
    """The gradients ``DJ[P, q, d]`` in the metric of the step: ``(metric, H, norms)`` with
    ``H = L⁻¹ g`` (natural; ``g`` itself when vanilla), scaled to unit length when ``unit``
    (``norms[P, q, 1]`` the divisors, ones otherwise). RA and PFA take the min-norm Pareto
    direction, its norm and their steps on ``H`` (docs/methods.md §5)."""
    metric = fisher_metric(F, reg) if natural else Metric()
    H = metric.whiten(DJ)
    if not unit:
        return metric, H, np.ones((*H.shape[:-1], 1))
    norms = np.linalg.norm(H, axis=-1, keepdims=True)
    return metric, unit_gradients(H), np.where(norms > 0, norms, 1.0)


def direction_se(
    episodes: np.ndarray, metric: Metric, lam: np.ndarray, norms: np.ndarray
) -> np.ndarray:
    """Standard error ``se[P]`` of the direction ``Σ_i λ_i h_i`` from the per-episode gradient
    terms ``episodes[P, N, q, d]`` (``λ`` held fixed, each ``h_i`` linear in the episodes):
    ``se² = Σ_k Var_n(d_nk) / N``, the expected squared norm of the estimate's noise."""
    N = episodes.shape[1]
    xh = metric.whiten(episodes) / norms[:, None]
    d_n = np.einsum("pi,pnid->pnd", lam, xh)
    return np.sqrt(d_n.var(axis=1, ddof=1).sum(-1) / N)


def stop_threshold(
    tol: float,
    z: float,
    episodes: np.ndarray | None,
    metric: Metric,
    lam: np.ndarray,
    norms: np.ndarray,
) -> np.ndarray:
    """``tol + z·se[P]``: below it the direction ``Σ_i λ_i h_i`` counts as zero (the statistical
    stopping test of RA and of PFA's correction, docs/methods.md §6–§7); ``tol`` alone when
    ``z = 0`` or without per-episode terms (an exact oracle)."""
    threshold = np.full(len(lam), float(tol))
    if z > 0 and episodes is not None:
        threshold += z * direction_se(episodes, metric, lam, norms)
    return threshold


def gradient_se(episodes: np.ndarray, metric: Metric) -> np.ndarray:
    """Standard errors ``se[P, q]`` of each objective's gradient, in the metric (as
    :func:`direction_se` with ``λ = e_i``)."""
    N = episodes.shape[1]
    return np.sqrt(metric.whiten(episodes).var(axis=1, ddof=1).sum(-1) / N)
