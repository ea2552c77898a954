"""Oracles: what every algorithm talks to (docs/methods.md §4).

``oracle(theta[P, d], *, order, rng) -> Estimate``. The sampled oracle here and the exact LQG
oracle (:class:`mopg.domains.lqg_oracle.ExactLQGOracle`, next to the LQG's closed forms) have the
same interface, so the exact and the approximate setting are a choice of oracle, never a second
copy of an algorithm.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from mopg.estimators import (
    GRADIENT_ESTIMATORS,
    Domain,
    episode_terms,
    fisher,
    gradient,
    hessian,
    rollout,
)
from mopg.policies import LinearGaussianPolicy


@dataclass(frozen=True)
class Estimate:
    """Returns ``J[P,q]``, Jacobian ``DJ[P,q,d]`` (order ≥ 1), Hessians ``HJ[P,q,d,d]`` (order 2),
    the environment steps used (``samples``, 0 for exact) and standard errors of ``J`` (sampled).

    Optional, when the oracle was built to give them: ``F[P,d,d]`` the Fisher information of the
    policy (exact or estimated; natural gradients ``F⁻¹ DJ``, docs/methods.md §4) and
    ``DJ_episodes[P,N,q,d]`` the per-episode contributions whose mean over ``N`` is ``DJ`` (for
    standard errors of any linear function of the gradients); with parameter exploration
    (:mod:`mopg.pgpe`) ``N`` counts antithetic pairs and ``R_pairs[P,N,2,q]`` holds each pair's
    returns, ``+ε`` then ``−ε`` (to rank the pairs, :func:`mopg.algorithms.radial.radial`'s
    ``top_pairs``).
    """

    J: np.ndarray
    DJ: np.ndarray | None = None
    HJ: np.ndarray | None = None
    samples: int = 0
    J_se: np.ndarray | None = None
    F: np.ndarray | None = None
    DJ_episodes: np.ndarray | None = None
    R_pairs: np.ndarray | None = None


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


@dataclass(frozen=True)
class SampledOracle:
    """Monte-Carlo ``J`` and the estimators of docs/methods.md §4 from ``episodes × horizon`` rollouts per θ.

    ``samples`` is ``P·N·H``, or the real environment steps when episodes can end early (§8)."""

    domain: Domain
    policy: LinearGaussianPolicy
    episodes: int
    horizon: int
    estimator: str = "gpomdp"
    #: also estimate the Fisher ``F̂ = Cov(G)`` (``Estimate.F``); ``DJ`` is then the vanilla
    #: gradient for every estimator (eNAC: ``F̂ w``, so that ``F̂⁻¹ DJ`` is eNAC's ``w``)
    fisher: bool = False
    #: also keep the per-episode gradient terms (``Estimate.DJ_episodes``)
    contributions: bool = False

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

    def replace(self, **changes: object) -> SampledOracle:
        """A copy with some options changed (e.g. ``fisher=True``, ``contributions=True``)."""
        return dataclasses.replace(self, **changes)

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
            contributions=order >= 1 and self.contributions,
        )
        R = batch.returns
        J = R.mean(1)
        J_se = R.std(1, ddof=1) / np.sqrt(R.shape[1])
        DJ = gradient(batch, self.estimator) if order >= 1 else None
        HJ = hessian(batch) if order >= 2 else None
        F = episodes = None
        if order >= 1 and self.fisher:
            F = fisher(batch)
            if self.estimator == "enac":  # the vanilla gradient that matches eNAC's w
                DJ = np.einsum("pkl,pil->pik", F, DJ)
        if order >= 1 and self.contributions:
            episodes = episode_terms(batch, self.estimator)
        samples = theta.shape[0] * self.episodes * self.horizon  # every episode runs H steps
        if batch.steps is not None:  # episodes can end early: the steps that really happened
            samples = batch.steps
        return Estimate(J=J, DJ=DJ, HJ=HJ, samples=samples, J_se=J_se, F=F, DJ_episodes=episodes)
