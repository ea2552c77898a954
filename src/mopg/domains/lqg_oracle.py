"""The LQG's exact oracle and its policy (docs/methods.md §1): the closed forms of
:class:`~mopg.domains.lqg.LQG` behind the oracle interface of :mod:`mopg.oracles`."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Literal

import numpy as np

from mopg.domains.lqg import LQG, Structure
from mopg.oracles import Estimate
from mopg.policies import LinearGaussianPolicy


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
    #: return the Fisher information with the gradients (``Estimate.F``) ...
    fisher: bool = False
    #: ... of the policy under the discounted state distribution (``LQG.discounted_fisher``, the
    #: natural gradient of the infinite-horizon J) or of an ``H``-step trajectory (``LQG.fisher``,
    #: what eNAC estimates)
    fisher_kind: Literal["discounted", "trajectory"] = "discounted"

    @property
    def n_obj(self) -> int:
        return self.domain.q

    @property
    def dim(self) -> int:
        return self.domain.q if self.structure == "diagonal" else self.domain.q**2

    def replace(self, **changes: object) -> ExactLQGOracle:
        """A copy with some options changed (e.g. ``fisher=True``)."""
        return dataclasses.replace(self, **changes)

    def __call__(
        self, theta: np.ndarray, *, order: int = 1, rng: np.random.Generator | None = None
    ) -> Estimate:
        del rng
        theta = np.atleast_2d(theta)
        J, DJ, HJ = self.domain.exact(theta, self.structure, order=order)
        F = None
        if order >= 1 and self.fisher:
            if self.fisher_kind == "discounted":
                F = self.domain.discounted_fisher(theta, self.structure)
            else:
                F = self.domain.fisher(theta, self.structure)
        return Estimate(J=J, DJ=DJ, HJ=HJ, samples=0, F=F)
