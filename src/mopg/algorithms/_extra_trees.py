"""Compiled Extra-Trees regression for the fitted-Q baselines (numba; docs/fqi.md).

Extra-Trees (Geurts, Ernst & Wehenkel 2006), as scikit-learn's ``ExtraTreeRegressor`` grows
them without bootstrap: at a node of ``n >= 2·min_leaf`` rows, ``n_try`` of the inputs that are
not constant on the node are drawn without replacement; each gets one threshold drawn uniformly
between its minimum and maximum on the node; a candidate split that leaves fewer than
``min_leaf`` rows on a side is discarded, and of the others the one with the largest variance
reduction (``S_L²/n_L + S_R²/n_R``, ``S`` the sums of the targets) is taken. A node without a
valid candidate is a leaf and predicts the mean of its rows' targets. Rows go left when
``x_f <= threshold`` (the float32 input compared in float64).

Why not scikit-learn: MOFQI fits 50 such trees on 500,000 rows at each of its Q-iterations and
then predicts about 4 million candidate pairs with them. Here

* a tree is grown depth first on its own row-major copy of the data, physically partitioned, so
  each pass over a node (minima and maxima, then the left sums of every drawn threshold, then
  the partition) is one contiguous scan of all inputs; the leaf of every training row is
  recorded (:attr:`Forest.leaf_of`), so leaf values can be refitted to new targets in one pass
  (:meth:`Forest.refit`) without touching the structure;
* each tree has its own generator (SplitMix64 seeded with the tree's seed), so a forest is the
  same whatever the number of threads;
* :func:`candidate_leaves` finds the leaves of all of a state's candidate releases in one descent
  of each tree: the candidates travel down together, sorted, and part only at splits on the
  release, instead of one traversal per candidate. :func:`best_candidates` then gathers the
  leaf values and takes the maximum.

Every prediction adds the trees in their order and divides by their number, so
:meth:`Forest.predict` and :func:`best_candidates` give the same values bit for bit. Indices in
the kernels are unsigned: numba then skips the wrap-around test of negative indices, which made
a tree traversal 2.5 times slower.
"""

from __future__ import annotations

import itertools
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from typing import Any

import numpy as np
from numba import njit

#: scikit-learn's ``FEATURE_THRESHOLD``: an input whose range on a node is not larger is constant.
_CONSTANT = 1e-7
_MASK64 = (1 << 64) - 1


