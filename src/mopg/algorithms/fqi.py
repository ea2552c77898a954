"""Fitted-Q baselines on the water reservoir: FQI and MOFQI with Extra-Trees (docs/methods.md §11).

* :func:`fqi` — tree-based fitted Q-iteration (Ernst, Geurts & Wehenkel 2005), one run per weight
  ``w`` of the scalarised reward ``r_w = wᵀ(r ⊘ c)``;
* :func:`mofqi` — multi-objective FQI (Castelletti, Pianosi & Restelli 2012): one regressor
  ``Q(s, a, w)`` with the weight vector as an extra input, trained once for all weights.

Both learn from the same batch of transitions and are evaluated the same way; everything is a
deterministic function of the ``np.random.Generator`` passed in.

**Data** (:func:`collect`). ``n_samples`` transitions ``(s, a, r[q], s')`` of the reservoir's
*learning* physics (docs/methods.md §2: ``s0 ~ U(0, 160)``, raw rewards, **no penalty**),
produced by ``⌈n_samples / horizon⌉`` episodes of ``horizon`` steps advancing side by side. The
penalty of docs/methods.md §2 exists so that gradient methods with an unbounded Gaussian release
can learn; here every release the behaviour policy or the greedy policy can choose is admissible,
so the penalty would always be zero (hinge form) or a bonus unrelated to the objectives (printed
form) — it is left out.
*Behaviour policy*: at storage ``s`` the release is drawn uniformly from the candidate set
``A(s)`` = the release-grid points (default ``0, 10, …, 160``) inside the admissible interval
``[a_lo, a_hi] = [max(s − 100, 0), s]`` plus the two bounds themselves ("release the minimum",
"release everything"). Every candidate is admissible, so the applied release equals the chosen one
and no sample is wasted on a duplicate clipped action; the bounds make the empty-the-reservoir
release exact instead of rounded down to the grid (it is the flood-only optimum). The same
``A(s)`` is the action set of the greedy policies; knowing ``[a_lo, a_hi]`` is knowing the
release constraint of docs/methods.md §2, which the SDP reference uses too.

**Rewards** are stored raw and divided by a per-objective scale ``c`` before weighting,
``r_w = Σ_i w_i r_i / c_i``. ``normalisation="box"`` (default) is the width of the domain's
utopia/antiutopia box, ``c = p_U − p_AU`` (2 objectives ``(2, 2)``, 3 objectives
``(64.5, 3, 0.699)``): the normalisation of the SDP reference (``mopg.algorithms.sdp``, whose
``objective_scale(domain, "box")`` it equals), so a weight means the same trade-off for FQI,
MOFQI and SDP, and the loss weights the SDP reference returns are the matching raw-unit weights.
``"reference"`` divides by the reference code's ``(20, 20, 2, 1)`` (docs/methods.md §2),
``"none"`` uses raw units. (For 2 objectives all three only rescale ``r_w`` by a constant, to
which the trees are equivariant; for 3 objectives ``"reference"`` lets the flooding term, 30 times
wider than the hydropower one, dominate the MOFQI regression — measured in docs/fqi.md.)

**Q-iteration**: ``Q_0 = 0``, ``Q_k = regress((s, a) ↦ r_w + γ max_{a' ∈ A(s')} Q_{k−1}(s', a'))``
for ``k = 1..n_iterations``, a discounted criterion with ``γ = 0.99`` by default (the evaluation
criterion is the 100-step average, ``γ = 1``, which FQI cannot iterate to a fixed point; 0.99 has
an effective horizon of 100 steps). ``A(s)`` is the candidate set above. The
regressor is Extra-Trees (Geurts et al. 2006): scikit-learn's ``ExtraTreesRegressor`` by default,
the compiled one of "Compiled trees" below for dam3 MOFQI, with all
inputs tried at every split (``max_features=1.0``, Ernst's ``K`` = number of inputs), no bootstrap,
50 trees (30 for dam3 FQI, whose default is also 10 iterations: docs/fqi.md, "Faster dam3
FQI") and ``min_samples_leaf=50`` by default (fully grown trees fit the inflow noise; their loss
is 10–30 times larger, measured in docs/fqi.md); its ``random_state`` is drawn from the generator for every fit. Forest predictions are summed tree
by tree in a fixed order, whatever ``n_jobs`` is (scikit-learn's threaded ``predict`` adds the trees in thread-completion
order, which changes the last bits and can flip a near-tied ``max``).

**MOFQI tuples**: the paper's "10,000 samples with a dataset of 50,000 tuples" (2-obj) and
"20,000 samples / 500,000 tuples" (3-obj) are read as in Castelletti et al. (2012): a *sample* is
one simulated transition ``(s, a, r[q], s')``; MOFQI enriches the data set by pairing each sample
with several weight vectors, every pair ``(s, a, w, wᵀ(r ⊘ c), s')`` being one regression *tuple*; so
``n_tuples / n_samples`` = 5 (2-obj) and 25 (3-obj) weights per sample. Row ``i`` uses sample
``i mod n_samples`` and a weight drawn uniformly on the simplex (``tuple_weights="random"``) or
the ``i``-th point of the evaluation weight grid, cyclically (``"grid"``). The regressor input
is ``(s, a, w_1, …, w_q)`` (all ``q`` coordinates: the redundant last one lets the trees split
along an extra, oblique direction of the simplex). FQI has no tuples: each of its per-weight
regressions uses the ``n_samples`` transitions once (the simulator budget of both methods is
``n_samples``, the number reported as ``Result.samples``).

**Speed** (docs/fqi.md, "How it is computed"; no number changes): the trees are fitted one by
one as ``ExtraTreesRegressor`` would (:func:`_fit`); FQI's weights run side by side on
``n_jobs`` threads; the next states' candidate pairs are built once (:class:`_CandidateRows`);
FQI predicts each cell of the forest's thresholds once (:meth:`_Forest.cell_keys`).

**Compiled trees** (``regressor="compiled"``, the dam3 MOFQI default; docs/fqi.md, "Compiled
trees for dam3 MOFQI"): the same Extra-Trees algorithm in :mod:`mopg.algorithms._extra_trees`
(other random numbers, so other trees), with a state's candidate releases descending each tree
together. With ``regrow_period = p`` fit ``k`` grows anew only the trees ``j ≡ k (mod p)`` and
refits the leaves of all trees to the fit's targets (:func:`_q_iteration_compiled`).

**Policies and evaluation**: the greedy release of each learned ``Q`` is tabulated on a storage
grid ``0, Δ, …, s_max`` (``storage_step = Δ``); ``Result.theta[w]`` is that table (the
release at each grid storage), and the policy at storage ``s`` applies the release of the nearest
grid storage (the physics clips it to the admissible interval at ``s``). All tables are then
simulated together under the evaluation protocol of docs/methods.md §2 (``domain.evaluation()``:
``eval_episodes`` = 10,000 episodes of 100 steps, ``s0`` from the ten storages of Castelletti et
al., per-step average raw returns), with common random numbers: every weight's policy sees the
same initial storages and the same inflow sequences. ``Result.J`` holds those returns, one row per
weight (not filtered: the weights are in ``extra['weights']``).
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Literal, TypedDict

import numpy as np

from mopg.algorithms import _extra_trees as _et
from mopg.algorithms._extra_trees import _map
from mopg.algorithms.sdp import (
    WEIGHT_DIVISIONS,
    Normalisation,
    default_weights,
    objective_scale,
    simulate_returns,
)
from mopg.domains.reservoir import Reservoir
from mopg.metrics import check_weights
from mopg.results import Result

if TYPE_CHECKING:
    from typing_extensions import Unpack

__all__ = [
    "OPTION_DEFAULTS",
    "FittedQOptions",
    "Transitions",
    "collect",
    "collect_from_draws",
    "defaults",
    "evaluate_tables",
    "fqi",
    "greedy",
    "make_release_grid",
    "make_storage_grid",
    "mofqi",
    "objective_scale",
    "run",
    "weight_grid",
]

TupleWeights = Literal["random", "grid"]
Regressor = Literal["sklearn", "compiled"]

#: Rows per block when a forest predicts (bounds the scratch memory to a few tens of MB).
_PREDICT_CHUNK = 1 << 19


# --------------------------------------------------------------------------------------------
# grids
# --------------------------------------------------------------------------------------------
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


# --------------------------------------------------------------------------------------------
# data collection
# --------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Transitions:
    """A batch of ``n`` transitions: storages ``s[n]``, releases ``a[n]``, raw rewards
    ``r[n, q]``, next storages ``s_next[n]`` (the chosen release is admissible, so applied)."""

    s: np.ndarray
    a: np.ndarray
    r: np.ndarray
    s_next: np.ndarray

    def __len__(self) -> int:
        return self.s.shape[0]


def collect_from_draws(
    domain: Reservoir, s0: np.ndarray, u: np.ndarray, eps: np.ndarray, release_grid: np.ndarray
) -> Transitions:
    """Episodes side by side from given draws: ``s0[E]``, uniforms ``u[E, H]``, inflows ``eps[E, H]``.

    At step ``t`` of episode ``e`` the release is candidate number ``⌊u[e,t]·n⌋`` of the ``n``
    candidates ``A(s)`` (uniform over them, see :func:`_candidates`) and the step is
    ``domain.transition``. Rows are episode-major: row ``e·H + t``.
    """
    grid = _check_release_grid(release_grid)
    E, H = u.shape
    s = np.asarray(s0, dtype=float).reshape(E)
    S = np.empty((E, H))
    A = np.empty((E, H))
    R = np.empty((E, H, domain.q))
    S2 = np.empty((E, H))
    for t in range(H):
        values, n = _candidates(domain, s, grid)
        k = np.minimum(np.floor(u[:, t] * n).astype(np.int64), n - 1)
        a = values[np.arange(E), k]
        s_next, r = domain.transition(s[:, None], a[:, None], eps[:, t, None])
        S[:, t], A[:, t], R[:, t], S2[:, t] = s, a, r, s_next[:, 0]
        s = s_next[:, 0]
    return Transitions(S.reshape(-1), A.reshape(-1), R.reshape(E * H, -1), S2.reshape(-1))


def collect(
    domain: Reservoir,
    *,
    n_samples: int,
    horizon: int,
    release_grid: np.ndarray,
    rng: np.random.Generator,
) -> Transitions:
    """``n_samples`` transitions of the learning physics (``s0 ~ U(0, 160)``, no penalty, raw).

    Draws, in this order, ``s0[E]``, ``u[E, H]`` and ``eps[E, H]`` for ``E = ⌈n_samples/H⌉``
    episodes, runs :func:`collect_from_draws` and keeps the first ``n_samples`` rows.
    """
    if n_samples < 1 or horizon < 1:
        raise ValueError(f"n_samples and horizon must be >= 1, got {n_samples} and {horizon}")
    learn = domain.learning(penalty="none", normalise=False, horizon=int(horizon))
    E = -(-int(n_samples) // int(horizon))
    s0 = learn.reset(E, rng)[:, 0]
    u = rng.random((E, horizon))
    eps = rng.normal(learn.inflow_mean, learn.inflow_std, size=(E, horizon))
    data = collect_from_draws(learn, s0, u, eps, release_grid)
    n = int(n_samples)
    return Transitions(data.s[:n], data.a[:n], data.r[:n], data.s_next[:n])


# --------------------------------------------------------------------------------------------
# Extra-Trees: the trees of ``ExtraTreesRegressor``, fitted directly; exact, deduplicated prediction
# --------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class _TreeOptions:
    n_estimators: int
    min_samples_leaf: int
    max_features: float
    n_jobs: int
    regressor: Regressor = "sklearn"
    regrow_period: int = 1


@dataclass
class _Forest:
    """The fitted trees of one Extra-Trees regressor, with what exact deduplication needs.

    ``trees`` are those ``ExtraTreesRegressor(random_state=seed)`` builds (same seeds, same data,
    same splitter: bit for bit the same trees, ``tests/test_fqi.py`` checks it). ``groups`` fix
    the order in which predictions are summed (see :func:`_predict`). ``thresholds[f]``, built on
    first use, holds the sorted distinct split thresholds of input ``f`` over all trees.
    """

    trees: list[Any]
    groups: list[np.ndarray]
    thresholds: list[np.ndarray] | None = None

    def cell_keys(self, X: np.ndarray) -> np.ndarray | None:
        """One integer per row of ``X`` (float32), equal for two rows iff every split of every
        tree sends them the same way, or ``None`` when the key would not fit in 63 bits.

        A tree sends ``x`` left at a node on input ``f`` iff ``x_f <= t`` (the float32 value
        compared with the float64 threshold ``t``, as scikit-learn does). The number of distinct
        thresholds of input ``f`` below ``x_f`` therefore determines every such comparison, and
        the tuple of these counts (one per input) is the key.
        """
        if self.thresholds is None:
            n_in = X.shape[1]
            self.thresholds = [
                np.unique(
                    np.concatenate([t.tree_.threshold[t.tree_.feature == f] for t in self.trees])
                )
                for f in range(n_in)
            ]
        sizes = [len(t) + 1 for t in self.thresholds]
        if math.prod(sizes) >= 2**62:
            return None
        key = np.zeros(X.shape[0], dtype=np.int64)
        for f, thr in enumerate(self.thresholds):
            key *= sizes[f]
            key += np.searchsorted(thr, X[:, f].astype(np.float64), side="left")
        return key


def _tree_seeds(seed: int, n: int) -> list[int]:
    """The ``random_state`` of each tree of ``ExtraTreesRegressor(random_state=seed)``.

    scikit-learn draws them in order with ``RandomState(seed).randint(np.iinfo(np.int32).max)``
    (``sklearn.ensemble._base._set_random_states``).
    """
    rs = np.random.RandomState(seed)
    return [int(rs.randint(np.iinfo(np.int32).max)) for _ in range(n)]


_LOCAL = threading.local()


def _random_state(seed: int) -> np.random.RandomState:
    """``np.random.RandomState(seed)``, as a reseeded per-thread object (constructing one costs
    more than fitting a small tree's splitter; reseeding gives the same state)."""
    rs = getattr(_LOCAL, "random_state", None)
    if rs is None:
        rs = _LOCAL.random_state = np.random.RandomState()
    rs.seed(seed)
    return rs


def _fit(X: np.ndarray, y: np.ndarray, opts: _TreeOptions, seed: int, n_jobs: int) -> _Forest:
    """The trees of ``ExtraTreesRegressor(random_state=seed, bootstrap=False, ...)`` fitted on
    ``(X, y)``, built one by one (on ``n_jobs`` threads) without the forest's per-fit overhead.

    ``X`` must be C-contiguous float32 (scikit-learn's ``DTYPE``), ``y`` float64.
    """
    from sklearn import config_context
    from sklearn.tree import ExtraTreeRegressor

    def build(tree_seed: int) -> Any:
        # RandomState(seed) is what scikit-learn makes of an int seed; a fresh one per tree (the
        # tree draws its splitter's seed from it once, while fitting)
        tree = ExtraTreeRegressor(
            min_samples_leaf=opts.min_samples_leaf,
            max_features=opts.max_features,
            random_state=_random_state(tree_seed),
        )
        # the options were checked once (_prepare); scikit-learn's config is per thread
        with config_context(skip_parameter_validation=True):
            return tree.fit(X, y, check_input=False)

    trees = _map(build, _tree_seeds(seed, opts.n_estimators), n_jobs)
    return _Forest(trees, _sum_groups(len(trees)))


#: Fixed groups of trees whose predictions are summed separately, then added in order
#: (:func:`_predict`). A constant, not ``n_jobs``, so that the sums, and with them every
#: ``max`` and every result, are the same whatever the number of threads. (2 equals the earlier
#: grouping by ``n_jobs = 2``, the default, so default runs are unchanged bit for bit.)
_SUM_GROUPS = 2


def _sum_groups(n_trees: int) -> list[np.ndarray]:
    """The :data:`_SUM_GROUPS` consecutive groups of tree indices (empty ones dropped)."""
    return [g for g in np.array_split(np.arange(n_trees), _SUM_GROUPS) if g.size]


def _as_forest(forest: Any, n_jobs: int) -> _Forest:
    """A :class:`_Forest` from one, or from a fitted scikit-learn forest (its ``estimators_``)."""
    if isinstance(forest, _Forest):
        return forest
    trees = list(forest.estimators_)
    return _Forest(trees, _sum_groups(len(trees)))


def _predict(
    forest: Any, X: np.ndarray, n_jobs: int, *, dedupe: bool = False, threads: int | None = None
) -> np.ndarray:
    """Mean of the trees' predictions, summed in a fixed order.

    The trees are split into :data:`_SUM_GROUPS` fixed groups (:func:`_sum_groups`); each
    group is summed tree by tree, then the group sums are added in order and divided by the
    number of trees, whatever ``n_jobs`` and ``threads`` are. (The order
    matters: scikit-learn's threaded ``predict`` adds trees in completion order, which changes
    the last bits and can flip a near-tied ``max``.) The groups run on ``threads`` threads
    (default ``n_jobs``); the result does not depend on ``threads``. With ``dedupe``, rows that
    every split sends the same way (:meth:`_Forest.cell_keys`) are predicted once: the values
    are the same, bit for bit.
    """
    f = _as_forest(forest, n_jobs)
    X = np.ascontiguousarray(X, dtype=np.float32)
    inverse = None
    if dedupe and X.shape[0] > 1:
        key = f.cell_keys(X)
        if key is not None:
            _, first, inverse = np.unique(key, return_index=True, return_inverse=True)
            X = X[first]
    trees = f.trees
    out = np.empty(X.shape[0])
    for start in range(0, X.shape[0], _PREDICT_CHUNK):
        rows = slice(start, min(start + _PREDICT_CHUNK, X.shape[0]))
        Xr = X[rows]

        def part(idx: np.ndarray, Xr: np.ndarray = Xr) -> np.ndarray:
            acc = np.zeros(Xr.shape[0])
            for i in idx:
                acc += trees[i].predict(Xr, check_input=False)
            return acc

        parts = _map(part, f.groups, n_jobs if threads is None else threads)
        total = parts[0]
        for p in parts[1:]:
            total = total + p
        out[rows] = total / len(trees)
    return out if inverse is None else out[inverse.reshape(-1)]


def _unsort(x: np.ndarray, order: np.ndarray | None) -> np.ndarray:
    """``x`` given in the row order ``order`` (a permutation), back in the original order."""
    if order is None:
        return x
    out = np.empty_like(x)
    out[order] = x
    return out


@dataclass(frozen=True)
class _CandidateRows:
    """The candidate pairs ``(s, a ∈ A(s))`` of storages ``s[m]`` as regressor inputs, built once.

    ``X[k, 2 + e]`` (float32) are the rows :func:`greedy` predicts, ``mask`` places them in the
    ``(m, K)`` table of candidates ``values``; ``order`` is a permutation of the rows that keeps
    similar rows together (faster tree traversal, same values).
    """

    values: np.ndarray
    mask: np.ndarray
    X: np.ndarray
    order: np.ndarray | None

    @classmethod
    def build(
        cls,
        domain: Reservoir,
        s: np.ndarray,
        release_grid: np.ndarray,
        extra: np.ndarray | None = None,
        *,
        sort: bool = False,
        dtype: type = np.float32,
    ) -> _CandidateRows:
        values, n = _candidates(domain, s, release_grid)
        mask = np.arange(values.shape[1])[None, :] < n[:, None]
        rows = np.repeat(np.arange(s.size), n)
        parts = [s[rows, None], values[mask][:, None]]
        if extra is not None:
            parts.append(extra[rows])
        X = np.ascontiguousarray(np.hstack(parts), dtype=dtype)
        order = None
        if sort and X.shape[1] > 2:  # by coarse cells of the extra inputs, then storage, release
            keys = [X[:, 1], np.floor(X[:, 0] / 5.0)]
            keys += [np.floor(X[:, j] * 20.0) for j in range(X.shape[1] - 1, 1, -1)]
            order = np.lexsort(keys)
            X = np.ascontiguousarray(X[order])
        return cls(values, mask, X, order)

    def best(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(max, argmax release)`` per storage from the predictions ``q`` of the rows ``X``."""
        q = _unsort(q, self.order)
        Q = np.full(self.values.shape, -np.inf)
        Q[self.mask] = q
        k = np.argmax(Q, axis=1)
        i = np.arange(Q.shape[0])
        return Q[i, k], self.values[i, k]


@dataclass(frozen=True)
class _Groups:
    """The candidate releases ``A(s)`` of storages ``s[m]`` for the compiled trees, built once.

    Row ``i`` (kernel order) has the inputs ``base[i]`` (storage, then the extra inputs, e.g.
    MOFQI's weights) and the ``n[i]`` increasing candidates ``values[i, :n[i]]``; the release is
    input 1 of the regressor. ``order`` (with ``sort``) groups similar rows (coarse cells of the
    extra inputs, then storage) so that consecutive descents share their paths; results are
    returned in the caller's order.
    """

    base: np.ndarray
    values: np.ndarray
    n: np.ndarray
    order: np.ndarray | None

    @classmethod
    def build(
        cls,
        domain: Reservoir,
        s: np.ndarray,
        release_grid: np.ndarray,
        extra: np.ndarray | None = None,
        *,
        sort: bool = False,
    ) -> _Groups:
        values, n = _candidates(domain, s, release_grid)
        values = values[:, : int(n.max())]
        base = s[:, None] if extra is None else np.column_stack([s, extra])
        order = None
        if sort and extra is not None:
            keys = [s] + [np.floor(extra[:, j] * 20.0) for j in range(extra.shape[1] - 1, -1, -1)]
            order = np.lexsort(keys)
            base, values, n = base[order], values[order], n[order]
        return cls(
            np.ascontiguousarray(base, dtype=np.float32), np.ascontiguousarray(values),
            np.ascontiguousarray(n, dtype=np.int64), order,
        )  # fmt: skip

    def leaves(
        self, forest: _et.Forest, *, trees: list[int] | None = None, out: np.ndarray | None = None,
        n_jobs: int = 1,
    ) -> np.ndarray:  # fmt: skip
        """The candidates' leaves in ``forest`` (:func:`mopg.algorithms._extra_trees.candidate_leaves`)."""
        return _et.candidate_leaves(
            forest, self.base, 1, self.values, self.n, trees=trees, out=out, n_jobs=n_jobs
        )

    def best(
        self, forest: _et.Forest, leaves: np.ndarray, n_jobs: int
    ) -> tuple[np.ndarray, np.ndarray]:
        """``(max, argmax release)`` of the forest's ``Q`` over each row's candidates."""
        q, k = _et.best_candidates(forest, leaves, self.n, n_jobs=n_jobs)
        return _unsort(q, self.order), _unsort(self.values[np.arange(k.size), k], self.order)

    def greedy(self, forest: _et.Forest, n_jobs: int) -> np.ndarray:
        """The forest's greedy release at each row (its candidates' leaves found afresh)."""
        return self.best(forest, self.leaves(forest, n_jobs=n_jobs), n_jobs)[1]


def _q_iteration_compiled(
    batch: _Batch, X: np.ndarray, r_w: np.ndarray, groups: _Groups, seeds: list[int], *,
    threads: int,
) -> _et.Forest:  # fmt: skip
    """The Q-iteration of :func:`_q_iteration` with the compiled Extra-Trees (docs/fqi.md).

    Fit ``k`` grows anew the trees ``j`` with ``j ≡ k (mod regrow_period)`` (every tree at the
    first fit; every tree at every fit when ``regrow_period = 1``, plain Extra-Trees) on the
    targets ``r_w + γ max_a' Q_{k−1}(s', a')`` and sets the leaves of *every* tree to the means
    of those targets. A kept tree's structure is at most ``regrow_period − 1`` fits old, and its
    candidates' leaves (the expensive part of a prediction) are reused.
    """
    o = batch.trees
    T = o.n_estimators
    forest = _et.Forest.empty(X, T, min_leaf=o.min_samples_leaf, max_features=o.max_features)
    leaves = np.zeros((T, *groups.values.shape), dtype=forest.leaf_dtype)
    for k, seed in enumerate(seeds):
        y = r_w.copy()
        if k:
            q_next, _ = groups.best(forest, leaves, threads)
            y += batch.gamma * q_next
        grow = [j for j in range(T) if k == 0 or j % o.regrow_period == k % o.regrow_period]
        forest.grow(y, grow, _tree_seeds(seed, len(grow)), n_jobs=threads)
        forest.refit(y, n_jobs=threads)
        if k + 1 < len(seeds):
            groups.leaves(forest, trees=grow, out=leaves, n_jobs=threads)
    return forest


def greedy(
    domain: Reservoir,
    q_fn: Callable[[np.ndarray], np.ndarray],
    s: np.ndarray,
    release_grid: np.ndarray,
    extra: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """``(max_a Q(s, a), argmax_a Q(s, a))`` over the candidate releases ``A(s)`` of each ``s[m]``.

    ``q_fn`` maps regressor inputs ``X[k, 2 + e]`` (storage, release, then the ``extra[m, e]``
    columns of the state's row, e.g. MOFQI's weights) to values ``Q[k]``; only the candidate pairs
    are predicted. Ties go to the smallest release. Returns values ``[m]`` and releases ``[m]``.
    """
    rows = _CandidateRows.build(domain, s, release_grid, extra, dtype=np.float64)
    return rows.best(q_fn(rows.X))


# --------------------------------------------------------------------------------------------
# evaluation
# --------------------------------------------------------------------------------------------
def evaluate_tables(
    domain: Reservoir,
    storage_grid: np.ndarray,
    releases: np.ndarray,
    *,
    episodes: int,
    rng: np.random.Generator,
) -> np.ndarray:
    """Per-step average raw returns ``J[P, q]`` of ``P`` tabulated policies ``releases[P, G]``.

    The evaluation twin of ``domain`` (docs/methods.md §2) runs ``episodes`` episodes of its 100
    steps for every policy at once, with common random numbers (the same ``s0[N]`` and inflows
    ``ε[N]`` per step for all ``P`` policies; the simulation is
    :func:`mopg.algorithms.sdp.simulate_returns`, shared with the SDP evaluation). The release at
    storage ``s`` is the table's value at the nearest grid storage.
    """
    ev = domain.evaluation()
    releases = np.asarray(releases, dtype=float)
    P, G = releases.shape
    step = float(storage_grid[1] - storage_grid[0])
    pidx = np.arange(P)[:, None]

    def release(s: np.ndarray) -> np.ndarray:
        return releases[pidx, np.clip(np.rint(s / step).astype(np.int64), 0, G - 1)]

    R = simulate_returns(ev, release, P, episodes=int(episodes), horizon=ev.horizon, rng=rng)
    return R.mean(axis=1) / ev.horizon


# --------------------------------------------------------------------------------------------
# the algorithms
# --------------------------------------------------------------------------------------------
class FittedQOptions(TypedDict, total=False):
    """The keyword options :func:`fqi` and :func:`mofqi` share (defaults: :data:`OPTION_DEFAULTS`).

    ``n_estimators``, ``min_samples_leaf`` and ``max_features`` configure the Extra-Trees
    regressor, ``gamma`` is the discount of the Q-iteration, ``horizon`` the length of the
    data-collection episodes, ``normalisation`` the reward scale (module docstring),
    ``storage_grid`` the storages the greedy releases are tabulated on (``None``:
    :func:`make_storage_grid`), ``eval_episodes`` the number of evaluation episodes and
    ``n_jobs`` the threads of every fit and prediction.
    """

    n_estimators: int
    min_samples_leaf: int
    max_features: float
    gamma: float
    horizon: int
    normalisation: Normalisation
    storage_grid: np.ndarray | None
    eval_episodes: int
    n_jobs: int
    regressor: Regressor
    regrow_period: int


#: Defaults of the :class:`FittedQOptions` of :func:`fqi` and :func:`mofqi`.
OPTION_DEFAULTS: FittedQOptions = {
    "n_estimators": 50,
    "min_samples_leaf": 50,
    "max_features": 1.0,
    "gamma": 0.99,
    "horizon": 10,
    "normalisation": "box",
    "storage_grid": None,
    "eval_episodes": 10_000,
    "n_jobs": 2,
    "regressor": "sklearn",
    "regrow_period": 1,
}


@dataclass(frozen=True)
class _Batch:
    """What one FQI or MOFQI run starts from: checked inputs, transitions, random streams."""

    weights: np.ndarray
    release_grid: np.ndarray
    storage_grid: np.ndarray
    scale: np.ndarray
    data: Transitions
    trees: _TreeOptions
    gamma: float
    eval_episodes: int
    fit_rng: np.random.Generator
    eval_rng: np.random.Generator


def _streams(rng: np.random.Generator) -> tuple[np.random.Generator, ...]:
    """Data, fitting and evaluation generators (independent, derived once from ``rng``).

    With the same seed, FQI and MOFQI see the same transitions and the same evaluation draws.
    """
    return tuple(np.random.default_rng(int(x)) for x in rng.integers(2**63 - 1, size=3))


def _prepare(
    domain: Reservoir,
    algorithm: str,
    *,
    weights: Any,
    n_samples: int,
    release_grid: np.ndarray,
    rng: np.random.Generator,
    options: Mapping[str, Any],
    **sizes: int,
) -> _Batch:
    """Validate the inputs of :func:`fqi` / :func:`mofqi` and collect their transitions."""
    unknown = sorted(set(options) - set(OPTION_DEFAULTS))
    if unknown:
        raise TypeError(f"{algorithm}() got unexpected keyword argument(s): {', '.join(unknown)}")
    o: dict[str, Any] = {**OPTION_DEFAULTS, **options}
    if not getattr(domain, "settings", lambda _: ())("fqi"):
        raise ValueError(f"FQI/MOFQI run on the reservoir (damQ) only, got {type(domain).__name__}")
    checked = {"n_samples": n_samples, **sizes}
    for k in (
        "horizon",
        "n_estimators",
        "min_samples_leaf",
        "eval_episodes",
        "n_jobs",
        "regrow_period",
    ):
        checked[k] = o[k]
    for k, v in checked.items():
        if int(v) < 1:
            raise ValueError(f"{k} must be >= 1, got {v}")
    if not 0.0 < float(o["max_features"]) <= 1.0:
        raise ValueError(f"max_features must be in (0, 1], got {o['max_features']}")
    if o["regressor"] not in ("sklearn", "compiled"):
        raise ValueError(f"unknown regressor {o['regressor']!r}; expected 'sklearn' or 'compiled'")
    if int(o["regrow_period"]) > 1 and o["regressor"] != "compiled":
        raise ValueError(
            "regrow_period > 1 needs regressor='compiled' (it keeps tree structures); "
            "with regressor=sklearn set regrow_period=1"
        )
    W = check_weights(weights, domain.q)
    grid = _check_release_grid(release_grid)
    scale = objective_scale(domain, o["normalisation"])
    sgrid = o["storage_grid"]
    sgrid = make_storage_grid() if sgrid is None else np.asarray(sgrid, float)
    data_rng, fit_rng, eval_rng = _streams(rng)
    data = collect(
        domain, n_samples=n_samples, horizon=o["horizon"], release_grid=grid, rng=data_rng
    )
    trees = _TreeOptions(
        int(o["n_estimators"]),
        int(o["min_samples_leaf"]),
        float(o["max_features"]),
        int(o["n_jobs"]),
        o["regressor"],
        int(o["regrow_period"]),
    )
    return _Batch(
        W, grid, sgrid, scale, data, trees, o["gamma"], int(o["eval_episodes"]), fit_rng, eval_rng
    )


def _q_iteration(
    domain: Reservoir,
    batch: _Batch,
    X: np.ndarray,
    r_w: np.ndarray,
    next_rows: _CandidateRows,
    seeds: list[int],
    *,
    threads: int,
    dedupe: bool,
) -> _Forest:
    """The last of ``len(seeds)`` forests ``Q_k`` fitted on ``r_w + γ max_a' Q_{k−1}(s', a')``.

    ``X`` are the regressor inputs of the tuples (float32), ``next_rows`` the candidate pairs of
    their next states (built once: they are the same at every iteration) and ``seeds[k]`` the
    ``random_state`` of fit ``k``; ``threads`` threads fit and predict.
    """
    forest = None
    for seed in seeds:
        y = r_w.copy()
        if forest is not None:
            q = _predict(forest, next_rows.X, batch.trees.n_jobs, dedupe=dedupe, threads=threads)
            q_next, _ = next_rows.best(q)
            y += batch.gamma * q_next
        forest = _fit(X, y, batch.trees, seed, threads)
    assert forest is not None
    return forest


def _draw_seeds(rng: np.random.Generator, n: int) -> list[int]:
    """``n`` fit seeds, drawn one at a time from ``rng`` (one draw per Q-iteration fit)."""
    return [int(rng.integers(2**31 - 1)) for _ in range(n)]


def _result(
    domain: Reservoir,
    algorithm: str,
    batch: _Batch,
    tables: np.ndarray,
    *,
    iterations: int,
    n_samples: int,
    t0: float,
    **extra: Any,
) -> Result:
    """Evaluate the release ``tables`` and wrap them in the :class:`Result` of a run."""
    J = evaluate_tables(
        domain, batch.storage_grid, tables, episodes=batch.eval_episodes, rng=batch.eval_rng
    )
    return Result(
        algorithm=algorithm,
        theta=tables,
        J=J,
        iterations=int(iterations),
        samples=int(n_samples),
        wall_seconds=time.perf_counter() - t0,
        extra={
            "weights": batch.weights,
            "storage_grid": batch.storage_grid,
            "release_grid": batch.release_grid,
            "gamma": float(batch.gamma),
            **extra,
            "theta": "greedy release at each storage of extra['storage_grid']",
        },
    )


def fqi(
    domain: Reservoir,
    *,
    weights: np.ndarray,
    n_samples: int,
    n_iterations: int,
    release_grid: np.ndarray,
    rng: np.random.Generator,
    **options: Unpack[FittedQOptions],
) -> Result:
    """Tree-based FQI, one independent run per weight row of ``weights[P, q]`` (module docstring).

    ``options`` are the :class:`FittedQOptions` (defaults :data:`OPTION_DEFAULTS`). Returns a
    :class:`Result` with ``theta[P, G]`` the greedy release on ``storage_grid[G]``, ``J[P, q]``
    the evaluated returns, ``samples = n_samples`` and ``iterations`` the number of Extra-Trees
    fits (``P · n_iterations``); ``extra`` holds the weights and the grids.
    """
    t0 = time.perf_counter()
    b = _prepare(
        domain, "fqi", weights=weights, n_samples=n_samples, release_grid=release_grid, rng=rng,
        options=options, n_iterations=n_iterations,
    )  # fmt: skip
    X = np.column_stack([b.data.s, b.data.a]).astype(np.float32)
    r_norm = b.data.r / b.scale
    P = b.weights.shape[0]
    seeds = _draw_seeds(b.fit_rng, P * int(n_iterations))  # weight by weight, as run in turn
    workers = max(1, min(b.trees.n_jobs, P))
    threads = max(1, b.trees.n_jobs // workers)
    compiled = b.trees.regressor == "compiled"
    if compiled:
        next_groups = _Groups.build(domain, b.data.s_next, b.release_grid)
        grid_groups = _Groups.build(domain, b.storage_grid, b.release_grid)
    else:
        next_rows = _CandidateRows.build(domain, b.data.s_next, b.release_grid)
        grid_rows = _CandidateRows.build(domain, b.storage_grid, b.release_grid)

    def table(p: int) -> np.ndarray:
        """Weight ``p``'s Q-iteration (its own, independent fits) and greedy release table."""
        its = seeds[p * int(n_iterations) : (p + 1) * int(n_iterations)]
        if compiled:
            f = _q_iteration_compiled(
                b, X, r_norm @ b.weights[p], next_groups, its, threads=threads
            )
            return grid_groups.greedy(f, threads)
        forest = _q_iteration(
            domain, b, X, r_norm @ b.weights[p], next_rows, its, threads=threads, dedupe=True
        )
        q = _predict(forest, grid_rows.X, b.trees.n_jobs, dedupe=True, threads=threads)
        return grid_rows.best(q)[1]

    tables = np.stack(_map(table, list(range(P)), workers))  # weights side by side
    return _result(
        domain, "fqi", b, tables, iterations=P * n_iterations, n_samples=n_samples, t0=t0,
    )  # fmt: skip


def mofqi(
    domain: Reservoir,
    *,
    weights: np.ndarray,
    n_samples: int,
    n_tuples: int,
    n_iterations: int,
    release_grid: np.ndarray,
    tuple_weights: TupleWeights = "random",
    rng: np.random.Generator,
    **options: Unpack[FittedQOptions],
) -> Result:
    """MOFQI: one Extra-Trees ``Q(s, a, w)`` fitted on ``n_tuples`` (sample, weight) pairs.

    The greedy policy of each evaluation weight ``weights[p]`` is read from the same regressor.
    ``iterations`` = ``n_iterations`` (one fit each); ``options`` and the other fields as
    :func:`fqi`.
    """
    t0 = time.perf_counter()
    if tuple_weights not in ("random", "grid"):
        raise ValueError(f"unknown tuple_weights {tuple_weights!r}; expected 'random' or 'grid'")
    b = _prepare(
        domain, "mofqi", weights=weights, n_samples=n_samples, release_grid=release_grid, rng=rng,
        options=options, n_tuples=n_tuples, n_iterations=n_iterations,
    )  # fmt: skip
    W, sgrid = b.weights, b.storage_grid
    i = np.arange(int(n_tuples)) % len(b.data)
    if tuple_weights == "random":
        Wt = b.fit_rng.dirichlet(np.ones(domain.q), size=int(n_tuples))
    else:
        Wt = W[np.arange(int(n_tuples)) % W.shape[0]]
    X = np.column_stack([b.data.s[i], b.data.a[i], Wt]).astype(np.float32)
    r_w = np.einsum("nq,nq->n", b.data.r[i] / b.scale, Wt)
    seeds = _draw_seeds(b.fit_rng, int(n_iterations))
    threads = b.trees.n_jobs
    S = np.tile(sgrid, W.shape[0])
    Wrep = np.repeat(W, sgrid.size, axis=0)
    if b.trees.regressor == "compiled":
        groups = _Groups.build(domain, b.data.s_next[i], b.release_grid, Wt, sort=True)
        cforest = _q_iteration_compiled(b, X, r_w, groups, seeds, threads=threads)
        del groups
        grid_groups = _Groups.build(domain, S, b.release_grid, Wrep)
        tables = grid_groups.greedy(cforest, threads).reshape(W.shape[0], sgrid.size)
    else:
        next_rows = _CandidateRows.build(domain, b.data.s_next[i], b.release_grid, Wt, sort=True)
        forest = _q_iteration(domain, b, X, r_w, next_rows, seeds, threads=threads, dedupe=False)
        del next_rows
        grid_rows = _CandidateRows.build(domain, S, b.release_grid, Wrep)
        q = _predict(forest, grid_rows.X, b.trees.n_jobs, threads=threads)
        tables = grid_rows.best(q)[1].reshape(W.shape[0], sgrid.size)
    return _result(
        domain, "mofqi", b, tables, iterations=n_iterations, n_samples=n_samples, t0=t0,
        n_tuples=int(n_tuples),
    )  # fmt: skip


# --------------------------------------------------------------------------------------------
# configuration (docs/methods.md §11; every size is a key, so `--set` changes it)
# --------------------------------------------------------------------------------------------
def defaults(q: int, algorithm: str = "fqi") -> dict[str, Any]:
    """Every size and hyper-parameter of ``mopg run damQ fqi|mofqi`` (see docs/fqi.md)."""
    if algorithm not in ("fqi", "mofqi"):
        raise ValueError(f"unknown fitted-Q algorithm {algorithm!r}; expected 'fqi' or 'mofqi'")
    cfg: dict[str, Any] = {
        "n_samples": 10_000 if q == 2 else 20_000,
        "horizon": 10,
        "n_iterations": 20,
        "gamma": 0.99,
        "release_step": 10.0,
        "release_max": 160.0,
        "n_estimators": 50,
        "min_samples_leaf": 50,
        "max_features": 1.0,
        "normalisation": "box",
        "weight_divisions": WEIGHT_DIVISIONS.get(q, 4),
        "storage_step": 0.5,
        "storage_max": 200.0,
        "eval_episodes": 10_000,
        "n_jobs": 2,
        "regressor": "sklearn",
        "regrow_period": 1,
    }
    if algorithm == "fqi" and q >= 3:
        # 10 iterations of 30 trees instead of 20 of 50: 3.3 times less work, the same loss within
        # its noise (tuned on seeds 100+, docs/fqi.md "Faster dam3 FQI")
        cfg.update(n_iterations=10, n_estimators=30)
    if algorithm == "mofqi":
        cfg["n_tuples"] = 50_000 if q == 2 else 500_000
        cfg["tuple_weights"] = "random"
    if algorithm == "mofqi" and q >= 3:
        # the compiled Extra-Trees, each tree grown anew every 4 fits and its leaves refitted
        # in between: MOFQI's 500,000 tuples in about 55 s instead of 270 s, the loss within its
        # noise (tuned on seeds 100-103, docs/fqi.md "Compiled trees")
        cfg.update(regressor="compiled", regrow_period=4)
    return cfg


def run(domain: Reservoir, cfg: Mapping[str, Any], *, algorithm: str, seed: int) -> Result:
    """Run ``fqi`` or ``mofqi`` from a (validated) config mapping of :func:`defaults` keys."""
    known = set(defaults(domain.q, algorithm))
    unknown = sorted(set(cfg) - known)
    if unknown:
        raise ValueError(
            f"unknown {algorithm} option(s) {', '.join(unknown)}; valid: {', '.join(sorted(known))}"
        )
    c = {**defaults(domain.q, algorithm), **cfg}
    common = dict(
        weights=weight_grid(domain.q, int(c["weight_divisions"])),
        n_samples=int(c["n_samples"]),
        n_iterations=int(c["n_iterations"]),
        release_grid=make_release_grid(float(c["release_step"]), float(c["release_max"])),
        n_estimators=int(c["n_estimators"]),
        min_samples_leaf=int(c["min_samples_leaf"]),
        max_features=float(c["max_features"]),
        gamma=float(c["gamma"]),
        horizon=int(c["horizon"]),
        normalisation=c["normalisation"],
        storage_grid=make_storage_grid(float(c["storage_step"]), float(c["storage_max"])),
        eval_episodes=int(c["eval_episodes"]),
        n_jobs=int(c["n_jobs"]),
        regressor=c["regressor"],
        regrow_period=int(c["regrow_period"]),
        rng=np.random.default_rng(int(seed)),
    )
    if algorithm == "fqi":
        return fqi(domain, **common)
    return mofqi(domain, n_tuples=int(c["n_tuples"]), tuple_weights=c["tuple_weights"], **common)
