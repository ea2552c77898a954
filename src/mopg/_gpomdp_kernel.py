"""Compiled per-step G(PO)MDP accumulation of :func:`mopg.estimators.rollout`'s fast path (numba).

One call per step does what the numpy loop did with a squared copy of the cumulative scores, two
episode-major copies, an ``einsum``, a ``sum``, the baseline's safe ratio and, for the
per-episode terms of the statistical stopping rule, ``q`` passes over a ``[P, d, N]`` temporary.
The sums over the episodes are accumulated in episode order, one product at a time and without
fused multiply-adds, as ``einsum`` and ``sum`` accumulate along an outer axis, so every number
is the same bit for bit (``tests/test_estimators.py``). That holds where numpy's ``einsum``
does not fuse its multiply-adds either, as on x86-64 builds; on aarch64 its inner loops use
fused multiply-adds, so there the two would differ in the last bits (and the bit-for-bit test
against the generic loop, which uses ``einsum``, would fail).
"""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(nogil=True, error_model="numpy")
def gpomdp_step(
    C: np.ndarray, r: np.ndarray, g_online: np.ndarray, g_episodes: np.ndarray, episodes: bool
) -> None:
    """Add step ``t``'s G(PO)MDP terms (docs/methods.md §4) in place.

    ``C[P, d, N]``: the cumulative scores up to ``t``; ``r[P, q, N]``: the weighted rewards
    ``ω_t r_t``. With the time-wise optimal baseline ``b[p, i, k] = Σ_n C²_k r_i / Σ_n C²_k``
    (0 where ``Σ_n C²_k = 0``), ``g_online[p, i, k] += Σ_n C_k r_i − (Σ_n C_k) b`` and, with
    ``episodes``, ``g_episodes[p, n, i, k] += C_k (r_i − b)`` (``[P, N, q, d]``, the layout of
    ``Batch.gpomdp_episodes``).
    """
    P, d, N = C.shape
    q = r.shape[1]
    A1, A2 = np.empty((q, d)), np.empty((q, d))  # Σ_n C_k r_i and Σ_n C_k² r_i
    S1, S2 = np.empty(d), np.empty(d)  # Σ_n C_k and Σ_n C_k²
    ct, c2, b = np.empty((N, d)), np.empty(d), np.empty((q, d))
    for p in range(P):
        A1[:] = 0.0
        A2[:] = 0.0
        S1[:] = 0.0
        S2[:] = 0.0
        for k in range(d):  # episode-major, so that the loops over k below are contiguous
            for n in range(N):
                ct[n, k] = C[p, k, n]
        for n in range(N):
            c = ct[n]
            for k in range(d):
                c2[k] = c[k] * c[k]
                S1[k] = S1[k] + c[k]
                S2[k] = S2[k] + c2[k]
            for i in range(q):
                ri, a1, a2 = r[p, i, n], A1[i], A2[i]
                for k in range(d):
                    a1[k] = a1[k] + c[k] * ri
                    a2[k] = a2[k] + c2[k] * ri
        for i in range(q):
            for k in range(d):
                den = S2[k]
                bik = A2[i, k] / den if den > 0.0 else 0.0
                b[i, k] = bik
                g_online[p, i, k] = g_online[p, i, k] + (A1[i, k] - S1[k] * bik)
        if episodes:
            for n in range(N):
                c, gn = ct[n], g_episodes[p, n]
                for i in range(q):
                    ri, gi, bi = r[p, i, n], gn[i], b[i]
                    for k in range(d):
                        gi[k] = gi[k] + c[k] * (ri - bi[k])
