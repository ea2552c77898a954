"""Linear-Gaussian policies ``π(a|s, θ) = N(M φ(s), diag(v))`` (docs/methods.md §3).

``θ = [θ_mean, θ_var]``. The mean is linear in ``θ_mean``: ``μ = Φ(s) θ_mean`` with a Jacobian
``Φ(s)`` of shape ``(m, d_mean)``:

* ``mean="full"``: ``M`` is ``m × f`` and ``θ_mean = vec(M)`` column-major, so
  ``Φ[a, a + m·j] = φ_j(s)``;
* ``mean="diagonal"``: ``m = f``, ``M = diag(θ_mean)``, ``Φ[a, a] = φ_a(s)``.

Variance variants (one entry per action dimension for the learned ones):

* ``"fixed"``: ``v = sigma²`` (no variance parameters);
* ``"sigma"``: ``θ_var = σ``, ``v = σ²``;
* ``"logistic"``: ``θ_var = w``, ``v = τ / (1 + e^{−w})`` (paper [4], used by RA/PFA on the reservoir).

With ``e = a − μ`` the per-dimension log-density is ``−e²/(2v) − ½ log(2π v)``; its derivatives

* ``∂/∂θ_mean = Φᵀ (e / v)``, ``∂²/∂θ_mean² = −Φᵀ diag(1/v) Φ``;
* ``∂/∂w = (e²/(2v²) − 1/(2v)) v'``,
  ``∂²/∂w² = (1/(2v²) − e²/v³) v'² + (e²/(2v²) − 1/(2v)) v''``,
  ``∂²/∂θ_mean∂w_a = −Φ_aᵀ e_a v'_a / v_a²``

are computed exactly for arrays of shape ``(P, N, ·)``: P policies × N samples.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np

MeanStructure = Literal["full", "diagonal"]
VarianceKind = Literal["fixed", "sigma", "logistic"]

_LOG_2PI = float(np.log(2.0 * np.pi))


@dataclass(frozen=True)
class LinearGaussianPolicy:
    """A batched linear-Gaussian policy family; see the module docstring for the maths.

    ``features`` maps states ``s[..., state_dim]`` to ``φ[..., n_features]`` (``None``: identity).
    """

    n_features: int
    n_actions: int
    mean: MeanStructure = "full"
    variance: VarianceKind = "fixed"
    sigma: float = 1.0
    tau: float = 1.0
    features: Callable[[np.ndarray], np.ndarray] | None = None

    def __post_init__(self) -> None:
        if self.mean not in ("full", "diagonal"):
            raise ValueError(f"unknown mean structure {self.mean!r}; expected 'full' or 'diagonal'")
        if self.variance not in ("fixed", "sigma", "logistic"):
            raise ValueError(
                f"unknown variance {self.variance!r}; expected 'fixed', 'sigma' or 'logistic'"
            )
        if self.mean == "diagonal" and self.n_features != self.n_actions:
            raise ValueError("a diagonal mean needs as many features as actions")
        if self.sigma <= 0 or self.tau <= 0:
            raise ValueError("sigma and tau must be > 0")

    # ----------------------------------------------------------------------------- sizes
    @property
    def d_mean(self) -> int:
        return self.n_actions * self.n_features if self.mean == "full" else self.n_actions

    @property
    def d_var(self) -> int:
        return 0 if self.variance == "fixed" else self.n_actions

    @property
    def d(self) -> int:
        return self.d_mean + self.d_var

    def check_theta(self, theta: np.ndarray) -> np.ndarray:
        theta = np.asarray(theta, dtype=float)
        if theta.ndim != 2 or theta.shape[1] != self.d:
            raise ValueError(f"policy parameters must have shape (P, {self.d}), got {theta.shape}")
        return theta

    # ----------------------------------------------------------------------------- pieces
    def phi(self, s: np.ndarray) -> np.ndarray:
        return s if self.features is None else self.features(s)

    def mean_jacobian(self, phi: np.ndarray) -> np.ndarray:
        """``Φ[..., m, d_mean]`` with ``μ = Φ θ_mean``."""
        m, f = self.n_actions, self.n_features
        if self.mean == "diagonal":
            out = np.zeros((*phi.shape[:-1], m, m))
            idx = np.arange(m)
            out[..., idx, idx] = phi
            return out
        # out[..., a, j, b] = φ_j δ_ab, flattened over (j, b) -> column-major index b + m·j
        out = np.einsum("...j,ab->...ajb", phi, np.eye(m))
        return out.reshape(*phi.shape[:-1], m, f * m)

    def action_mean(self, theta: np.ndarray, phi: np.ndarray) -> np.ndarray:
        """``μ[P, N, m]`` for ``theta[P, d]`` and ``phi[P, N, f]``."""
        tm = theta[:, : self.d_mean]
        if self.mean == "diagonal":
            return phi * tm[:, None, :]
        Mm = tm.reshape(-1, self.n_features, self.n_actions)  # Mm[p, j, a] = M[a, j]
        return np.matmul(phi, Mm)

    def action_mean_transposed(self, theta: np.ndarray, phi_t: np.ndarray) -> np.ndarray:
        """:meth:`action_mean` in the component-major layout: ``μᵀ[P, m, N]`` for
        ``phi_t[P, f, N]``, the same numbers bit for bit (the full mean multiplies in
        :meth:`action_mean`'s layout, so that it is the same matrix product)."""
        if self.mean == "diagonal":
            return phi_t * theta[:, : self.d_mean, None]
        phi = np.ascontiguousarray(phi_t.swapaxes(-1, -2))
        return self.action_mean(theta, phi).swapaxes(-1, -2)

    def score_transposed(
        self,
        phi_t: np.ndarray,
        e_t: np.ndarray,
        var_terms: tuple[np.ndarray, np.ndarray, np.ndarray],
        out: np.ndarray | None = None,
    ) -> np.ndarray:
        """The score of :meth:`score_and_hessian` in the component-major layout: ``gᵀ[P, d, N]``
        for features ``phi_t[P, f, N]`` and residuals ``e_t[P, m, N]``, the same numbers bit for
        bit (the same operations on the same operands; each is a contiguous loop over the ``N``
        episodes). ``out`` (``[P, d, N]``) receives it."""
        P, N = e_t.shape[0], e_t.shape[-1]
        v, dv = (np.asarray(x)[:, :, None] for x in var_terms[:2])
        g = np.empty((P, self.d, N)) if out is None else out
        dm = self.d_mean
        if self.mean == "full":  # g[a + m·j] = φ_j e_a / v_a (column-major vec of e φᵀ / v)
            ev = e_t / v
            np.multiply(
                phi_t[:, :, None, :], ev[:, None, :, :],
                out=g[:, :dm].reshape(P, self.n_features, self.n_actions, N),
            )  # fmt: skip
        else:
            np.divide(np.multiply(phi_t, e_t, out=g[:, :dm]), v, out=g[:, :dm])
        if self.d_var:
            u = 0.5 * e_t * e_t / (v * v) - 0.5 / v
            np.multiply(u, dv, out=g[:, dm:])
        return g

    def variance_terms(self, theta: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(v, v', v'')`` per policy and action dimension, each ``(P, m)``."""
        P, m = theta.shape[0], self.n_actions
        if self.variance == "fixed":  # read-only broadcasts: no allocation on the hot path
            zero = np.broadcast_to(0.0, (P, m))
            return np.broadcast_to(self.sigma**2, (P, m)), zero, zero
        w = theta[:, self.d_mean :]
        if self.variance == "sigma":
            return w * w, 2.0 * w, np.full((P, m), 2.0)
        sg = 0.5 * (1.0 + np.tanh(0.5 * w))  # logistic sigmoid, overflow-free
        v = self.tau * sg
        dv = v * (1.0 - sg)
        return v, dv, dv * (1.0 - 2.0 * sg)

    # ----------------------------------------------------------------------------- API
    def sample(
        self,
        theta: np.ndarray,
        s: np.ndarray,
        rng: np.random.Generator,
        *,
        phi: np.ndarray | None = None,
        residual: bool = False,
        var_terms: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None,
    ) -> np.ndarray | tuple[np.ndarray, np.ndarray]:
        """Actions ``a[P, N, m]`` for ``theta[P, d]`` and states ``s[P, N, ·]``
        (``phi``: the features ``φ(s)``, ``var_terms``: :meth:`variance_terms` of ``theta``, when
        already computed). With ``residual`` also returns ``e = a − μ`` as drawn, which
        :meth:`score_and_hessian` can reuse."""
        mu = self.action_mean(theta, self.phi(s) if phi is None else phi)
        v = (self.variance_terms(theta) if var_terms is None else var_terms)[0]
        e = np.sqrt(v)[:, None, :] * rng.standard_normal(mu.shape)
        return (mu + e, e) if residual else mu + e

    def log_prob(self, theta: np.ndarray, s: np.ndarray, a: np.ndarray) -> np.ndarray:
        """``log π(a|s, θ)``, shape ``(P, N)``."""
        e = a - self.action_mean(theta, self.phi(s))
        v = self.variance_terms(theta)[0][:, None, :]
        return -0.5 * (e * e / v + np.log(v) + _LOG_2PI).sum(-1)

    def score(self, theta: np.ndarray, s: np.ndarray, a: np.ndarray) -> np.ndarray:
        """``∇_θ log π(a|s, θ)``, shape ``(P, N, d)``."""
        return self.score_and_hessian(theta, s, a, hessian=False)[0]

    def score_hessian(self, theta: np.ndarray, s: np.ndarray, a: np.ndarray) -> np.ndarray:
        """``∇²_θ log π(a|s, θ)``, shape ``(P, N, d, d)``."""
        return self.score_and_hessian(theta, s, a, hessian=True)[1]

    def score_and_hessian(
        self,
        theta: np.ndarray,
        s: np.ndarray,
        a: np.ndarray,
        *,
        hessian: bool = True,
        phi: np.ndarray | None = None,
        residual: np.ndarray | None = None,
        var_terms: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None,
    ) -> tuple[np.ndarray, np.ndarray | None]:
        """Score ``(P, N, d)`` and, if asked, the score Hessian ``(P, N, d, d)`` in one pass
        (``phi``: the features ``φ(s)``, ``residual``: ``a − μ``, ``var_terms``:
        :meth:`variance_terms` of ``theta``, when already computed)."""
        if phi is None:
            phi = self.phi(s)
        e = a - self.action_mean(theta, phi) if residual is None else residual
        vt = self.variance_terms(theta) if var_terms is None else var_terms
        v, dv, d2v = (x[:, None, :] for x in vt)
        dm = self.d_mean
        full = self.mean == "full"
        if full:  # Φᵀx = vec(x φᵀ) (column-major, index a + m·j): an outer product, Φ never built
            g_mean = (phi[..., :, None] * (e / v)[..., None, :]).reshape(*e.shape[:-1], dm)
        else:
            g_mean = phi * e / v
        if self.d_var:
            u = 0.5 * e * e / (v * v) - 0.5 / v
            g = np.concatenate([g_mean, u * dv], axis=-1)
        else:
            g = g_mean
        if not hessian:
            return g, None
        Hs = np.zeros((*g.shape, self.d))
        m = self.n_actions
        if full:  # −(φφᵀ) ⊗ diag(1/v) in column-major order
            block = -np.einsum("pnj,pnl,pna,ab->pnjalb", phi, phi, 1.0 / v, np.eye(m))
            Hs[..., :dm, :dm] = block.reshape(*e.shape[:-1], dm, dm)
        else:
            idx = np.arange(m)
            Hs[..., idx, idx] = -(phi * phi) / v
        if self.d_var:
            Phi = self.mean_jacobian(phi)  # (P, N, m, dm)
            cross = -Phi * (e * dv / (v * v))[..., None]  # (P, N, m, dm): row a is ∂²/∂θ_mean∂w_a
            Hs[..., :dm, dm:] = cross.swapaxes(-1, -2)
            Hs[..., dm:, :dm] = cross
            ww = (0.5 / (v * v) - e * e / (v**3)) * dv * dv + u * d2v
            idx = np.arange(dm, self.d)
            Hs[..., idx, idx] = ww
        return g, Hs


@dataclass(frozen=True)
class MeanActionPolicy:
    """``policy`` acting with its mean action ``μ = Φ(s) θ_mean`` (no noise, no random draws);
    for rollouts without scores (``rollout(..., scores=False)``): deterministic evaluation and
    the deterministic controllers of parameter-space exploration (:mod:`mopg.pgpe`)."""

    policy: LinearGaussianPolicy

    def __getattr__(self, name: str) -> Any:
        if name == "policy":  # not yet set (unpickling)
            raise AttributeError(name)
        return getattr(self.policy, name)

    def sample(
        self, theta: np.ndarray, s: np.ndarray, rng: np.random.Generator, **options: Any
    ) -> np.ndarray | tuple[np.ndarray, np.ndarray]:
        """The mean actions; ``options`` as :meth:`LinearGaussianPolicy.sample` (``phi``,
        ``residual``: the residual is zero; ``var_terms`` unused)."""
        del rng
        phi = options.get("phi")
        mu = self.policy.action_mean(theta, self.policy.phi(s) if phi is None else phi)
        return (mu, np.zeros_like(mu)) if options.get("residual", False) else mu
