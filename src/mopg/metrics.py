"""Quality indicators for Pareto-front approximations (docs/methods.md §12).

Conventions: returns are **maximised** everywhere (rewards are ≤ 0), and a front is
an array ``J`` of shape ``(n, q)`` — one row per solution, one column per objective.

Public functions
----------------
- :func:`nondominated_mask`, :func:`nondominated` — Pareto filtering (maximisation).
- :func:`loss` — the Castelletti et al. (2012) weighted loss of docs/methods.md §12.
- :func:`hypervolume` — exact hypervolume in the ``[p_AU, p_U]`` box normalised to ``[0, 1]^q``.
- :func:`hypervolume_ref` — hypervolume in raw units from a reference point alone (pymoo's and
  MORL-Baselines' ``ref_point`` convention).
- :func:`sparsity`, :func:`expected_utility` — MORL-Baselines' front sparsity and expected
  utility of linear preferences.
- :func:`igd` — inverted generational distance to a reference front.
- :func:`check_weights` — validation of a weight matrix (shared with the algorithms).

Every function validates its inputs at entry and raises :class:`ValueError` with a one-line
message naming the problem (wrong dimensionality, mismatched ``q``, non-finite values, bad
weights, ...).
"""

from __future__ import annotations

import moocore
import numpy as np
from numpy.typing import ArrayLike

__all__ = [
    "check_weights",
    "expected_utility",
    "hypervolume",
    "hypervolume_ref",
    "igd",
    "loss",
    "nondominated",
    "nondominated_mask",
    "sparsity",
]

#: Absolute tolerance on ``|sum(w) - 1|`` for a row of the weight matrix of :func:`loss`.
WEIGHT_SUM_ATOL = 1e-9

#: Upper bound on the number of float64 entries of one ``(chunk, n)`` block of scalarised
#: values in :func:`loss` (2**22 entries = 32 MiB per block; at most two blocks are alive).
_LOSS_BLOCK_ENTRIES = 2**22


