"""Regular grids on the probability simplex (weights, preference vectors, generative points).

Weights are generated, never parsed from text (docs/methods.md §14: the reference toolbox lost leading
zeros in a weight file and read its 3-objective weights as zeros).
"""

from __future__ import annotations

import numpy as np


def simplex_grid(q: int, divisions: int) -> np.ndarray:
    """All points of the simplex in ``R^q`` whose coordinates are multiples of ``1/divisions``.

    Returns an array ``(C(divisions + q - 1, q - 1), q)`` of non-negative rows summing to 1, in
    lexicographic order of the integer compositions (first coordinate increasing).
    ``simplex_grid(2, 1000)`` is the 2-objective weight grid ``0:0.001:1`` of docs/methods.md §10 and
    ``simplex_grid(3, 100)`` the 3-objective grid of step 0.01 (5151 points).
    """
    if q < 1:
        raise ValueError(f"simplex dimension q must be >= 1, got {q}")
    if divisions < 1:
        raise ValueError(f"simplex divisions must be >= 1, got {divisions}")
    rows = _compositions(q, divisions)
    w = np.asarray(rows, dtype=float) / divisions
    # exact sums: put the rounding remainder on the last coordinate
    w[:, -1] = 1.0 - w[:, :-1].sum(axis=1)
    w[:, -1] = np.maximum(w[:, -1], 0.0)
    return w


def barycentric(t: np.ndarray) -> np.ndarray:
    """``λ[N, b + 1] = (1 − Σ_l t_l, t_1, …, t_b)``: the barycentric coordinates of points
    ``t[N, b]`` of the generative simplex with vertices ``v_0 = 0``, ``v_l = e_l`` (PMGA's
    parameter space, docs/methods.md §9)."""
    t = np.asarray(t, dtype=float)
    return np.column_stack([1.0 - t.sum(axis=1), t])


def _compositions(q: int, n: int) -> list[tuple[int, ...]]:
    """Integer vectors of length ``q`` with non-negative entries summing to ``n``."""
    if q == 1:
        return [(n,)]
    out: list[tuple[int, ...]] = []
    for first in range(n + 1):
        out.extend((first, *rest) for rest in _compositions(q - 1, n - first))
    return out


def warm_start_tree(q: int, divisions: int, root: int) -> np.ndarray:
    """Parents of the points of ``simplex_grid(q, divisions)`` in a tree rooted at the vertex
    ``e_root``: each point's parent is its grid neighbour one step closer to the vertex, the unit
    moved to ``root`` from the largest other coordinate (the lowest index among ties), so a
    point at ``k`` steps from the vertex has ``k`` ancestors. Returns ``parents[n]`` (−1 at the
    vertex), the warm starts of RA's chains (docs/methods.md §6)."""
    if not 0 <= root < q:
        raise ValueError(f"root must be an objective 1 to {q}, got {root + 1}")
    rows = _compositions(q, divisions)
    where = {c: i for i, c in enumerate(rows)}
    parents = np.full(len(rows), -1, dtype=int)
    for i, c in enumerate(rows):
        if c[root] == divisions:
            continue
        others = [c[j] if j != root else -1 for j in range(q)]
        j = int(np.argmax(others))
        up = list(c)
        up[root] += 1
        up[j] -= 1
        parents[i] = where[tuple(up)]
    return parents
