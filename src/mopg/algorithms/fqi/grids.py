"""Release, storage and weight grids of the fitted-Q baselines, and the candidate releases ``A(s)``.

See :mod:`mopg.algorithms.fqi` ("Data", the candidate releases).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from mopg.algorithms.sdp import default_weights
from mopg.domains.reservoir import Reservoir


def make_release_grid(step: float = 10.0, high: float = 160.0) -> np.ndarray:
    """The discrete releases ``0, step, …, high`` (both ends included when ``high/step`` is whole)."""
    if not (step > 0 and math.isfinite(step)):
        raise ValueError(f"release step must be a positive number, got {step!r}")
    if not (high >= 100.0 and math.isfinite(high)):
        raise ValueError(f"release grid maximum must be >= 100 (the storage band), got {high!r}")
    n = math.floor(high / step + 1e-9) + 1
    return np.arange(n) * float(step)


def make_storage_grid(step: float = 0.5, high: float = 200.0) -> np.ndarray:
    """Storages ``0, step, …, high`` on which greedy releases are tabulated."""
    if not (step > 0 and math.isfinite(step)):
        raise ValueError(f"storage step must be a positive number, got {step!r}")
    if not (high > 0 and math.isfinite(high)):
        raise ValueError(f"storage grid maximum must be positive, got {high!r}")
    n = math.floor(high / step + 1e-9) + 1
    return np.arange(n) * float(step)


def weight_grid(q: int, divisions: int | None = None) -> np.ndarray:
    """The weights of the SDP reference (docs/methods.md §10): ``simplex_grid(2, 10)``, ``(3, 6)``.

    The same grid as :func:`mopg.algorithms.sdp.default_weights` (default divisions
    :data:`mopg.algorithms.sdp.WEIGHT_DIVISIONS`).
    """
    return default_weights(q, divisions)


def _check_release_grid(grid: Any) -> np.ndarray:
    g = np.asarray(grid, dtype=float)
    if g.ndim != 1 or g.size < 2:
        raise ValueError(f"release_grid must be a 1-D array of >= 2 releases, got shape {g.shape}")
    if not np.all(np.isfinite(g)) or g[0] < 0.0 or np.any(np.diff(g) <= 0):
        raise ValueError("release_grid must be finite, non-negative and strictly increasing")
    return g


def _candidates(domain: Reservoir, s: np.ndarray, grid: np.ndarray) -> tuple[np.ndarray, ...]:
    """The candidate releases ``A(s)`` at storages ``s[m]``, left-aligned: ``(values[m, K], n[m])``.

    ``A(s)`` = the admissible bounds ``a_lo = max(s − 100, 0)`` and ``a_hi = s`` together with the
    grid releases between them, sorted and without duplicates (a bound is added only when it is not
    a grid point); row ``i`` holds its ``n[i]`` candidates in ``values[i, :n[i]]`` (the rest is
    padding), ``K = len(grid) + 2``. ``A(s)`` is never empty (``a_lo <= a_hi``).
    """
    a_lo = np.maximum(s - domain.s_min_rel, 0.0)
    a_hi = s
    n_g = grid.size
    lo = np.searchsorted(grid, a_lo, side="left")  # first grid point >= a_lo
    hi = np.searchsorted(grid, a_hi, side="right")  # one past the last grid point <= a_hi
    count = np.maximum(hi - lo, 0)
    first = grid[np.minimum(lo, n_g - 1)]
    last = grid[np.clip(hi - 1, 0, n_g - 1)]
    add_lo = (count == 0) | (a_lo < first)
    add_hi = (a_hi > a_lo) & ((count == 0) | (a_hi > last))
    n = add_lo.astype(np.int64) + count + add_hi
    k = np.arange(n_g + 2)[None, :]
    j = k - add_lo[:, None]  # position inside the grid block
    values = np.where(
        k < add_lo[:, None],
        a_lo[:, None],
        np.where(j < count[:, None], grid[np.clip(lo[:, None] + j, 0, n_g - 1)], a_hi[:, None]),
    )
    return values, n
