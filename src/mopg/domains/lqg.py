"""Multi-objective linear-quadratic Gaussian regulator (docs/methods.md §1, paper VI-A-1).

Dynamics ``s' = s + a`` (``A = B = I``, no transition noise), ``s0 = 10·1``, ``γ = 0.9`` and
``r_i = −(sᵀQ_i s + aᵀR_i a)``; the policy is ``a ~ N(K s, Σ)``.

Two kinds of policy parameters ``theta`` are understood, both batched as ``(P, d)``:

* ``"diagonal"``: ``K = diag(theta)``, ``d = q``;
* ``"full"``: ``theta = vec(K)`` column-major, ``d = q²``.

The exact oracle (infinite horizon) solves the discrete Lyapunov equations
``P_i = Q_i + KᵀR_iK + γ A_KᵀP_iA_K`` with ``A_K = I + K`` for all objectives and all θ at once
(as one batched linear system of size ``q²``), and differentiates them by the adjoint method:
with ``X = W + γ A_K X A_Kᵀ`` and ``W = s0 s0ᵀ + γΣ/(1−γ)``,

    ``J_i = −tr(P_i W) − tr(Σ R_i)/(1−γ)``,   ``∂J_i/∂K = −2 (R_i K + γ P_i A_K) X``.

The Hessian for full ``K`` differentiates that expression once more (two more Lyapunov solves per
direction); for diagonal ``K`` the per-dimension closed forms of docs/methods.md §1 are used.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field, fields
from typing import Any, Literal

import numpy as np

from mopg.domains.base import DomainBase
from mopg.params import param
from mopg.policies import LinearGaussianPolicy
from mopg.simplex import simplex_grid

Structure = Literal["diagonal", "full"]


class UnstableGainError(ValueError):
    """Raised when ``√γ (I + K)`` has spectral radius ≥ 1: the infinite-horizon return diverges."""


#: Paper values (reward form) of the utopia and antiutopia points, docs/methods.md §1.
_PAPER_POINTS = {2: (-150.0, -310.0), 3: (-195.0, -360.0)}


@dataclass(frozen=True)
class LQG(DomainBase):
    """The ``q``-objective LQG of docs/methods.md §1 as a batched, stateless simulator plus closed forms.

    ``sigma`` is the exploration standard deviation of the policy used by the closed forms and the
    reference fronts (``Σ = sigma² I``); ``horizon`` is the episode length of the sampled setting.
    """

    q: int = param(2, "number of objectives (and of state and action dimensions)")
    xi: float = param(0.1, "cost weight ξ: Q_i = ξ I except (1 − ξ) on axis i; R_i the converse")
    gamma: float = param(0.9, "discount factor γ")
    s0_value: float = param(10.0, "every component of the initial state s0")
    sigma: float = param(1.0, "standard deviation σ of the Gaussian policy (Σ = σ² I)")
    horizon: int = param(50, "episode length of the sampled setting")
    name: str = field(default="", compare=False)

    def __post_init__(self) -> None:
        if int(self.q) != self.q or self.q < 2:
            raise ValueError(f"LQG needs q >= 2 objectives, got {self.q}")
        if not 0.0 < self.gamma < 1.0:
            raise ValueError(f"LQG discount gamma must lie in (0, 1), got {self.gamma}")
        if not 0.0 <= self.xi <= 1.0:
            raise ValueError(f"LQG xi must lie in [0, 1], got {self.xi}")
        if not 0 < self.sigma < 1e6:
            raise ValueError(f"LQG exploration sigma must lie in (0, 1e6), got {self.sigma}")
        if not abs(self.s0_value) < 1e6:
            raise ValueError(
                f"LQG initial state s0_value must lie in (-1e6, 1e6), got {self.s0_value}"
            )
        if self.horizon < 1:
            raise ValueError(f"LQG horizon must be >= 1, got {self.horizon}")
        if not self.name:
            object.__setattr__(self, "name", f"lqg{self.q}")

    # ----------------------------------------------------------------------------- metadata
    @property
    def n_obj(self) -> int:
        return self.q

    @property
    def state_dim(self) -> int:
        return self.q

    @property
    def action_dim(self) -> int:
        return self.q

    @property
    def discount(self) -> float:
        return self.gamma

    @property
    def averaged(self) -> bool:
        """Returns are discounted sums (not per-step averages)."""
        return False

    @property
    def Q(self) -> np.ndarray:
        """State cost matrices ``(q, q, q)``: ``Q_i = ξ I`` except ``Q_i[i, i] = 1 − ξ``."""
        Q = np.tile(self.xi * np.eye(self.q), (self.q, 1, 1))
        Q[np.arange(self.q), np.arange(self.q), np.arange(self.q)] = 1.0 - self.xi
        return Q

    @property
    def R(self) -> np.ndarray:
        """Action cost matrices ``(q, q, q)``: ``R_i = (1 − ξ) I`` except ``R_i[i, i] = ξ``."""
        R = np.tile((1.0 - self.xi) * np.eye(self.q), (self.q, 1, 1))
        R[np.arange(self.q), np.arange(self.q), np.arange(self.q)] = self.xi
        return R

    @property
    def s0(self) -> np.ndarray:
        return np.full(self.q, float(self.s0_value))

    @property
    def Sigma(self) -> np.ndarray:
        return self.sigma**2 * np.eye(self.q)

    @property
    def utopia(self) -> np.ndarray:
        """Utopia point (reward form). Paper values for q = 2, 3; otherwise the ideal point of the
        exact single-objective optima, rounded outwards to a multiple of 5."""
        if self._paper_defaults and self.q in _PAPER_POINTS:
            return np.full(self.q, _PAPER_POINTS[self.q][0])
        ext = self.extreme_points()
        return np.ceil(ext.max(axis=0) / 5.0) * 5.0

    @property
    def antiutopia(self) -> np.ndarray:
        """Antiutopia point (reward form). Paper values for q = 2, 3; otherwise the worst value of
        each objective over the single-objective optima, rounded outwards to a multiple of 10."""
        if self._paper_defaults and self.q in _PAPER_POINTS:
            return np.full(self.q, _PAPER_POINTS[self.q][1])
        ext = self.extreme_points()
        return np.floor(ext.min(axis=0) / 10.0) * 10.0

    @property
    def _paper_defaults(self) -> bool:
        return (self.xi, self.gamma, self.s0_value, self.sigma) == (0.1, 0.9, 10.0, 1.0)

    def noise_equivalent_starts(self) -> NoiseEquivalentStarts:
        """This LQG with random initial states ``s0 + N(0, γΣ/(1−γ))``: the return of a
        *deterministic* gain from them is, in expectation, the Gaussian policy's ``J(K)`` up to a
        constant (docs/methods.md §17)."""
        return NoiseEquivalentStarts(self)

    # ----------------------------------------------------------------------------- simulator
    def reset(self, n: int, rng: np.random.Generator) -> np.ndarray:
        """Initial states ``(n, q)``; ``s0`` is deterministic, ``rng`` is unused."""
        del rng
        return np.broadcast_to(self.s0, (n, self.q)).copy()

    def step(
        self, s: np.ndarray, a: np.ndarray, rng: np.random.Generator
    ) -> tuple[np.ndarray, np.ndarray]:
        """One transition for a batch: ``s[..., q], a[..., q] -> (s'[..., q], r[..., q])``.

        ``r_i = −(sᵀQ_i s + aᵀR_i a)``; since ``Q_i``, ``R_i`` are ``ξ``-weighted identities with one
        changed diagonal entry, ``sᵀQ_i s = ξ‖s‖² + (1 − 2ξ) s_i²`` (and likewise for ``R_i``).
        """
        del rng
        ss = s * s
        aa = a * a
        r = -(
            self.xi * ss.sum(-1, keepdims=True)
            + (1.0 - 2.0 * self.xi) * ss
            + (1.0 - self.xi) * aa.sum(-1, keepdims=True)
            + (2.0 * self.xi - 1.0) * aa
        )
        return s + a, r

    def step_transposed(self, s: np.ndarray, a: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`step` for component-major batches ``s[..., q, n], a[..., q, n]`` (the layout of
        the fast path of :func:`mopg.estimators.rollout`), the same numbers bit for bit: the same
        elementwise operations in the same order, and the two sums over the ``q`` components
        add them as :meth:`step`'s contiguous sums do (left to right for ``q < 8``; numpy adds
        eight or more items pairwise, so those are summed in :meth:`step`'s layout)."""
        ss = s * s
        aa = a * a
        if self.q < 8:
            sum_ss = ss.sum(-2, keepdims=True)
            sum_aa = aa.sum(-2, keepdims=True)
        else:
            sum_ss = np.ascontiguousarray(ss.swapaxes(-1, -2)).sum(-1)[..., None, :]
            sum_aa = np.ascontiguousarray(aa.swapaxes(-1, -2)).sum(-1)[..., None, :]
        # r = −(((ξ Σs² + (1 − 2ξ) s²) + (1 − ξ) Σa²) + (2ξ − 1) a²), as in step, in place
        r = np.multiply(1.0 - 2.0 * self.xi, ss, out=ss)
        np.add(np.multiply(self.xi, sum_ss, out=sum_ss), r, out=r)
        r += np.multiply(1.0 - self.xi, sum_aa, out=sum_aa)
        r += np.multiply(2.0 * self.xi - 1.0, aa, out=aa)
        return s + a, np.negative(r, out=r)

    def policy_step_transposed(
        self, policy: Any, var_terms: tuple[np.ndarray, np.ndarray, np.ndarray]
    ) -> Callable[..., None] | None:
        """The compiled step of the component-major rollout (:mod:`mopg.domains._lqg_kernel`)
        for ``policy`` and its :meth:`~mopg.policies.LinearGaussianPolicy.variance_terms`:
        ``step(mu, z, s, C, R, r, omega)`` does the policy's part of the step (noise, action,
        score added to ``C``) and :meth:`step_transposed` in place, the same numbers bit for bit.
        ``None`` where it does not apply (numpy steps then): a subclass of the LQG, a policy other
        than a :class:`~mopg.policies.LinearGaussianPolicy` on the raw state with ``q`` actions,
        or eight components or more (numpy then sums them pairwise)."""
        from mopg.domains._lqg_kernel import policy_step  # deferred: numba, compiled on use

        if type(self) is not LQG or type(policy) is not LinearGaussianPolicy:
            return None  # a subclass may step differently; a wrapped policy may score differently
        if policy.features is not None or policy.n_actions != self.q or self.q >= 8:
            return None
        if policy.mean not in ("full", "diagonal"):
            return None
        v = np.ascontiguousarray(var_terms[0], dtype=float)
        dv = np.ascontiguousarray(var_terms[1], dtype=float)
        sd = np.sqrt(v)
        full, d_var = policy.mean == "full", bool(policy.d_var)
        xi = self.xi
        base = [xi, 1.0 - 2.0 * xi, 1.0 - xi, 2.0 * xi - 1.0]

        def step(mu: np.ndarray, z: np.ndarray, s: np.ndarray, C: np.ndarray, R: np.ndarray,
                 r: np.ndarray, omega: float) -> None:  # fmt: skip
            consts = np.array([*base, omega])
            policy_step(mu, z, sd, v, dv, s, C, R, r, consts, full, d_var)

        return step

    # ----------------------------------------------------------------------------- parameters
    def gain(self, theta: np.ndarray, structure: Structure) -> np.ndarray:
        """The gain matrices ``K[P, q, q]`` of a batch ``theta[P, d]``."""
        theta = np.asarray(theta, dtype=float)
        q = self.q
        if structure == "diagonal":
            if theta.ndim != 2 or theta.shape[1] != q:
                raise ValueError(
                    f"diagonal LQG{q} theta must have shape (P, {q}), got {theta.shape}"
                )
            K = np.zeros((theta.shape[0], q, q))
            K[:, np.arange(q), np.arange(q)] = theta
            return K
        if structure == "full":
            if theta.ndim != 2 or theta.shape[1] != q * q:
                raise ValueError(
                    f"full LQG{q} theta = vec(K) must have shape (P, {q * q}), got {theta.shape}"
                )
            return theta.reshape(-1, q, q).transpose(0, 2, 1)  # column-major vec
        raise ValueError(
            f"unknown LQG policy structure {structure!r}; expected 'diagonal' or 'full'"
        )

    def check_stable(self, K: np.ndarray) -> None:
        """Raise :class:`UnstableGainError` naming the offending rows if any ``√γ(I + K)`` is unstable."""
        rho = np.abs(np.linalg.eigvals(np.sqrt(self.gamma) * (np.eye(self.q) + K))).max(axis=-1)
        bad = np.flatnonzero(~(rho < 1.0))
        if bad.size:
            p = int(bad[0])
            raise UnstableGainError(
                f"unstable LQG gain: spectral radius of sqrt(gamma)*(I+K) is {rho[p]:.6g} >= 1 for "
                f"{bad.size} of {len(K)} policies (first: row {p}); the return is -inf. "
                f"For diagonal K each k_j must satisfy |1 + k_j| < 1/sqrt(gamma) = "
                f"{1 / np.sqrt(self.gamma):.6g}"
            )

    # ----------------------------------------------------------------------------- closed forms
    def exact(
        self, theta: np.ndarray, structure: Structure, *, order: int = 1, sigma: float | None = None
    ) -> tuple[np.ndarray, np.ndarray | None, np.ndarray | None]:
        """Exact infinite-horizon ``J[P,q]``, ``DJ[P,q,d]`` (order ≥ 1), ``HJ[P,q,d,d]`` (order 2).

        ``sigma`` overrides the exploration standard deviation (default ``self.sigma``).
        """
        sig = self.sigma if sigma is None else float(sigma)
        if structure == "diagonal":
            return self._exact_diagonal(np.asarray(theta, dtype=float), order, sig)
        return self._exact_full(self.gain(theta, structure), order, sig)

    def _exact_diagonal(
        self, k: np.ndarray, order: int, sig: float
    ) -> tuple[np.ndarray, np.ndarray | None, np.ndarray | None]:
        """Per-dimension closed forms of docs/methods.md §1 (diagonal ``K``, ``Σ = σ² I``)."""
        K = self.gain(k, "diagonal")
        self.check_stable(K)
        g = self.gamma
        qd = np.diagonal(self.Q, axis1=1, axis2=2)[None]  # (1, q_obj, q_dim): q_ij
        rd = np.diagonal(self.R, axis1=1, axis2=2)[None]
        kk = k[:, None, :]  # (P, 1, q_dim)
        D = 1.0 - g * (1.0 + kk) ** 2
        N = qd + rd * kk**2
        s2 = sig**2
        c = self.s0_value**2 + g * s2 / (1.0 - g)
        J = -(c * N / D + s2 * rd / (1.0 - g)).sum(-1)
        if order < 1:
            return J, None, None
        f = 2.0 * rd * kk * D + 2.0 * g * (1.0 + kk) * N
        DJ = -c * f / D**2
        if order < 2:
            return J, DJ, None
        h = -c * ((2.0 * rd * D + 2.0 * g * N) * D + 4.0 * g * (1.0 + kk) * f) / D**3
        HJ = np.zeros((*DJ.shape, k.shape[1]))
        idx = np.arange(k.shape[1])
        HJ[..., idx, idx] = h
        return J, DJ, HJ

    def _lyapunov_matrix(self, A: np.ndarray) -> np.ndarray:
        """``L = I − γ Aᵀ⊗Aᵀ`` so that ``L vec_r(P) = vec_r(M)`` solves ``P = M + γ AᵀPA``.

        (``vec_r`` is row-major flattening; the dual equation ``X = W + γ A X Aᵀ`` uses ``Lᵀ``.)
        """
        q = self.q
        At = A.transpose(0, 2, 1)
        kron = np.einsum("pab,pcd->pacbd", At, At).reshape(-1, q * q, q * q)
        return np.eye(q * q) - self.gamma * kron

    def _exact_full(
        self, K: np.ndarray, order: int, sig: float
    ) -> tuple[np.ndarray, np.ndarray | None, np.ndarray | None]:
        self.check_stable(K)
        q, g = self.q, self.gamma
        n = K.shape[0]
        Qm, Rm = self.Q, self.R
        Sigma = sig**2 * np.eye(q)
        A = np.eye(q) + K
        L = self._lyapunov_matrix(A)
        KtRK = np.einsum("pba,ibc,pcd->piad", K, Rm, K)  # (P, q_obj, q, q)
        M = Qm[None] + KtRK
        Pm = np.linalg.solve(L, M.reshape(n, q, q * q).transpose(0, 2, 1))  # (P, q², q_obj)
        Pm = Pm.transpose(0, 2, 1).reshape(n, q, q, q)
        Pm = 0.5 * (Pm + Pm.transpose(0, 1, 3, 2))
        W = np.outer(self.s0, self.s0) + g * Sigma / (1.0 - g)
        trSR = np.einsum("ab,iba->i", Sigma, Rm)
        J = -np.einsum("piab,ba->pi", Pm, W) - trSR[None] / (1.0 - g)
        if order < 1:
            return J, None, None
        X = np.linalg.solve(L.transpose(0, 2, 1), np.broadcast_to(W.reshape(-1, 1), (n, q * q, 1)))
        X = X.reshape(n, q, q)
        X = 0.5 * (X + X.transpose(0, 2, 1))
        # ∂J_i/∂K = −2 (R_i K + γ P_i A) X
        B = np.einsum("iab,pbc->piac", Rm, K) + g * np.einsum("piab,pbc->piac", Pm, A)
        G = -2.0 * np.einsum("piab,pbc->piac", B, X)
        DJ = G.transpose(0, 1, 3, 2).reshape(n, q, q * q)  # column-major vec(∂J/∂K)
        if order < 2:
            return J, DJ, None
        d = q * q
        # all unit directions E_m, m = a + q f (column-major): E_m[a, f] = 1
        E = np.zeros((d, q, q))
        E[np.arange(d), np.arange(d) % q, np.arange(d) // q] = 1.0
        # dP_i(E) solves dP = C_i(E) + γ Aᵀ dP A with
        # C_i(E) = EᵀR_iK + KᵀR_iE + γ(EᵀP_iA + AᵀP_iE)
        EtRK = np.einsum("mba,ibc,pcd->pmiad", E, Rm, K)
        EtPA = np.einsum("mba,pibc,pcd->pmiad", E, Pm, A)
        C = EtRK + EtRK.transpose(0, 1, 2, 4, 3) + g * (EtPA + EtPA.transpose(0, 1, 2, 4, 3))
        dP = np.linalg.solve(L, C.reshape(n, d * q, q * q).transpose(0, 2, 1))
        dP = dP.transpose(0, 2, 1).reshape(n, d, q, q, q)
        # dX(E) solves dX = γ(E X Aᵀ + A X Eᵀ) + γ A dX Aᵀ
        EXAt = np.einsum("mab,pbc,pdc->pmad", E, X, A)
        S = g * (EXAt + EXAt.transpose(0, 1, 3, 2))
        dX = np.linalg.solve(L.transpose(0, 2, 1), S.reshape(n, d, q * q).transpose(0, 2, 1))
        dX = dX.transpose(0, 2, 1).reshape(n, d, q, q)
        # dG_i = −2 [(R_i E + γ dP_i A + γ P_i E) X + B_i dX]
        dB = (
            np.einsum("iab,mbc->miac", Rm, E)[None]
            + g * np.einsum("pmiab,pbc->pmiac", dP, A)
            + g * np.einsum("piab,mbc->pmiac", Pm, E)
        )
        dG = -2.0 * (np.einsum("pmiab,pbc->pmiac", dB, X) + np.einsum("piab,pmbc->pmiac", B, dX))
        # HJ[p, i, l, m] = ∂²J_i/∂θ_l∂θ_m with l the column-major index of dG's matrix entry
        HJ = dG.transpose(0, 2, 4, 3, 1).reshape(n, q, d, d)
        HJ = 0.5 * (HJ + HJ.transpose(0, 1, 3, 2))
        return J, DJ, HJ

    def finite_horizon(
        self,
        theta: np.ndarray,
        structure: Structure,
        *,
        horizon: int | None = None,
        sigma: float | None = None,
    ) -> np.ndarray:
        """Exact expected ``H``-step discounted return ``J_H[P, q]`` (what the sampled setting
        estimates without bias): with ``S_0 = s0 s0ᵀ`` and ``S_{t+1} = A_K S_t A_Kᵀ + Σ``,
        ``J_H,i = −Σ_{t<H} γ^t [tr((Q_i + KᵀR_iK) S_t) + tr(R_i Σ)]``. Defined for any ``K``."""
        H = self.horizon if horizon is None else int(horizon)
        sig = self.sigma if sigma is None else float(sigma)
        K = self.gain(theta, structure)
        q = self.q
        Sigma = sig**2 * np.eye(q)
        A = np.eye(q) + K
        M = self.Q[None] + np.einsum("pba,ibc,pcd->piad", K, self.R, K)
        trRS = np.einsum("iab,ba->i", self.R, Sigma)
        S = np.broadcast_to(np.outer(self.s0, self.s0), K.shape).copy()
        J = np.zeros((K.shape[0], q))
        for t in range(H):
            J -= self.gamma**t * (np.einsum("piab,pba->pi", M, S) + trRS[None])
            S = A @ S @ A.transpose(0, 2, 1) + Sigma
        return J

    def state_second_moments(self, theta: np.ndarray, structure: Structure) -> np.ndarray:
        """``Σ_{t<H} E[s_t s_tᵀ]`` for a batch, ``(P, q, q)`` (used by the exact trajectory Fisher)."""
        K = self.gain(theta, structure)
        A = np.eye(self.q) + K
        S = np.broadcast_to(np.outer(self.s0, self.s0), K.shape).copy()
        total = np.zeros_like(S)
        for _ in range(self.horizon):
            total += S
            S = A @ S @ A.transpose(0, 2, 1) + self.Sigma
        return total

    def fisher(self, theta: np.ndarray, structure: Structure) -> np.ndarray:
        """Exact Fisher information ``F[P, d, d] = E[G Gᵀ]`` of an ``H``-step trajectory.

        The per-step score is ``Σ⁻¹ ε_t s_tᵀ`` (w.r.t. ``K``) with ``ε_t`` independent of the past, so
        cross-time terms vanish and ``F = (Σ_t E[s_t s_tᵀ]) ⊗ Σ⁻¹`` in column-major ``vec(K)``
        order; the diagonal-``K`` Fisher is its diagonal sub-block. ``F⁻¹ DJ`` is the natural
        gradient that eNAC estimates.
        """
        S = self.state_second_moments(theta, structure)
        F = np.einsum("pfg,ab->pfagb", S, np.eye(self.q) / self.sigma**2)
        F = F.reshape(-1, self.q**2, self.q**2)
        if structure == "diagonal":
            idx = np.arange(self.q) * (self.q + 1)
            return F[:, idx][:, :, idx]
        return F

    def discounted_fisher(self, theta: np.ndarray, structure: Structure) -> np.ndarray:
        """Fisher information of the policy under the discounted state distribution,
        ``F[P, d, d] = X ⊗ Σ⁻¹`` with ``X = Σ_t γ^t E[s_t s_tᵀ]`` (docs/methods.md §1).

        ``X`` solves ``X = s0 s0ᵀ + γΣ/(1 − γ) + γ A_K X A_Kᵀ`` — the same ``X`` as in
        ``∂J_i/∂K = −2 (R_i K + γ P_i A_K) X`` — so the natural gradient is
        ``F⁻¹ vec(∂J_i/∂K) = vec(−2 Σ (R_i K + γ P_i A_K))`` (Kakade 2001; Peters & Schaal 2008).
        """
        K = self.gain(theta, structure)
        self.check_stable(K)
        q, n = self.q, K.shape[0]
        L = self._lyapunov_matrix(np.eye(q) + K)
        W = np.outer(self.s0, self.s0) + self.gamma * self.Sigma / (1.0 - self.gamma)
        X = np.linalg.solve(L.transpose(0, 2, 1), np.broadcast_to(W.reshape(-1, 1), (n, q * q, 1)))
        X = X.reshape(n, q, q)
        X = 0.5 * (X + X.transpose(0, 2, 1))
        F = np.einsum("pfg,ab->pfagb", X, np.eye(q) / self.sigma**2).reshape(n, q * q, q * q)
        if structure == "diagonal":
            idx = np.arange(q) * (q + 1)
            return F[:, idx][:, :, idx]
        return F

    # ----------------------------------------------------------------------------- reference front
    def weighted_sum_gains(self, weights: np.ndarray) -> np.ndarray:
        """Optimal diagonal gains ``k[W, q]`` of the scalarised problems ``Σ_i w_i r_i`` (docs/methods.md §10).

        ``Q_w = Σ w_i Q_i`` and ``R_w = Σ w_i R_i`` are diagonal, so the discounted Riccati equation
        separates into scalar ones per state dimension: ``γp² + (r − γq − γr)p − qr = 0`` (positive
        root) and ``k = −γp/(r + γp)``. The fixed exploration noise does not change the optimal gain.
        """
        w = np.asarray(weights, dtype=float)
        qd = w @ np.diagonal(self.Q, axis1=1, axis2=2)  # (W, q_dim)
        rd = w @ np.diagonal(self.R, axis1=1, axis2=2)
        g = self.gamma
        b = rd - g * qd - g * rd
        p = (-b + np.sqrt(b * b + 4.0 * g * qd * rd)) / (2.0 * g)
        return -g * p / (rd + g * p)

    def default_ws_divisions(self) -> int:
        """Divisions of the default weight grid: 1000 (q = 2), 100 (q = 3), else ≤ 5151 points."""
        if self.q in (2, 3):
            return {2: 1000, 3: 100}[self.q]
        n = 1
        while math.comb(n + 1 + self.q - 1, self.q - 1) <= 5151:
            n += 1
        return n

    def extreme_points(self) -> np.ndarray:
        """Exact returns ``(q, q)`` of the ``q`` single-objective optima (row i optimises J_i)."""
        k = self.weighted_sum_gains(np.eye(self.q))
        return self.exact(k, "diagonal", order=0)[0]

    def weighted_sum_front(
        self, divisions: int | None = None
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Exact weighted-sum reference front of docs/methods.md §10: ``(weights[W,q], k[W,q], J[W,q])``.

        Default grids (:meth:`default_ws_divisions`): ``0:0.001:1`` for q = 2 (1001 points), step
        0.01 for q = 3 (5151), and beyond the finest grid with at most 5151 points.
        """
        if divisions is None:
            divisions = self.default_ws_divisions()
        w = simplex_grid(self.q, divisions)
        k = self.weighted_sum_gains(w)
        J = self.exact(k, "diagonal", order=0)[0]
        return w, k, J

    # ----------------------------------------------------------------------------- metadata
    hidden_options = ("q",)  # the domain's name says it

    def options(self) -> dict[str, Any]:
        return {f.name: getattr(self, f.name) for f in fields(self)
                if f.name not in ("name", *self.hidden_options)}  # fmt: skip

    def reference_front(self) -> tuple[np.ndarray, np.ndarray]:
        """The exact weighted-sum front (docs/methods.md §10)."""
        w, _, J = self.weighted_sum_front()
        return w, J


@dataclass(frozen=True)
class NoiseEquivalentStarts:
    """An :class:`LQG` whose episodes start from ``s0 + x``, ``x ~ N(0, γΣ/(1−γ))``; every
    other member is the LQG's.

    Why: with ``a = K s + ε``, ``ε ~ N(0, Σ)``, the value is ``J_i(K) = −tr(P_i(K) W) −
    tr(R_i Σ)/(1−γ)`` with ``W = s0 s0ᵀ + γΣ/(1−γ)`` (module docstring), and the deterministic
    gain's return from ``s`` is ``−sᵀ P_i(K) s``; so ``E_x[J_det(K; s0 + x)] = J_i(K) +
    tr(R_i Σ)/(1−γ)`` — the same gradient in ``K``, estimated from deterministic episodes whose
    random starts excite every direction of the gain (from the fixed ``s0`` alone the symmetric
    trajectories leave the gain unidentified across it). Up to the ``γ^H`` truncation."""

    lqg: LQG

    def __getattr__(self, name: str) -> Any:
        if name == "lqg":  # not yet set (unpickling): no recursion
            raise AttributeError(name)
        return getattr(self.lqg, name)

    def reset(self, n: int, rng: np.random.Generator) -> np.ndarray:
        """Initial states ``(n, q)``: ``s0 + √(γ/(1−γ)) Σ^{1/2} z``, ``z ~ N(0, I)``."""
        lqg = self.lqg
        L = np.linalg.cholesky(lqg.Sigma)
        z = rng.standard_normal((n, lqg.q))
        return lqg.s0 + math.sqrt(lqg.gamma / (1.0 - lqg.gamma)) * z @ L.T