@njit(nogil=True, inline="always")
def _next(state: np.ndarray) -> float:
    """A uniform double in [0, 1) from the SplitMix64 generator ``state[0]`` (advanced)."""
    state[0] += np.uint64(0x9E3779B97F4A7C15)
    z = state[0]
    z = (z ^ (z >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
    z = (z ^ (z >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
    z = z ^ (z >> np.uint64(31))
    return float(z >> np.uint64(11)) * (1.0 / 9007199254740992.0)


@njit(nogil=True, error_model="numpy")
def _grow(
    X: np.ndarray,
    y: np.ndarray,
    seed: np.uint64,
    min_leaf: int,
    n_try: int,
    link: np.ndarray,
    threshold: np.ndarray,
    leaf_of: np.ndarray,
) -> int:
    """Grow one tree on ``X[n, F]`` (float32, row-major) and ``y[n]``; returns its node count.

    Node ``k`` is a leaf when ``link[k, 0] < 0``; otherwise it splits input ``link[k, 0]`` at
    ``threshold[k]`` and its children are ``link[k, 1]`` and ``link[k, 1] + 1``. ``leaf_of[i]``
    receives the leaf of training row ``i``. ``X`` and ``y`` are copied, not changed.
    """
    n, F = np.uint64(X.shape[0]), np.uint64(X.shape[1])
    zero, one = np.uint64(0), np.uint64(1)
    leaf = np.uint64(min_leaf)
    Xw = X.copy()
    yw = y.copy()
    iw = np.arange(X.shape[0]).astype(np.uint32)  # the training row of each working row
    tmp = np.empty(X.shape, dtype=np.float32)
    tmpy = np.empty(X.shape[0])
    tmpi = np.empty(X.shape[0], dtype=np.uint32)
    state = np.empty(1, dtype=np.uint64)
    state[0] = seed
    lo_f = np.empty(X.shape[1], dtype=np.float32)
    hi_f = np.empty(X.shape[1], dtype=np.float32)
    thr = np.empty(X.shape[1])
    s_left = np.empty(X.shape[1])
    n_left = np.empty(X.shape[1], dtype=np.uint64)
    tried = np.zeros(X.shape[1], dtype=np.bool_)
    order = np.empty(X.shape[1], dtype=np.uint64)
    cap = np.uint64(link.shape[0])
    stack = np.empty((link.shape[0], 3), dtype=np.uint64)  # node, lo, hi
    sums = np.empty(link.shape[0])  # the sum of the targets of each node on the stack
    root = 0.0
    for i in range(zero, n):
        root += yw[i]
    stack[0, 0], stack[0, 1], stack[0, 2] = zero, zero, n
    sums[0] = root
    top = one
    count = one
    while top > zero:
        top -= one
        node, lo, hi = stack[top, 0], stack[top, 1], stack[top, 2]
        total = sums[top]
        m = hi - lo
        link[node, 0] = -1
        link[node, 1] = 0
        threshold[node] = 0.0
        if m < leaf + leaf or count + np.uint64(2) > cap:
            for i in range(lo, hi):
                leaf_of[iw[i]] = node
            continue
        # minima and maxima of every input on the node, in one scan
        for f in range(zero, F):
            lo_f[f] = Xw[lo, f]
            hi_f[f] = Xw[lo, f]
        for i in range(lo + one, hi):
            row = Xw[i]
            for f in range(zero, F):
                v = row[f]
                lo_f[f] = min(lo_f[f], v)
                hi_f[f] = max(hi_f[f], v)
        # draw n_try non-constant inputs (a random order, the first n_try of them) and thresholds
        for f in range(zero, F):
            order[f] = f
            tried[f] = False
            thr[f] = -np.inf
        k = 0
        for j in range(zero, F):
            r = j + np.uint64(_next(state) * float(F - j))
            order[j], order[r] = order[r], order[j]
            f = order[j]
            if float(hi_f[f]) <= float(lo_f[f]) + _CONSTANT:
                continue
            a, b = float(lo_f[f]), float(hi_f[f])
            t = a + _next(state) * (b - a)
            thr[f] = a if t == b else t
            tried[f] = True
            k += 1
            if k == n_try:
                break
        if k == 0:
            for i in range(lo, hi):
                leaf_of[iw[i]] = node
            continue
        # left sums and counts of every drawn threshold, in one scan
        for f in range(zero, F):
            s_left[f] = 0.0
            n_left[f] = zero
        for i in range(lo, hi):
            row = Xw[i]
            yi = yw[i]
            for f in range(zero, F):
                g = float(row[f]) <= thr[f]
                s_left[f] += yi * g
                n_left[f] += np.uint64(g)
        best, best_f = -np.inf, -1
        for f in range(X.shape[1]):
            nl = n_left[f]
            if not tried[f] or nl < leaf or m - nl < leaf:
                continue
            sl = s_left[f]
            sr = total - sl
            score = sl * sl / float(nl) + sr * sr / float(m - nl)
            if score > best:
                best, best_f = score, f
        if best_f < 0:
            for i in range(lo, hi):
                leaf_of[iw[i]] = node
            continue
        bf = np.uint64(best_f)
        # stable partition of the node's rows: left rows first
        t = thr[bf]
        mid = lo + n_left[bf]
        jl, jr = lo, mid
        for i in range(lo, hi):
            row = Xw[i]
            if float(row[bf]) <= t:
                d = jl
                jl += one
            else:
                d = jr
                jr += one
            out = tmp[d]
            for f in range(zero, F):
                out[f] = row[f]
            tmpy[d] = yw[i]
            tmpi[d] = iw[i]
        for i in range(lo, hi):
            row, src = Xw[i], tmp[i]
            for f in range(zero, F):
                row[f] = src[f]
            yw[i] = tmpy[i]
            iw[i] = tmpi[i]
        link[node, 0] = best_f
        link[node, 1] = count
        threshold[node] = t
        sl = s_left[bf]
        stack[top, 0], stack[top, 1], stack[top, 2] = count + one, mid, hi
        sums[top] = total - sl
        stack[top + one, 0], stack[top + one, 1], stack[top + one, 2] = count, lo, mid
        sums[top + one] = sl
        top += np.uint64(2)
        count += np.uint64(2)
    return int(count)


@njit(nogil=True, error_model="numpy")
def _refit(leaf_of: np.ndarray, y: np.ndarray, n_nodes: int, value: np.ndarray) -> None:
    """``value[k]`` = the mean of the targets ``y`` of the training rows in leaf ``k``."""
    total = np.zeros(n_nodes)
    count = np.zeros(n_nodes)
    for i in range(np.uint64(y.shape[0])):
        k = np.uint64(leaf_of[i])
        total[k] += y[i]
        count[k] += 1.0
    for k in range(np.uint64(n_nodes)):
        value[k] = total[k] / count[k] if count[k] > 0.0 else 0.0


@njit(nogil=True, error_model="numpy")
def _leaves(link: np.ndarray, threshold: np.ndarray, X: np.ndarray, out: np.ndarray) -> None:
    """``out[i]``: the leaf of one tree that row ``X[i]`` falls in."""
    one = np.uint64(1)
    for i in range(np.uint64(X.shape[0])):
        row = X[i]
        k = np.uint64(0)
        f = link[0, 0]
        while f >= 0:
            if float(row[np.uint64(f)]) <= threshold[k]:
                k = np.uint64(link[k, 1])
            else:
                k = np.uint64(link[k, 1]) + one
            f = link[k, 0]
        out[i] = k


@njit(nogil=True, error_model="numpy")
def _candidate_leaves(
    link: np.ndarray,
    threshold: np.ndarray,
    base: np.ndarray,
    column: int,
    cand: np.ndarray,
    n_cand: np.ndarray,
    out: np.ndarray,
) -> None:
    """``out[i, c]``: the leaf of one tree for row ``i``'s candidate ``c`` (module docstring).

    Row ``i``'s candidate inputs are ``base[i]`` with ``cand[i, c]`` (increasing in ``c``)
    inserted as input ``column``. The candidates descend together and part only at splits on
    ``column``: the ones ``<= threshold`` go left.
    """
    zero, one = np.uint64(0), np.uint64(1)
    E = np.uint64(base.shape[1])
    col = np.uint64(column)
    x = np.empty(base.shape[1] + 1, dtype=np.float32)
    stack = np.empty((link.shape[0] + 1, 3), dtype=np.uint64)
    for i in range(zero, np.uint64(base.shape[0])):
        ci = cand[i]
        oi = out[i]
        for e in range(zero, E):
            x[e if e < col else e + one] = base[i, e]
        stack[0, 0], stack[0, 1], stack[0, 2] = zero, zero, np.uint64(n_cand[i])
        top = one
        while top > zero:
            top -= one
            k, lo, hi = stack[top, 0], stack[top, 1], stack[top, 2]
            f = link[k, 0]
            while f >= 0:
                t = threshold[k]
                nxt = np.uint64(link[k, 1])
                uf = np.uint64(f)
                if uf == col:
                    p = lo
                    while p < hi and float(ci[p]) <= t:
                        p += one
                    if p == lo:
                        k = nxt + one
                    elif p == hi:
                        k = nxt
                    else:
                        stack[top, 0], stack[top, 1], stack[top, 2] = nxt + one, p, hi
                        top += one
                        k, hi = nxt, p
                elif float(x[uf]) <= t:
                    k = nxt
                else:
                    k = nxt + one
                f = link[k, 0]
            for c in range(lo, hi):
                oi[c] = k


#: Rows per block of :func:`_gather`: a block meets one tree after the other, so that the
#: tree's leaf values stay in cache.
_BLOCK = 4096


@njit(nogil=True, error_model="numpy")
def _gather(
    value: np.ndarray,
    leaves: np.ndarray,
    n_cand: np.ndarray,
    best_q: np.ndarray,
    best_k: np.ndarray,
) -> None:
    """The mean over the trees of ``value[j, leaves[j, i, c]]``; its maximum over ``c`` per row.

    The trees are added in their order, then the sum is divided by their number (ties: the
    first candidate).
    """
    T = np.uint64(value.shape[0])
    m = np.uint64(leaves.shape[1])
    K = leaves.shape[2]
    zero = np.uint64(0)
    block = np.uint64(_BLOCK)
    acc = np.empty((_BLOCK, K))
    for b0 in range(zero, m, block):
        b1 = min(b0 + block, m)
        acc[:] = 0.0
        for j in range(zero, T):
            vj, lj = value[j], leaves[j]
            for i in range(b0, b1):
                a, li = acc[i - b0], lj[i]
                for c in range(np.uint64(n_cand[i])):
                    a[c] += vj[np.uint64(li[c])]
        for i in range(b0, b1):
            a = acc[i - b0]
            bq, bk = -np.inf, 0
            for c in range(n_cand[i]):
                q = a[c] / float(T)
                if q > bq:
                    bq, bk = q, c
            best_q[i], best_k[i] = bq, bk


def _map(fn: Callable[[Any], Any], items: list[Any], n_jobs: int) -> list[Any]:
    """``[fn(x) for x in items]``, on ``n_jobs`` threads when ``n_jobs > 1`` (order kept)."""
    if n_jobs <= 1 or len(items) <= 1:
        return [fn(x) for x in items]
    with ThreadPoolExecutor(max_workers=min(n_jobs, len(items))) as pool:
        return list(pool.map(fn, items))


def _chunks(n: int, parts: int) -> list[slice]:
    edges = np.linspace(0, n, max(1, min(parts, n)) + 1).astype(np.int64)
    return [slice(int(a), int(b)) for a, b in itertools.pairwise(edges) if b > a]


@dataclass
class Forest:
    """``T`` Extra-Trees trees on one training set, regrown and refitted in place.

    Tree ``j``: ``link[j, k] = (input, left child)`` of node ``k`` (input ``< 0``: a leaf; the
    right child is ``left + 1``), ``threshold[j, k]``, ``value[j, k]`` (a leaf's prediction),
    ``n_nodes[j]`` nodes used of the capacity ``link.shape[1]``, and ``leaf_of[j, i]`` the leaf
    of training row ``i``. :meth:`grow` grows trees anew on the current targets; :meth:`refit`
    sets every leaf of every tree to the mean of the targets of its training rows, so a tree
    whose structure was kept still predicts the current targets (Ernst et al. 2005, §4: with the
    structure fixed, a tree ensemble is a fixed averaging of the targets).
    """

    X: np.ndarray
    min_leaf: int
    n_try: int
    link: np.ndarray
    threshold: np.ndarray
    value: np.ndarray
    n_nodes: np.ndarray
    leaf_of: np.ndarray

    @classmethod
    def empty(
        cls, X: np.ndarray, n_trees: int, *, min_leaf: int, max_features: float = 1.0
    ) -> Forest:
        """Room for ``n_trees`` trees on inputs ``X[n, F]`` (``max_features``: the fraction of
        the inputs drawn at each node, scikit-learn's float ``max_features``)."""
        Xc = np.ascontiguousarray(X, dtype=np.float32)
        n, F = Xc.shape
        if int(min_leaf) < 1:
            raise ValueError(f"min_leaf must be >= 1, got {min_leaf}")
        if n < 1 or F < 1:
            raise ValueError(f"X must hold at least one row and one input, got shape {Xc.shape}")
        if n // int(min_leaf) >= 2**30:  # node indices are int32
            raise ValueError(
                f"too many leaves for int32 node indices: {n} rows, min_leaf {min_leaf}"
            )
        cap = max(1, 2 * (n // int(min_leaf)) + 1)  # a binary tree with <= n/min_leaf leaves
        return cls(
            X=Xc, min_leaf=int(min_leaf), n_try=max(1, int(max_features * F)),
            link=np.full((n_trees, cap, 2), -1, dtype=np.int32),
            threshold=np.zeros((n_trees, cap)), value=np.zeros((n_trees, cap)),
            n_nodes=np.zeros(n_trees, dtype=np.int64),
            leaf_of=np.zeros((n_trees, n), dtype=np.uint32 if cap >= 2**16 else np.uint16),
        )  # fmt: skip

    @property
    def n_trees(self) -> int:
        return int(self.link.shape[0])

    def _targets(self, y: np.ndarray) -> np.ndarray:
        yc = np.ascontiguousarray(y, dtype=np.float64)
        if yc.shape != (self.X.shape[0],):
            raise ValueError(f"y must have one target per training row, got shape {yc.shape}")
        return yc

    def check_inputs(self, width: int) -> None:
        """Raise unless rows of ``width`` inputs are what the trees were grown on."""
        if width != self.X.shape[1]:
            raise ValueError(f"the trees take {self.X.shape[1]} inputs, got rows of {width}")

    @property
    def leaf_dtype(self) -> type:
        """The integer type of leaf indices (``uint16`` when every node index fits)."""
        return self.leaf_of.dtype.type

    def grow(self, y: np.ndarray, trees: list[int], seeds: list[int], *, n_jobs: int = 1) -> None:
        """Grow trees ``trees[i]`` anew on the targets ``y`` with seeds ``seeds[i]`` (on
        ``n_jobs`` threads; the trees do not depend on ``n_jobs``). Their leaf values are
        left for :meth:`refit`."""
        yc = self._targets(y)
        trees = [int(j) for j in trees]
        if len(set(trees)) != len(trees) or not all(0 <= j < self.n_trees for j in trees):
            raise ValueError(f"trees must be distinct indices in [0, {self.n_trees}), got {trees}")
        if len(seeds) != len(trees):
            raise ValueError(f"one seed per grown tree: {len(trees)} trees, {len(seeds)} seeds")

        def one(i: int) -> None:
            j = trees[i]
            self.n_nodes[j] = _grow(
                self.X, yc, np.uint64(int(seeds[i]) & _MASK64), self.min_leaf, self.n_try,
                self.link[j], self.threshold[j], self.leaf_of[j],
            )  # fmt: skip

        _map(one, list(range(len(trees))), n_jobs)

    def refit(self, y: np.ndarray, *, n_jobs: int = 1) -> None:
        """Every leaf's value := the mean of ``y`` over its training rows (all trees)."""
        yc = self._targets(y)

        def one(j: int) -> None:
            _refit(self.leaf_of[j], yc, self.link.shape[1], self.value[j])

        _map(one, list(range(self.n_trees)), n_jobs)

    def fit(self, y: np.ndarray, seeds: list[int], *, n_jobs: int = 1) -> Forest:
        """Grow every tree anew on ``y`` (seed ``seeds[j]`` for tree ``j``) and set its leaves."""
        self.grow(y, list(range(self.n_trees)), seeds, n_jobs=n_jobs)
        self.refit(y, n_jobs=n_jobs)
        return self

    def leaves(self, X: np.ndarray, *, n_jobs: int = 1) -> np.ndarray:
        """``[T, m]``: the leaf of each tree that each row of ``X[m, F]`` falls in."""
        Xf = np.ascontiguousarray(X, dtype=np.float32)
        if Xf.ndim != 2:
            raise ValueError(f"X must be 2-D, got shape {Xf.shape}")
        self.check_inputs(Xf.shape[1])
        out = np.empty((self.n_trees, Xf.shape[0]), dtype=self.leaf_dtype)

        def one(j: int) -> None:
            _leaves(self.link[j], self.threshold[j], Xf, out[j])

        _map(one, list(range(self.n_trees)), n_jobs)
        return out

    def predict(self, X: np.ndarray, *, n_jobs: int = 1) -> np.ndarray:
        """The mean prediction of the trees (added in their order) at each row of ``X``."""
        L = self.leaves(X, n_jobs=n_jobs)
        acc = np.zeros(L.shape[1])
        for j in range(self.n_trees):
            acc += self.value[j][L[j]]
        return acc / self.n_trees


def candidate_leaves(
    forest: Forest,
    base: np.ndarray,
    column: int,
    candidates: np.ndarray,
    n_candidates: np.ndarray,
    *,
    trees: list[int] | None = None,
    out: np.ndarray | None = None,
    n_jobs: int = 1,
) -> np.ndarray:
    """``[T, m, K]``: the leaf of each tree for each candidate input of each row, in one descent
    per row and tree (:func:`_candidate_leaves`); only ``trees`` (default all) are written into
    ``out`` when given. Padding entries (``c >= n_candidates[i]``) are left as they are."""
    B = np.ascontiguousarray(base, dtype=np.float32)
    C = np.ascontiguousarray(candidates, dtype=np.float32)
    N = np.ascontiguousarray(n_candidates, dtype=np.int64)
    m, K = C.shape
    if B.ndim != 2 or B.shape[0] != m or N.shape != (m,):
        raise ValueError("base, candidates and n_candidates must have one row per state")
    forest.check_inputs(B.shape[1] + 1)
    if not 0 <= int(column) <= B.shape[1]:
        raise ValueError(f"column must be in [0, {B.shape[1]}], got {column}")
    if m and (N.min() < 1 or N.max() > K):
        raise ValueError(f"every row needs between 1 and {K} candidates")
    if np.any(np.diff(C, axis=1)[np.arange(K - 1)[None, :] < (N[:, None] - 1)] < 0):
        raise ValueError("the candidates of each row must be increasing")
    if out is None:
        out = np.zeros((forest.n_trees, m, K), dtype=forest.leaf_dtype)
    elif out.shape != (forest.n_trees, m, K) or out.dtype != forest.leaf_dtype:
        raise ValueError(f"out must be {forest.leaf_dtype.__name__}[{forest.n_trees}, {m}, {K}]")
    todo = list(range(forest.n_trees)) if trees is None else [int(j) for j in trees]
    if len(set(todo)) != len(todo) or not all(0 <= j < forest.n_trees for j in todo):
        raise ValueError(f"trees must be distinct indices in [0, {forest.n_trees}), got {todo}")

    def one(j: int) -> None:
        _candidate_leaves(forest.link[j], forest.threshold[j], B, int(column), C, N, out[j])

    _map(one, todo, n_jobs)
    return out


def best_candidates(
    forest: Forest, leaves: np.ndarray, n_candidates: np.ndarray, *, n_jobs: int = 1
) -> tuple[np.ndarray, np.ndarray]:
    """``(max_c Q, argmax_c)`` per row from the candidates' leaves (:func:`candidate_leaves`).

    ``Q`` is the mean of the trees' leaf values, added in tree order: the same numbers, bit for
    bit, as :meth:`Forest.predict` at the candidate inputs. Ties go to the first candidate.
    """
    N = np.ascontiguousarray(n_candidates, dtype=np.int64)
    if leaves.ndim != 3 or leaves.shape[0] != forest.n_trees or leaves.dtype != forest.leaf_dtype:
        raise ValueError(f"leaves must be {forest.leaf_dtype.__name__}[{forest.n_trees}, m, K]")
    m = leaves.shape[1]
    if N.shape != (m,) or (m and (N.min() < 1 or N.max() > leaves.shape[2])):
        raise ValueError(f"n_candidates must hold {m} counts in [1, {leaves.shape[2]}]")
    best_q = np.empty(m)
    best_k = np.empty(m, dtype=np.int64)
    parts = _chunks(m, 4 * max(1, n_jobs))

    def one(p: int) -> None:
        s = parts[p]
        _gather(forest.value, leaves[:, s], N[s], best_q[s], best_k[s])

    _map(one, list(range(len(parts))), n_jobs)
    return best_q, best_k
