"""Compiled per-step G(PO)MDP accumulation of :func:`mopg.estimators.rollout`'s fast path (numba).

One call per step does what the numpy loop did with a squared copy of the cumulative scores, two
episode-major copies, an ``einsum``, a ``sum``, the baseline's safe ratio and, for the
per-episode terms of the statistical stopping rule, ``q`` passes over a ``[P, d, N]`` temporary.
The sums over the episodes are accumulated in episode order, one product at a time and without
fused multiply-adds, as ``einsum`` and ``sum`` accumulate along an outer axis, so every number
is the same bit for bit (``tests/test_estimators.py``).
"""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True, nogil=True)
def gpomdp_step(
    C: np.ndarray, r: np.ndarray, g_online: np.ndarray, g_episodes: np.ndarray, episodes: bool
) -> None:
    """Add step ``t``'s G(PO)MDP terms (docs/methods.md §4) in place.

    ``C[P, d, N]``: the cumulative scores up to ``t``; ``r[P, q, N]``: the weighted rewards
    ``ω_t r_t``. With the time-wise optimal baseline ``b[p, i, k] = Σ_n C²_k r_i / Σ_n C²_k``
    (0 where ``Σ_n C²_k = 0``), ``g_online[p, i, k] += Σ_n C_k r_i − (Σ_n C_k) b`` and, with
    ``episodes``, ``g_episodes[p, i, k, n] += C_k (r_i − b)`` (``[P, q, d, N]``).
    """
    P, d, N = C.shape
    q = r.shape[1]
    A = np.empty((q, 2 * d))  # Σ_n C_k r_i, then Σ_n C_k² r_i
    S = np.empty(2 * d)  # Σ_n C_k, then Σ_n C_k²
    b = np.empty((q, d))
    for p in range(P):
        A[:] = 0.0
        S[:] = 0.0
        for n in range(N):
            for k in range(d):
                c = C[p, k, n]
                c2 = c * c
                S[k] = S[k] + c
                S[d + k] = S[d + k] + c2
                for i in range(q):
                    ri = r[p, i, n]
                    A[i, k] = A[i, k] + c * ri
                    A[i, d + k] = A[i, d + k] + c2 * ri
        for i in range(q):
            for k in range(d):
                den = S[d + k]
                bik = A[i, d + k] / den if den > 0.0 else 0.0
                b[i, k] = bik
                g_online[p, i, k] = g_online[p, i, k] + (A[i, k] - S[k] * bik)
        if episodes:
            for i in range(q):
                for k in range(d):
                    bik = b[i, k]
                    row, cr, rr = g_episodes[p, i, k], C[p, k], r[p, i]
                    for n in range(N):
                        row[n] = row[n] + cr[n] * (rr[n] - bik)
