"""A small exact oracle for the tests of the gradient algorithms: concave quadratics.

``J_i(θ) = −(θ − c_i)ᵀ A_i (θ − c_i)`` with centres ``c_i`` and positive definite curvatures
``A_i`` (identity by default), so ``∇J_i = −2 A_i (θ − c_i)`` and ``∇²J_i = −2 A_i``. The
maximiser of the ``λ``-weighted objective ``Σ_i λ_i J_i`` is known in closed form,

    ``θ*(λ) = (Σ_i λ_i A_i)⁻¹ Σ_i λ_i A_i c_i``,

and the Pareto set is ``{θ*(λ) : λ in the simplex}`` (the objectives are strictly concave); with
``A_i = a_i I`` it is the convex hull of the centres. Built from :class:`mopg.oracles.Estimate`
only, so the tests that use it do not depend on any domain.

Optionally the oracle returns a constant Fisher information ``F`` (natural gradients) and
deterministic per-episode gradient terms ``DJ_episodes`` — two episodes ``DJ ± noise`` (the same
vector ``noise`` for every objective), whose mean is the exact ``DJ`` — with ``samples`` environment
steps per θ, to exercise the statistical stopping tests without randomness.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from mopg.oracles import Estimate


@dataclass
class Quadratics:
    centres: np.ndarray  # (q, d)
    curvatures: np.ndarray | None = None  # (q, d, d), identity when None
    fisher: np.ndarray | None = None  # (d, d), returned as Estimate.F when given
    noise: np.ndarray | None = None  # (d,): DJ_episodes = DJ ± noise (two episodes)
    samples_per_theta: int = 0
    #: the batch size of every call, in order (to count evaluations)
    calls: list[int] = field(default_factory=list)

    def __post_init__(self) -> None:
        self.centres = np.atleast_2d(np.asarray(self.centres, dtype=float))
        q, d = self.centres.shape
        if self.curvatures is None:
            self.curvatures = np.tile(np.eye(d), (q, 1, 1))
        self.curvatures = np.asarray(self.curvatures, dtype=float)

    @classmethod
    def scaled(cls, centres: np.ndarray, scales: list[float], **kw: object) -> Quadratics:
        """``A_i = scales[i] · I``."""
        c = np.atleast_2d(np.asarray(centres, dtype=float))
        A = np.asarray(scales, dtype=float)[:, None, None] * np.eye(c.shape[1])
        return cls(c, A, **kw)  # type: ignore[arg-type]

    @property
    def n_obj(self) -> int:
        return self.centres.shape[0]

    @property
    def dim(self) -> int:
        return self.centres.shape[1]

    def __call__(
        self, theta: np.ndarray, *, order: int = 1, rng: np.random.Generator | None = None
    ) -> Estimate:
        del rng
        theta = np.atleast_2d(np.asarray(theta, dtype=float))
        self.calls.append(len(theta))
        A = self.curvatures
        diff = theta[:, None, :] - self.centres[None]  # (P, q, d)
        Adiff = np.einsum("qij,pqj->pqi", A, diff)
        J = -np.einsum("pqi,pqi->pq", diff, Adiff)
        DJ = HJ = F = episodes = None
        if order >= 1:
            DJ = -2.0 * Adiff
            if self.fisher is not None:
                F = np.tile(np.asarray(self.fisher, dtype=float), (len(theta), 1, 1))
            if self.noise is not None:
                sign = np.array([1.0, -1.0])[None, :, None, None]
                episodes = DJ[:, None] + sign * np.asarray(self.noise, dtype=float)
        if order >= 2:
            HJ = np.tile(-2.0 * A, (len(theta), 1, 1, 1))
        return Estimate(
            J=J, DJ=DJ, HJ=HJ, samples=self.samples_per_theta * len(theta), F=F,
            DJ_episodes=episodes,
        )  # fmt: skip

    def optimum(self, lam: np.ndarray) -> np.ndarray:
        """``θ*(λ)[p, d]``, the maximiser of ``Σ_i λ_i J_i`` for each row of ``lam[p, q]``."""
        lam = np.atleast_2d(np.asarray(lam, dtype=float))
        M = np.einsum("pq,qij->pij", lam, self.curvatures)
        b = np.einsum("pq,qij,qj->pi", lam, self.curvatures, self.centres)
        return np.linalg.solve(M, b[..., None])[..., 0]

    def pareto_curve(self, n: int = 2001) -> np.ndarray:
        """``θ*(λ)`` on ``n`` evenly spaced weights ``(1 − t, t)`` (two objectives)."""
        t = np.linspace(0.0, 1.0, n)
        return self.optimum(np.stack([1.0 - t, t], axis=1))


def project_to_simplex(x: np.ndarray) -> np.ndarray:
    """Euclidean projection of each row of ``x[p, q]`` onto the probability simplex (the sort
    algorithm of Held, Wolfe & Crowder; Duchi et al. 2008)."""
    x = np.atleast_2d(np.asarray(x, dtype=float))
    u = -np.sort(-x, axis=1)
    css = np.cumsum(u, axis=1) - 1.0
    k = np.arange(1, x.shape[1] + 1)
    rho = (u - css / k > 0).sum(axis=1)
    tau = css[np.arange(len(x)), rho - 1] / rho
    return np.maximum(x - tau[:, None], 0.0)


def distance_to_segment(theta: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Distance of each row of ``theta[n, d]`` to the segment ``[a, b]``."""
    ab = b - a
    t = np.clip((theta - a) @ ab / (ab @ ab), 0.0, 1.0)
    return np.linalg.norm(theta - (a + t[:, None] * ab), axis=1)


def distance_to_pareto_curve(oracle: Quadratics, theta: np.ndarray) -> np.ndarray:
    """Distance of each row of ``theta[n, d]`` to the Pareto curve ``θ*((1 − t, t))`` of a
    two-objective :class:`Quadratics`: the nearest of 2001 weights, refined by a bounded scalar
    minimisation between its neighbours."""
    from scipy.optimize import minimize_scalar

    grid = np.linspace(0.0, 1.0, 2001)
    curve = oracle.pareto_curve(len(grid))
    out = np.empty(len(theta))
    for n, th in enumerate(np.atleast_2d(theta)):
        i = int(np.argmin(np.linalg.norm(curve - th, axis=1)))
        lo, hi = grid[max(i - 1, 0)], grid[min(i + 1, len(grid) - 1)]

        def dist(t: float, th: np.ndarray = th) -> float:
            return float(np.linalg.norm(oracle.optimum([[1.0 - t, t]])[0] - th))

        best = minimize_scalar(dist, bounds=(lo, hi), method="bounded", options={"xatol": 1e-12})
        out[n] = min(best.fun, dist(lo), dist(hi))
    return out
