"""Parameter-exploring policy gradients (PGPE; Sehnke et al. 2010) behind the oracle interface
(docs/methods.md §17).

Instead of noise on every action, a Gaussian *hyper-policy* ``N(μ, diag σ²)`` draws the
parameters ``θ`` of a deterministic controller once per episode. The learned parameters are
``ξ = (μ, ω)`` with ``σ = exp(ω)`` (``learn_sigma``; the log keeps ``σ`` positive and makes the
Fisher constant), or ``ξ = μ`` with ``σ`` fixed. The objectives are ``J(ξ) = E_{θ ~ N(μ, σ²)}
J_det(θ)``, the returns of the deterministic controller averaged over the hyper-policy.

Symmetric (antithetic) sampling: ``n`` perturbations ``ε_i ~ N(0, diag σ²)``, two episodes each at
``θ_i± = μ ± ε_i`` that share their environment noise (common random numbers: the two halves are
simulated from generators in the same state, so episode ``i`` of each half draws the same initial
state and the same disturbances), returns ``R_i±[q]``. For every objective,

* ``∂J/∂μ ≈ (1/n) Σ_i (ε_i / σ²) (R_i+ − R_i−)/2`` — the symmetric estimate, which needs no
  baseline (the constant cancels in the difference);
* ``∂J/∂ω ≈ (1/n) Σ_i ((ε_i² − σ²)/σ²) (m_i − b)``, ``m_i = (R_i+ + R_i−)/2``, with the optimal
  baseline of each objective and dimension ``b = Σ_i s_i² m_i / Σ_i s_i²`` (``s_i`` the score
  ``(ε_i² − σ²)/σ²``; Zhao et al. 2011 for PGPE's variance reduction);
* the Fisher information of the hyper-policy in ``ξ`` is closed-form: ``diag(1/σ²)`` for ``μ``,
  ``diag(2)`` for ``ω``, no cross terms (natural steps ``F⁻¹ ∇J``).

``J`` is the mean of the ``2n`` returns, its standard error that of the ``n`` pair means; the
per-pair terms (``Estimate.DJ_episodes``) feed the statistical stopping tests like the per-episode
terms of the action-space estimators do.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import numpy as np

from mopg.estimators import rollout
from mopg.oracles import Estimate
from mopg.policies import LinearGaussianPolicy, MeanActionPolicy
from mopg.simulator import Simulator


@dataclass(frozen=True)
class HyperPolicy:
    """``N(μ, diag σ²)`` over ``d`` coordinates ``u``; ``ξ = (μ, ω)``, ``σ = exp(ω)`` when
    ``learn_sigma``, else ``ξ = μ`` and ``σ = sigma``. The controller's parameters are
    ``θ = W u`` (``basis`` ``W``, default the identity): with :func:`whitening_basis` the
    exploration is isotropic in the controller's *actions* rather than in its raw parameters."""

    d: int
    learn_sigma: bool = True
    sigma: float = 1.0
    basis: np.ndarray | None = field(default=None, compare=False, repr=False)

    def __post_init__(self) -> None:
        if self.d < 1:
            raise ValueError(f"a hyper-policy needs d >= 1 parameters, got {self.d}")
        if not (np.isfinite(self.sigma) and self.sigma > 0):
            raise ValueError(f"the hyper-policy's sigma must be > 0, got {self.sigma}")
        if self.basis is not None and np.shape(self.basis) != (self.d, self.d):
            raise ValueError(f"the basis must be ({self.d}, {self.d}), got {np.shape(self.basis)}")

    def theta(self, u: np.ndarray) -> np.ndarray:
        """The controller parameters ``θ[..., d] = W u`` of coordinates ``u[..., d]``."""
        u = np.asarray(u, dtype=float)
        return u if self.basis is None else u @ self.basis.T

    def coordinates(self, theta: np.ndarray) -> np.ndarray:
        """``u = W⁻¹ θ`` (the inverse of :meth:`theta`)."""
        theta = np.asarray(theta, dtype=float)
        return theta if self.basis is None else np.linalg.solve(self.basis, theta.T).T

    @property
    def dim(self) -> int:
        """Length of ``ξ``."""
        return 2 * self.d if self.learn_sigma else self.d

    def xi0(self, mu0: np.ndarray) -> np.ndarray:
        """The start ``ξ0`` for a controller start ``θ0 = μ0`` (``σ`` = ``sigma``)."""
        mu0 = self.coordinates(np.asarray(mu0, dtype=float).reshape(self.d))
        if not self.learn_sigma:
            return mu0.copy()
        return np.concatenate([mu0, np.full(self.d, np.log(self.sigma))])

    def split(self, xi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(μ[P, d], σ[P, d])`` of ``xi[P, dim]``."""
        xi = np.atleast_2d(np.asarray(xi, dtype=float))
        if xi.shape[1] != self.dim:
            raise ValueError(f"hyper-policy parameters must have shape (P, {self.dim}), got "
                             f"{xi.shape}")  # fmt: skip
        mu = xi[:, : self.d]
        if self.learn_sigma:
            return mu, np.exp(xi[:, self.d :])
        return mu, np.full_like(mu, self.sigma)

    def fisher(self, xi: np.ndarray) -> np.ndarray:
        """The Fisher information ``F[P, dim, dim]`` of ``N(μ, diag σ²)`` in ``ξ`` (closed form)."""
        _, sigma = self.split(xi)
        diag = 1.0 / sigma**2
        if self.learn_sigma:
            diag = np.concatenate([diag, np.full_like(diag, 2.0)], axis=1)
        P, D = diag.shape
        F = np.zeros((P, D, D))
        F[:, np.arange(D), np.arange(D)] = diag
        return F

    def kl(self, xi: np.ndarray, xi_new: np.ndarray) -> np.ndarray:
        """``KL(N(ξ) ‖ N(ξ_new))`` per row (the divergence whose Hessian is :meth:`fisher`)."""
        m0, s0 = self.split(xi)
        m1, s1 = self.split(xi_new)
        return (np.log(s1 / s0) + (s0**2 + (m0 - m1) ** 2) / (2 * s1**2) - 0.5).sum(axis=1)


def whitening_basis(policy: LinearGaussianPolicy, states: np.ndarray) -> np.ndarray:
    """``W`` with ``W Wᵀ = G⁻¹``, ``G = E_s[(∂a/∂θ)ᵀ(∂a/∂θ)]`` the second moment of the mean
    action's Jacobian over ``states[n, state_dim]`` (e.g. draws of the initial state): a
    perturbation ``W z`` changes the action by ``|z|`` in root mean square over those states, so
    one ``σ`` fits every direction and steps in ``u`` are steps in the controller's function
    space (the hyper-policy's Fisher ``G/σ²`` in ``θ``: a natural gradient in action space)."""
    phi = policy.phi(np.asarray(states, dtype=float))
    d = policy.d_mean
    unit = np.eye(d)  # action_mean is linear in θ: column k is the action of θ = e_k
    A = np.stack([policy.action_mean(unit[k : k + 1], phi).reshape(len(phi), -1)
                  for k in range(d)], axis=-1)  # fmt: skip
    G = np.einsum("nak,nal->kl", A, A) / len(phi)
    w = np.linalg.eigvalsh(G)
    if not w[0] > 1e-10 * w[-1]:
        raise ValueError("the states do not span the controller's features (their action "
                         "metric is singular): use param_basis=identity")  # fmt: skip
    L = np.linalg.cholesky(G)
    return np.linalg.inv(L).T


def deterministic_returns(
    domain: Simulator,
    policy: LinearGaussianPolicy,
    theta: np.ndarray,
    *,
    horizon: int,
    rng: np.random.Generator,
) -> tuple[np.ndarray, int]:
    """Returns ``R[M, q]`` of one episode of the deterministic controller ``θ_m`` (the mean action
    of ``policy``) for every row of ``theta[M, d]``, and the environment steps taken."""
    batch = rollout(domain, MeanActionPolicy(policy), theta, episodes=1, horizon=horizon, rng=rng,
                    scores=False)  # fmt: skip
    steps = batch.steps if batch.steps is not None else theta.shape[0] * int(horizon)
    return batch.returns[:, 0, :], int(steps)


@dataclass(frozen=True)
class PGPEOracle:
    """PGPE estimates of ``J(ξ)`` and ``∂J/∂ξ`` from ``pairs`` antithetic pairs of episodes per
    ``ξ`` (module docstring); the same interface as :class:`~mopg.oracles.SampledOracle`.

    ``policy`` defines the controller (its mean action; its variance is not used) and ``θ``'s
    layout; ``crn`` shares each pair's environment noise; ``fisher`` adds the closed-form Fisher
    of the hyper-policy, ``contributions`` the per-pair gradient terms and returns."""

    domain: Simulator
    policy: LinearGaussianPolicy
    hyper: HyperPolicy
    pairs: int
    horizon: int
    crn: bool = True
    fisher: bool = False
    contributions: bool = False
    #: pool the samples of the last this many calls by multiple importance sampling (1: none)
    reuse_iterations: int = 1
    #: every call simulates from the same environment noise (PEGASUS; Ng & Jordan 2000): the
    #: objective becomes a deterministic function of the controllers, sampled once per run
    fixed_noise: bool = False
    #: the samples of the last calls (:meth:`_reuse`) and the effective sample size of each row
    #: of every call, ``(Σw)²/Σw²`` (:data:`ess`)
    memory: list = field(default_factory=list, init=False, compare=False, repr=False)
    #: the seed of the environment noise shared by every call (``fixed_noise``), drawn at the first
    scenario: list = field(default_factory=list, init=False, compare=False, repr=False)
    ess: list = field(default_factory=list, init=False, compare=False, repr=False)

    def __post_init__(self) -> None:
        if self.pairs < 2 or self.horizon < 1:
            raise ValueError(f"need pairs >= 2 and horizon >= 1, got {self.pairs} and "
                             f"{self.horizon}")  # fmt: skip
        if self.reuse_iterations < 1:
            raise ValueError(f"reuse_iterations must be >= 1, got {self.reuse_iterations}")
        if self.reuse_iterations > 1 and self.contributions:
            raise ValueError("per-pair terms (statistical stopping) are not defined with reuse")
        if self.hyper.d != self.policy.d_mean:
            raise ValueError(f"the hyper-policy is over {self.hyper.d} parameters; the "
                             f"controller has {self.policy.d_mean}")  # fmt: skip

    @property
    def n_obj(self) -> int:
        return self.domain.n_obj

    @property
    def dim(self) -> int:
        return self.hyper.dim

    @property
    def episodes(self) -> int:
        """Episodes per estimate (for the memory checks of the runner)."""
        return 2 * self.pairs

    def replace(self, **changes: object) -> PGPEOracle:
        """A copy with some options changed (e.g. ``fisher=True``); it shares the run's fixed
        environment noise (``scenario``), so a copy made per call still simulates from it."""
        copy = dataclasses.replace(self, **changes)
        object.__setattr__(copy, "scenario", self.scenario)
        return copy

    def controller(self, xi: np.ndarray) -> np.ndarray:
        """The deterministic controllers ``θ = W μ`` of ``xi`` (what is evaluated after
        learning)."""
        return self.hyper.theta(self.hyper.split(xi)[0])

    def __call__(
        self, theta: np.ndarray, *, order: int = 1, rng: np.random.Generator | None = None
    ) -> Estimate:
        if rng is None:
            raise ValueError("a sampled oracle needs an explicit numpy Generator (rng=...)")
        if order >= 2:
            raise ValueError("parameter-space exploration gives J and DJ only (order <= 1)")
        mu, sigma = self.hyper.split(theta)
        P, d, n = mu.shape[0], self.hyper.d, self.pairs
        eps = sigma[:, None, :] * rng.standard_normal((P, n, d))
        plus = self.hyper.theta((mu[:, None, :] + eps).reshape(P * n, d))
        minus = self.hyper.theta((mu[:, None, :] - eps).reshape(P * n, d))
        if self.crn or self.fixed_noise:  # the halves from generators in one state: pair i
            seed = int(rng.integers(2**63))  # shares its noise (and, fixed, with every call)
            if self.fixed_noise:
                if not self.scenario:
                    self.scenario.append(seed)
                seed = self.scenario[0]
            gens = (np.random.default_rng(seed), np.random.default_rng(seed))
        else:
            gens = (rng, rng)
        Rp, steps_p = deterministic_returns(self.domain, self.policy, plus, horizon=self.horizon,
                                            rng=gens[0])  # fmt: skip
        Rm, steps_m = deterministic_returns(self.domain, self.policy, minus, horizon=self.horizon,
                                            rng=gens[1])  # fmt: skip
        q = Rp.shape[1]
        Rp, Rm = Rp.reshape(P, n, q), Rm.reshape(P, n, q)
        m = 0.5 * (Rp + Rm)  # (P, n, q)
        J = m.mean(1)
        J_se = m.std(1, ddof=1) / np.sqrt(n)
        samples = steps_p + steps_m
        if self.reuse_iterations > 1:
            theta_all = np.concatenate([mu[:, None, :] + eps, mu[:, None, :] - eps], axis=1)
            R_all = np.concatenate([Rp, Rm], axis=1)  # (P, 2n, q), the order of theta_all
            J, DJ = self._reuse(mu, sigma, theta_all, R_all, order)
            F = self.hyper.fisher(theta) if self.fisher and order >= 1 else None
            return Estimate(J=J, DJ=DJ, samples=samples, J_se=J_se, F=F)
        if order == 0:
            return Estimate(J=J, samples=samples, J_se=J_se)
        # per-pair terms (P, n, q, dim): μ part symmetric, ω part with the optimal baseline
        s_mu = eps / sigma[:, None, :] ** 2  # (P, n, d)
        terms = s_mu[:, :, None, :] * (0.5 * (Rp - Rm))[:, :, :, None]
        if self.hyper.learn_sigma:
            s_w = (eps**2 - sigma[:, None, :] ** 2) / sigma[:, None, :] ** 2  # (P, n, d)
            s2 = s_w**2
            num = np.einsum("pnk,pni->pik", s2, m)  # Σ_i s² m, (P, q, d)
            den = s2.sum(1)[:, None, :]
            b = np.divide(num, den, out=np.zeros_like(num), where=den > 0)
            terms_w = s_w[:, :, None, :] * (m[:, :, :, None] - b[:, None, :, :])
            terms = np.concatenate([terms, terms_w], axis=3)
        DJ = terms.mean(1)
        F = self.hyper.fisher(theta) if self.fisher else None
        episodes = terms if self.contributions else None
        pairs = np.stack([Rp, Rm], axis=2) if self.contributions else None
        return Estimate(J=J, DJ=DJ, samples=samples, J_se=J_se, F=F, DJ_episodes=episodes,
                        R_pairs=pairs)  # fmt: skip

    def _reuse(
        self, mu: np.ndarray, sigma: np.ndarray, theta: np.ndarray, R: np.ndarray, order: int
    ) -> tuple[np.ndarray, np.ndarray | None]:
        """Self-normalised multiple importance sampling over the hyper-policies of the last
        ``reuse_iterations`` calls (balance heuristic, docs/methods.md §17): every stored episode
        ``θ_i`` (return ``R_i``) drawn from one of the ``K`` hyper-policies ``ξ_k`` in memory
        weighs ``w_i = p(θ_i | ξ) / ((1/K) Σ_k p(θ_i | ξ_k))`` for the target ``ξ``;
        ``J = Σ w̃ R``, ``∂J/∂μ = Σ w̃ (θ − μ)/σ² (R − J)`` and ``∂J/∂ω = Σ w̃ s (R − b)`` with
        ``s = ((θ − μ)² − σ²)/σ²`` and ``b = Σ w̃ s² R / Σ w̃ s²``, ``w̃ = w / Σ w``. With the
        samples of one call and one ``ξ`` every ``w`` is 1 and this is the plain symmetric
        estimate (tests/test_pgpe.py)."""
        self.memory.append((mu, sigma, theta, R))
        del self.memory[: -self.reuse_iterations]
        mus = np.concatenate([m for m, _, _, _ in self.memory])  # (K, d)
        sigmas = np.concatenate([s for _, s, _, _ in self.memory])
        Th = np.concatenate([t.reshape(-1, t.shape[-1]) for _, _, t, _ in self.memory])  # (M, d)
        Rs = np.concatenate([r.reshape(-1, r.shape[-1]) for _, _, _, r in self.memory])  # (M, q)

        def log_density(m: np.ndarray, s: np.ndarray) -> np.ndarray:  # (targets, M)
            z = (Th[None, :, :] - m[:, None, :]) / s[:, None, :]
            return -0.5 * (z**2).sum(-1) - np.log(s).sum(-1)[:, None]

        log_mix = log_density(mus, sigmas)  # (K, M): every episode under every sampler
        top = log_mix.max(0)
        log_q = top + np.log(np.exp(log_mix - top).mean(0))  # (M,)
        log_w = log_density(mu, sigma) - log_q[None, :]  # (P, M)
        w = np.exp(log_w - log_w.max(1, keepdims=True))
        self.ess.append((w.sum(1) ** 2 / (w**2).sum(1)).tolist())
        wt = w / w.sum(1, keepdims=True)  # (P, M)
        J = wt @ Rs  # (P, q)
        if order == 0:
            return J, None
        diff = Th[None, :, :] - mu[:, None, :]  # (P, M, d)
        s_mu = diff / sigma[:, None, :] ** 2
        DJ = np.einsum("pm,pmk,pmi->pik", wt, s_mu, Rs[None] - J[:, None, :])
        if self.hyper.learn_sigma:
            s_w = (diff**2 - sigma[:, None, :] ** 2) / sigma[:, None, :] ** 2
            s2 = np.einsum("pm,pmk->pk", wt, s_w**2)  # (P, d)
            num = np.einsum("pm,pmk,mi->pik", wt, s_w**2, Rs)
            b = np.divide(num, s2[:, None, :], out=np.zeros_like(num), where=s2[:, None, :] > 0)
            g_w = np.einsum("pm,pmk,pmik->pik", wt, s_w, Rs[None, :, :, None] - b[:, None, :, :])
            DJ = np.concatenate([DJ, g_w], axis=2)
        return J, DJ


class RawCoordinates:
    """A fixed-σ PGPE oracle whose hyper-policy lives in whitened coordinates ``u`` (``θ = W u``,
    :func:`whitening_basis`), seen from the controller's raw parameters ``θ``: it takes
    ``θ[P, d]`` and returns ``∇_θ J = W⁻ᵀ ∇_u J`` and ``F_θ = W⁻ᵀ F_u W⁻¹`` (``= G/σ²``, the
    action-space metric). PMGA's manifold stays over ``θ`` (its vertices and ``ρ`` in release
    units) while the episodes perturb every direction by ``σ`` in action units
    (docs/methods.md §17)."""

    def __init__(self, oracle: PGPEOracle) -> None:
        hyper = oracle.hyper
        if hyper.learn_sigma or hyper.basis is None:
            raise ValueError("RawCoordinates needs a fixed-sigma hyper-policy over a basis")
        self._oracle = oracle
        self._W = np.asarray(hyper.basis, dtype=float)
        self._W_inv = np.linalg.inv(self._W)
        #: what the runner sees: a hyper-policy over θ itself (its means are the controllers)
        self.hyper = HyperPolicy(hyper.d, learn_sigma=False, sigma=hyper.sigma)

    def __getattr__(self, name: str) -> object:
        if name.startswith("_"):
            raise AttributeError(name)
        return getattr(self._oracle, name)

    def replace(self, **changes: object) -> RawCoordinates:
        return RawCoordinates(self._oracle.replace(**changes))

    def controller(self, theta: np.ndarray) -> np.ndarray:
        return np.atleast_2d(np.asarray(theta, dtype=float))

    def __call__(
        self, theta: np.ndarray, *, order: int = 1, rng: np.random.Generator | None = None
    ) -> Estimate:
        theta = np.atleast_2d(np.asarray(theta, dtype=float))
        est = self._oracle(theta @ self._W_inv.T, order=order, rng=rng)
        if est.DJ is None:
            return est
        DJ = est.DJ @ self._W_inv  # (P, q, d): rows ∇_u J_i · W⁻¹ = (W⁻ᵀ ∇_u J_i)ᵀ
        F = None if est.F is None else self._W_inv.T @ est.F @ self._W_inv
        episodes = None if est.DJ_episodes is None else est.DJ_episodes @ self._W_inv
        return dataclasses.replace(est, DJ=DJ, F=F, DJ_episodes=episodes)
