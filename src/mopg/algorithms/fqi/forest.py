"""Extra-Trees for the fitted-Q baselines: the trees of ``ExtraTreesRegressor``, fitted directly;
exact, deduplicated prediction; the candidate rows of the greedy maximum; the compiled Q-iteration.

See :mod:`mopg.algorithms.fqi` ("Q-iteration", "Speed", "Compiled trees").
"""

from __future__ import annotations

import math
import threading
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np

from mopg.algorithms import _extra_trees as _et
from mopg.algorithms._extra_trees import _map
from mopg.algorithms.fqi.data import Transitions
from mopg.algorithms.fqi.grids import _candidates
from mopg.domains.reservoir import Reservoir

Regressor = Literal["sklearn", "compiled"]

#: Rows per block when a forest predicts (bounds the scratch memory to a few tens of MB).
_PREDICT_CHUNK = 1 << 19


@dataclass(frozen=True)
class _TreeOptions:
    n_estimators: int
    min_samples_leaf: int
    max_features: float
    n_jobs: int
    regressor: Regressor = "sklearn"
    regrow_period: int = 1


@dataclass(frozen=True)
class _RunData:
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


class _Candidates:
    """What :class:`_CandidateRows` and :class:`_Groups` are built from: the candidate releases
    ``A(s)`` of storages ``s[m]`` (:func:`_candidates`), plus optional extra inputs ``extra[m, ·]``
    (MOFQI's weights); ``sort`` groups similar rows."""

    @classmethod
    def build(
        cls,
        domain: Reservoir,
        s: np.ndarray,
        release_grid: np.ndarray,
        extra: np.ndarray | None = None,
        *,
        sort: bool = False,
        **options: Any,
    ) -> Any:
        values, n = _candidates(domain, s, release_grid)
        return cls._from(s, values, n, extra, sort, **options)  # type: ignore[attr-defined]


@dataclass(frozen=True)
class _CandidateRows(_Candidates):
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
    def _from(
        cls, s: np.ndarray, values: np.ndarray, n: np.ndarray, extra: np.ndarray | None,
        sort: bool, dtype: type = np.float32,
    ) -> _CandidateRows:  # fmt: skip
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
class _Groups(_Candidates):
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
    def _from(
        cls, s: np.ndarray, values: np.ndarray, n: np.ndarray, extra: np.ndarray | None,
        sort: bool,
    ) -> _Groups:  # fmt: skip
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
    batch: _RunData, X: np.ndarray, r_w: np.ndarray, groups: _Groups, seeds: list[int], *,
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
