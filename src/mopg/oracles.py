"""Oracles: what every algorithm talks to (docs/methods.md §4).

``oracle(theta[P, d], *, order, rng) -> Estimate``. The exact LQG oracle and the sampled oracle
have the same interface, so the exact and the approximate setting are a choice of oracle, never a
second copy of an algorithm.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np

from mopg.domains.lqg import LQG, Structure
from mopg.estimators import GRADIENT_ESTIMATORS, Domain, gradient, hessian, rollout
from mopg.policies import LinearGaussianPolicy


@dataclass(frozen=True)
class Estimate:
    """Returns ``J[P,q]``, Jacobian ``DJ[P,q,d]`` (order ≥ 1), Hessians ``HJ[P,q,d,d]`` (order 2),
    the environment steps used (``samples``, 0 for exact) and standard errors of ``J`` (sampled)."""

    J: np.ndarray
    DJ: np.ndarray | None = None
    HJ: np.ndarray | None = None
    samples: int = 0
    J_se: np.ndarray | None = None


class Oracle(Protocol):
    """Anything that maps a batch of policy parameters to an :class:`Estimate`."""

    n_obj: int
    dim: int

    def __call__(
        self, theta: np.ndarray, *, order: int = 1, rng: np.random.Generator | None = None
    ) -> Estimate: ...


@dataclass
class Tally:
    """Counts what learning spends (docs/methods.md §8): one iteration per θ whose gradient is
    estimated, and the oracle's environment steps."""

    iterations: int = 0
    samples: int = 0

    def __call__(
        self, oracle: Oracle, theta: np.ndarray, rng: np.random.Generator | None, order: int = 1
    ) -> Estimate:
        est = oracle(theta, order=order, rng=rng)
        self.iterations += len(theta)
        self.samples += est.samples
        return est


def lqg_policy(domain: LQG, structure: Structure) -> LinearGaussianPolicy:
    """The LQG policy ``a ~ N(K s, σ² I)`` with ``K`` diagonal or full (docs/methods.md §1)."""
    return LinearGaussianPolicy(
        n_features=domain.q,
        n_actions=domain.q,
        mean=structure,
        variance="fixed",
        sigma=domain.sigma,
    )


@dataclass(frozen=True)
class ExactLQGOracle:
    """Closed-form infinite-horizon ``J``, ``DJ``, ``HJ`` of the LQG (docs/methods.md §1)."""

    domain: LQG
    structure: Structure = "diagonal"

    @property
    def n_obj(self) -> int:
        return self.domain.q

    @property
    def dim(self) -> int:
        return self.domain.q if self.structure == "diagonal" else self.domain.q**2

    def __call__(
        self, theta: np.ndarray, *, order: int = 1, rng: np.random.Generator | None = None
    ) -> Estimate:
        del rng
        J, DJ, HJ = self.domain.exact(np.atleast_2d(theta), self.structure, order=order)
        return Estimate(J=J, DJ=DJ, HJ=HJ, samples=0)


@dataclass(frozen=True)
class SampledOracle:
    """Monte-Carlo ``J`` and the estimators of docs/methods.md §4 from ``episodes × horizon`` rollouts per θ."""

    domain: Domain
    policy: LinearGaussianPolicy
    episodes: int
    horizon: int
    estimator: str = "gpomdp"

    def __post_init__(self) -> None:
        if self.estimator not in GRADIENT_ESTIMATORS:
            raise ValueError(
                f"unknown gradient estimator {self.estimator!r}; expected one of "
                f"{', '.join(GRADIENT_ESTIMATORS)}"
            )
        if self.episodes < 2 or self.horizon < 1:
            raise ValueError(
                f"need episodes >= 2 and horizon >= 1, got {self.episodes} and {self.horizon}"
            )

    @property
    def n_obj(self) -> int:
        return self.domain.n_obj

    @property
    def dim(self) -> int:
        return self.policy.d

    def __call__(
        self, theta: np.ndarray, *, order: int = 1, rng: np.random.Generator | None = None
    ) -> Estimate:
        if rng is None:
            raise ValueError("a sampled oracle needs an explicit numpy Generator (rng=...)")
        theta = self.policy.check_theta(np.atleast_2d(theta))
        batch = rollout(
            self.domain,
            self.policy,
            theta,
            episodes=self.episodes,
            horizon=self.horizon,
            rng=rng,
            gpomdp=order >= 1 and self.estimator == "gpomdp",
            hessian=order >= 2,
            scores=order >= 1,
        )
        R = batch.returns
        J = R.mean(1)
        J_se = R.std(1, ddof=1) / np.sqrt(R.shape[1])
        DJ = gradient(batch, self.estimator) if order >= 1 else None
        HJ = hessian(batch) if order >= 2 else None
        samples = theta.shape[0] * self.episodes * self.horizon
        return Estimate(J=J, DJ=DJ, HJ=HJ, samples=samples, J_se=J_se)
