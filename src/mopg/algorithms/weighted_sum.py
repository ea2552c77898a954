"""Exact weighted-sum reference front of the LQG (docs/methods.md §10)."""

from __future__ import annotations

import time

import numpy as np

from mopg.domains.lqg import LQG
from mopg.results import Result


def weighted_sum(domain: LQG, *, divisions: int | None = None) -> Result:
    """One Riccati-optimal diagonal gain per weight of the simplex grid, evaluated exactly.

    The solutions are *all* weighted-sum optima (no filtering: on the LQG's strictly convex front
    each is Pareto-optimal); ``extra['weights']`` holds the grid, which the loss of docs/methods.md §12 uses.
    """
    t0 = time.perf_counter()
    w, k, J = domain.weighted_sum_front(divisions)
    return Result(
        algorithm="ws",
        theta=k,
        J=J,
        iterations=0,
        samples=0,
        wall_seconds=time.perf_counter() - t0,
        extra={"weights": w, "structure": "diagonal"},
    )


def reference_front(domain: LQG) -> tuple[np.ndarray, np.ndarray]:
    """``(weights, J)`` of the default weighted-sum reference front of an LQG domain."""
    w, _, J = domain.weighted_sum_front()
    return w, J
