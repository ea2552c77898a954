"""Slow, obviously-correct twins of :mod:`mopg.metrics` (docs/methods.md §12), used only by the tests.

Everything here is plain Python loops over the definitions; no cleverness, no moocore.
Returns are maximised; a front is a sequence of ``n`` points of length ``q``.
"""

from __future__ import annotations

import itertools
import math

import numpy as np


def _rows(J) -> list[tuple[float, ...]]:
    return [tuple(float(v) for v in row) for row in np.asarray(J, dtype=float)]


def dominates(a, b) -> bool:
    """``a`` Pareto-dominates ``b`` under maximisation: ``a >= b`` everywhere, ``>`` somewhere."""
    return all(x >= y for x, y in zip(a, b, strict=True)) and any(
        x > y for x, y in zip(a, b, strict=True)
    )


def slow_nondominated_mask(J) -> np.ndarray:
    """Double loop: row i is kept iff no row dominates it and no earlier row equals it."""
    rows = _rows(J)
    mask = []
    for i, a in enumerate(rows):
        keep = True
        for j, b in enumerate(rows):
            if j != i and dominates(b, a):
                keep = False
            if j < i and b == a:
                keep = False
        mask.append(keep)
    return np.array(mask, dtype=bool)


def slow_loss(front, reference, weights) -> float:
    """Loop over weights of the Castelletti loss (docs/methods.md §12)."""
    F_hat = _rows(front)
    F_star = _rows(reference)
    q = len(F_star[0])
    hi = [max(p[k] for p in F_star) for k in range(q)]
    lo = [min(p[k] for p in F_star) for k in range(q)]
    terms = []
    for w in _rows(weights):
        best_ref = max(sum(wk * pk for wk, pk in zip(w, p, strict=True)) for p in F_star)
        best_hat = max(sum(wk * pk for wk, pk in zip(w, p, strict=True)) for p in F_hat)
        denom = sum(w[k] * (hi[k] - lo[k]) for k in range(q))
        terms.append((best_ref - best_hat) / denom)
    return sum(terms) / len(terms)


def _normalised_clipped(front, utopia, antiutopia) -> list[tuple[float, ...]]:
    u = [float(v) for v in utopia]
    au = [float(v) for v in antiutopia]
    out = []
    for p in _rows(front):
        out.append(
            tuple(min(1.0, max(0.0, (x - a) / (b - a))) for x, a, b in zip(p, au, u, strict=True))
        )
    return out


def slow_hypervolume(front, *, utopia, antiutopia) -> float:
    """Exact hypervolume by grid-cell decomposition (any ``q``; cost ``O(n^(q+1))``).

    Normalise ``(J − p_AU)/(p_U − p_AU)``, clip to ``[0, 1]``, then cut ``[0, 1]^q`` along
    every distinct point coordinate. Each grid cell is either entirely inside or entirely
    outside the dominated region ``∪_i [0, x_i]``; it is inside iff its upper corner is
    ``<=`` some point component-wise. Sum the volumes of the inside cells.
    """
    pts = _normalised_clipped(front, utopia, antiutopia)
    if not pts:
        return 0.0
    q = len(pts[0])
    axes = [sorted({0.0} | {p[k] for p in pts}) for k in range(q)]
    total = 0.0
    for cell in itertools.product(*(range(1, len(ax)) for ax in axes)):
        upper = [axes[k][c] for k, c in enumerate(cell)]
        if any(all(u <= p[k] for k, u in enumerate(upper)) for p in pts):
            vol = 1.0
            for k, c in enumerate(cell):
                vol *= axes[k][c] - axes[k][c - 1]
            total += vol
    return total


def slow_hypervolume_inclusion_exclusion(front, *, utopia, antiutopia) -> float:
    """Exact hypervolume by inclusion–exclusion over all non-empty subsets (small ``n`` only).

    After normalisation and clipping each point ``x`` dominates the box ``[0, x]``; the boxes
    of a subset ``S`` intersect in ``[0, min_{i∈S} x_i]``, so
    ``HV = Σ_{S≠∅} (−1)^{|S|+1} Π_k min_{i∈S} x_ik``.
    """
    pts = _normalised_clipped(front, utopia, antiutopia)
    total = 0.0
    for r in range(1, len(pts) + 1):
        sign = 1.0 if r % 2 == 1 else -1.0
        for subset in itertools.combinations(pts, r):
            total += sign * math.prod(min(coords) for coords in zip(*subset, strict=True))
    return total


def slow_igd(front, reference) -> float:
    """Mean over reference points of the Euclidean distance to the nearest front point."""
    F = _rows(front)
    R = _rows(reference)
    return sum(min(math.dist(r, a) for a in F) for r in R) / len(R)
