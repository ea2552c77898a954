"""The two-target toy domain of the tests that register a domain of their own
(tests/test_domain_interface.py, tests/test_bindings.py).

Two objectives ``r_i = −‖a − c_i‖²`` of a one-step episode with a Gaussian action
``a ~ N(θ, σ² I)`` (two actions on a constant bias feature), ``c_1 = (0, 0)``, ``c_2 = (1, 1)``.
Closed forms: ``J_i = −‖θ − c_i‖² − 2σ²``, ``∇J_i = −2 (θ − c_i)``, ``∇²J_i = −2 I``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from mopg.domains import DomainBase
from mopg.oracles import Estimate
from mopg.policies import LinearGaussianPolicy

C = np.array([[0.0, 0.0], [1.0, 1.0]])


@dataclass(frozen=True)
class TargetsExact:
    """The closed forms of :class:`Targets` behind the oracle interface."""

    sigma: float
    structure: str = "mean"
    n_obj: int = 2
    dim: int = 2

    def __call__(self, theta: np.ndarray, *, order: int = 1, rng: Any = None) -> Estimate:
        theta = np.atleast_2d(theta)
        diff = theta[:, None, :] - C[None]  # (P, q, d)
        J = -(diff**2).sum(-1) - 2 * self.sigma**2
        DJ = -2.0 * diff if order >= 1 else None
        HJ = np.broadcast_to(-2.0 * np.eye(2), (len(theta), 2, 2, 2)).copy() if order >= 2 else None
        return Estimate(J=J, DJ=DJ, HJ=HJ, samples=0)


@dataclass(frozen=True)
class Targets(DomainBase):
    """The simulator (no closed forms declared: subclasses add them)."""

    sigma: float = 0.5
    name: str = field(default="targets", compare=False)

    n_obj = 2
    discount = 1.0
    averaged = False
    horizon = 1
    utopia = np.array([-0.4, -0.4])
    antiutopia = np.array([-3.0, -3.0])

    def options(self) -> dict[str, Any]:
        return {"sigma": self.sigma}

    def reset(self, n: int, rng: np.random.Generator) -> np.ndarray:
        return np.ones((n, 1))

    def step(self, s: np.ndarray, a: np.ndarray, rng: np.random.Generator):
        return s, -((a[:, None, :] - C[None]) ** 2).sum(-1)

    def policy(self, sigma: float | None = None) -> LinearGaussianPolicy:
        return LinearGaussianPolicy(1, 2, sigma=self.sigma if sigma is None else sigma)