# --------------------------------------------------------------------------------------------
# validation helpers
# --------------------------------------------------------------------------------------------
def _as_front(J: ArrayLike, name: str, *, allow_empty: bool) -> np.ndarray:
    """Return ``J`` as a float64 ``(n, q)`` array, or raise a one-line ValueError."""
    try:
        arr = np.asarray(J, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be a numeric array of shape (n, q): {exc}") from None
    if arr.ndim != 2:
        raise ValueError(f"{name} must be 2-D of shape (n, q), got shape {arr.shape}")
    if arr.shape[1] < 1:
        raise ValueError(f"{name} must have at least one objective column, got shape {arr.shape}")
    if not allow_empty and arr.shape[0] == 0:
        raise ValueError(f"{name} must contain at least one point, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} contains non-finite values (NaN or inf)")
    return arr


def _as_point(p: ArrayLike, name: str, q: int) -> np.ndarray:
    """Return ``p`` as a finite float64 vector of length ``q``, or raise a one-line ValueError."""
    try:
        arr = np.asarray(p, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be a numeric vector of length {q}: {exc}") from None
    if arr.shape != (q,):
        raise ValueError(f"{name} must have shape ({q},), got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} contains non-finite values (NaN or inf)")
    return arr


def _same_q(a: np.ndarray, a_name: str, b: np.ndarray, b_name: str) -> None:
    if a.shape[1] != b.shape[1]:
        raise ValueError(f"{a_name} has q={a.shape[1]} objectives but {b_name} has q={b.shape[1]}")


# --------------------------------------------------------------------------------------------
# Pareto filtering
# --------------------------------------------------------------------------------------------
def nondominated_mask(J: ArrayLike) -> np.ndarray:
    """Boolean mask of the non-dominated rows of ``J`` under **maximisation** (docs/methods.md §12).

    Row ``i`` is dominated if some row ``j`` is ``>=`` in every objective and ``>`` in at least
    one. Exact duplicates are handled explicitly: of several identical non-dominated rows only
    the **first** copy is kept (``True``); the later copies are ``False``. Uses
    ``moocore.is_nondominated(..., maximise=True)``. An empty ``(0, q)`` input gives an empty
    mask.
    """
    arr = _as_front(J, "J", allow_empty=True)
    n = arr.shape[0]
    if n == 0:
        return np.zeros(0, dtype=bool)
    # weakly non-dominated rows (all copies of a non-dominated duplicate are True) ...
    weak = np.asarray(moocore.is_nondominated(arr, maximise=True, keep_weakly=True), dtype=bool)
    # ... intersected with "first occurrence of this exact row" (0.0 and -0.0 compare equal).
    first = np.zeros(n, dtype=bool)
    _, first_idx = np.unique(arr, axis=0, return_index=True)
    first[first_idx] = True
    return weak & first


def nondominated(J: ArrayLike) -> np.ndarray:
    """The non-dominated rows of ``J`` (maximisation, first copy of duplicates), in input order.

    Equivalent to ``np.asarray(J, float)[nondominated_mask(J)]`` (docs/methods.md §12).
    """
    arr = _as_front(J, "J", allow_empty=True)
    return arr[nondominated_mask(arr)]


# --------------------------------------------------------------------------------------------
# Castelletti loss
# --------------------------------------------------------------------------------------------
def check_weights(weights: ArrayLike, q: int, *, normalise: bool = False) -> np.ndarray:
    """``weights`` as a float64 ``(n, q)`` array of non-negative rows, or a one-line ValueError.

    The rows must be finite and non-negative, and sum to 1 (within :data:`WEIGHT_SUM_ATOL`);
    with ``normalise=True`` they need only a positive sum and are returned divided by it
    (``W / W.sum(axis=1, keepdims=True)``). The one weight check of :func:`loss`, the SDP front
    and the fitted-Q baselines.
    """
    W = _as_front(weights, "weights", allow_empty=False)
    if W.shape[1] != q:
        raise ValueError(
            f"weights must have q={q} columns (one per objective), got shape {W.shape}"
        )
    if np.any(W < 0):
        raise ValueError("weights must be non-negative (some entries are < 0)")
    sums = W.sum(axis=1)
    if normalise:
        if np.any(sums <= 0):
            i = int(np.flatnonzero(sums <= 0)[0])
            raise ValueError(
                f"weight rows must have a positive sum (row {i} sums to {float(sums[i])!r})"
            )
        return W / W.sum(axis=1, keepdims=True)
    bad = np.abs(sums - 1.0) > WEIGHT_SUM_ATOL
    if np.any(bad):
        i = int(np.flatnonzero(bad)[0])
        raise ValueError(f"weight rows must sum to 1 (row {i} sums to {float(sums[i])!r})")
    return W


def loss(front: ArrayLike, reference: ArrayLike, weights: ArrayLike) -> float:
    """Castelletti et al. (2012) loss of ``front`` against ``reference`` (docs/methods.md §12).

    ``L(F̂) = (1/|W|) Σ_w [max_{J∈F*} wᵀJ − max_{J∈F̂} wᵀJ] / wᵀ(max F* − min F*)``

    with ``F̂ = front`` ``(n, q)``, ``F* = reference`` ``(m, q)``, ``W = weights`` ``(|W|, q)``
    (rows non-negative and summing to 1), and ``max F*`` / ``min F*`` taken per objective over
    the reference. Returns are maximised, so the loss is 0 for ``F̂ = F*``, positive when the
    approximation is worse, and **negative** (reported as such) when the approximation beats the
    reference for some weights. Vectorised as ``(|W|, n)`` matrix products, chunked over ``W``
    so the scratch memory stays well below 200 MB.

    Raises ValueError on bad shapes, non-finite values, invalid weights, or a zero normaliser
    ``wᵀ(max F* − min F*)`` (e.g. a single-point reference, or a weight that only loads on
    objectives with zero range in the reference).
    """
    F_hat = _as_front(front, "front", allow_empty=False)
    F_star = _as_front(reference, "reference", allow_empty=False)
    _same_q(F_hat, "front", F_star, "reference")
    W = check_weights(weights, F_star.shape[1])

    span = F_star.max(axis=0) - F_star.min(axis=0)  # (q,)
    denom = W @ span  # (|W|,)
    if np.any(denom <= 0):
        i = int(np.flatnonzero(denom <= 0)[0])
        raise ValueError(
            f"loss normaliser wᵀ(max F* − min F*) is zero for weight row {i} "
            "(reference has zero range on the weighted objectives)"
        )

    chunk = max(1, _LOSS_BLOCK_ENTRIES // max(F_hat.shape[0], F_star.shape[0]))
    total = 0.0
    for start in range(0, W.shape[0], chunk):
        Wc = W[start : start + chunk]
        best_ref = (Wc @ F_star.T).max(axis=1)  # (chunk,)
        best_hat = (Wc @ F_hat.T).max(axis=1)  # (chunk,)
        total += float(np.sum((best_ref - best_hat) / denom[start : start + chunk]))
    return total / W.shape[0]


# --------------------------------------------------------------------------------------------
# Hypervolume
# --------------------------------------------------------------------------------------------
#: Beyond this many objectives :func:`hypervolume` approximates by default (exact cost explodes).
EXACT_HV_MAX_Q = 5


def hypervolume(
    front: ArrayLike, *, utopia: ArrayLike, antiutopia: ArrayLike, exact: bool | None = None
) -> float:
    """Hypervolume of ``front`` in the normalised ``[p_AU, p_U]`` box (docs/methods.md §12).

    ``exact=None`` computes it exactly for ``q <= EXACT_HV_MAX_Q`` and otherwise with moocore's
    deterministic approximation ``hv_approx(method="Rphi-FWE+")``; ``True`` / ``False`` force one.

    Each point is mapped to ``(J − p_AU) / (p_U − p_AU)`` so that the box ``[p_AU, p_U]``
    becomes ``[0, 1]^q``; the normalised points are then **clipped** to ``[0, 1]``: a point
    beyond the utopia (in any objective) is counted as lying at the utopia there, and a point
    worse than (or equal to) the antiutopia in any objective contributes nothing. The value is
    the volume (maximisation, reference point ``0`` = the antiutopia) dominated by the clipped
    points, computed exactly by ``moocore.hypervolume(pts, ref=np.zeros(q), maximise=True)``;
    it lies in ``[0, 1]`` (a single point at the utopia gives 1.0). An empty front, or one with
    no point strictly better than the antiutopia in every objective, gives 0.0.

    ``utopia`` and ``antiutopia`` are length-``q`` vectors with ``utopia > antiutopia``
    component-wise (reward form, e.g. LQG 2-obj ``(−150, −150)`` / ``(−310, −310)``).
    """
    F = _as_front(front, "front", allow_empty=True)
    q = F.shape[1]
    p_u = _as_point(utopia, "utopia", q)
    p_au = _as_point(antiutopia, "antiutopia", q)
    if np.any(p_u <= p_au):
        raise ValueError("utopia must be strictly greater than antiutopia in every objective")
    return unit_box_hypervolume((F - p_au) / (p_u - p_au), exact=exact)


def unit_box_hypervolume(z: np.ndarray, *, exact: bool | None = None) -> float:
    """The kernel of :func:`hypervolume`: the volume dominated by points ``z[n, q]`` already
    mapped to box coordinates (antiutopia ``0``, utopia ``1``), clipped to ``[0, 1]^q``; points
    with a coordinate ``<= 0`` add nothing. ``exact`` as in :func:`hypervolume`. No input
    checks: the callers have made ``z`` (also PMGA's hypervolume indicator, which calls it
    many times per step)."""
    q = z.shape[1]
    pts = np.clip(z, 0.0, 1.0)
    pts = pts[np.all(pts > 0.0, axis=1)]  # points on/below the antiutopia add no volume
    if pts.shape[0] == 0:
        return 0.0
    if exact is None:
        exact = q <= EXACT_HV_MAX_Q
    if not exact:
        return float(moocore.hv_approx(pts, ref=np.zeros(q), maximise=True, method="Rphi-FWE+"))
    return float(moocore.hypervolume(pts, ref=np.zeros(q), maximise=True))


def hypervolume_ref(front: ArrayLike, ref_point: ArrayLike, *, exact: bool | None = None) -> float:
    """Hypervolume of ``front`` in raw units w.r.t. ``ref_point`` alone (docs/methods.md §12).

    The volume (maximisation) of the region dominated by the front and dominating
    ``ref_point``: the definition of pymoo's ``HV(ref_point)`` and MORL-Baselines'
    ``hypervolume(ref_point, points)`` (there with the signs flipped for minimisers). Points
    that do not strictly dominate the reference point in every objective add nothing; no
    normalisation, no clipping. An empty front gives 0.0. ``exact`` as in :func:`hypervolume`.
    """
    F = _as_front(front, "front", allow_empty=True)
    q = F.shape[1]
    ref = _as_point(ref_point, "ref_point", q)
    pts = F[np.all(F > ref, axis=1)]
    if pts.shape[0] == 0:
        return 0.0
    if exact is None:
        exact = q <= EXACT_HV_MAX_Q
    if not exact:
        return float(moocore.hv_approx(pts, ref=ref, maximise=True, method="Rphi-FWE+"))
    return float(moocore.hypervolume(pts, ref=ref, maximise=True))


def sparsity(front: ArrayLike) -> float:
    """MORL-Baselines' sparsity of a front (lower is denser; docs/methods.md §12):
    ``(1/(n − 1)) Σ_j Σ_i (P_j[i+1] − P_j[i])²`` over each objective ``j`` sorted, raw units.
    0.0 for fewer than two points."""
    F = _as_front(front, "front", allow_empty=True)
    if F.shape[0] < 2:
        return 0.0
    gaps = np.diff(np.sort(F, axis=0), axis=0)
    return float((gaps**2).sum() / (F.shape[0] - 1))


def expected_utility(front: ArrayLike, weights: ArrayLike) -> float:
    """Expected utility of linear preferences (MORL-Baselines; docs/methods.md §12):
    ``(1/|W|) Σ_w max_{J∈F} wᵀJ`` over the rows of ``weights`` (non-negative, summing to 1),
    raw units, higher is better."""
    F = _as_front(front, "front", allow_empty=False)
    W = check_weights(weights, F.shape[1])
    return float((W @ F.T).max(axis=1).mean())


# --------------------------------------------------------------------------------------------
# IGD
# --------------------------------------------------------------------------------------------
def igd(front: ArrayLike, reference: ArrayLike) -> float:
    """Inverted generational distance of ``front`` to ``reference`` (docs/methods.md §12).

    ``IGD(F̂, F*) = (1/|F*|) Σ_{r∈F*} min_{a∈F̂} ‖r − a‖₂`` — the mean, over the **reference**
    points, of the Euclidean distance to the nearest front point (exponent 1, no
    normalisation of the objectives). Computed by ``moocore.igd(front, ref=reference,
    maximise=True)``: moocore's first argument is the approximation and ``ref`` the reference
    set (checked by hand: ``igd([[0, 0]], ref=[[3, 4], [0, 1]]) = (5 + 1)/2 = 3``, whereas the
    swapped call gives 1). ``maximise`` does not change plain IGD (it is a pure distance) but
    is passed for consistency. Lower is better; 0 iff every reference point is in the front.
    Both sets must be non-empty.
    """
    F = _as_front(front, "front", allow_empty=False)
    R = _as_front(reference, "reference", allow_empty=False)
    _same_q(F, "front", R, "reference")
    return float(moocore.igd(F, ref=R, maximise=True))
