"""Shared helpers for the tests: central finite differences."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np


def central_diff(f: Callable[[np.ndarray], np.ndarray], theta: np.ndarray, h: float) -> np.ndarray:
    """Central differences of ``f(theta[P, d]) -> X[P, ...]``, stacked on a new last axis ``d``."""
    cols = []
    for m in range(theta.shape[1]):
        e = np.zeros(theta.shape[1])
        e[m] = h
        cols.append((f(theta + e) - f(theta - e)) / (2.0 * h))
    return np.stack(cols, axis=-1)
