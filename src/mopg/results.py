"""The one result record every algorithm returns (docs/methods.md §8)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np


@dataclass(frozen=True)
class Result:
    """Solutions ``theta[n, d]`` with their returns ``J[n, q]`` plus the counters of docs/methods.md §8.

    ``iterations`` counts gradient evaluations at one θ, ``samples`` the environment steps used for
    learning (0 in the exact setting). ``history`` holds one small dict per iteration;
    ``extra`` anything algorithm-specific (e.g. the weights of a weighted-sum front).
    """

    algorithm: str
    theta: np.ndarray
    J: np.ndarray
    iterations: int = 0
    samples: int = 0
    wall_seconds: float = 0.0
    history: tuple[dict[str, Any], ...] = ()
    extra: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.theta.ndim != 2 or self.J.ndim != 2 or len(self.theta) != len(self.J):
            raise ValueError(
                f"Result needs theta[n, d] and J[n, q] with the same n, got {self.theta.shape} "
                f"and {self.J.shape}"
            )

    @property
    def n_solutions(self) -> int:
        return len(self.J)
