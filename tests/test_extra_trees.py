"""The compiled Extra-Trees of the fitted-Q baselines (mopg.algorithms._extra_trees, docs/fqi.md)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from sklearn.ensemble import ExtraTreesRegressor

from mopg.algorithms import _extra_trees as ET
from mopg.algorithms import fqi as F
from mopg.domains.reservoir import Reservoir


def _data(n: int, seed: int = 0, F_: int = 3):
    rng = np.random.default_rng(seed)
    X = rng.random((n, F_)).astype(np.float32)
    truth = np.sin(3 * X[:, 0]) + X[:, 1] * X[:, 2]
    return X, truth + 0.1 * rng.standard_normal(n), truth


def test_leaves_hold_min_leaf_rows_and_predict_their_mean():
    X, y, _ = _data(5000)
    forest = ET.Forest.empty(X, 6, min_leaf=20).fit(y, list(range(6)), n_jobs=2)
    L = forest.leaves(X)
    np.testing.assert_array_equal(L, forest.leaf_of)  # the training rows' leaves are recorded
    for j in range(6):
        counts = np.bincount(L[j], minlength=forest.link.shape[1])
        leaves = forest.link[j, : forest.n_nodes[j], 0] < 0
        assert counts[: forest.n_nodes[j]][leaves].min() >= 20
        assert counts[: forest.n_nodes[j]][~leaves].sum() == 0  # rows end in leaves only
        sums = np.bincount(L[j], weights=y, minlength=counts.size)
        used = counts > 0
        np.testing.assert_allclose(forest.value[j][used], sums[used] / counts[used], rtol=1e-12)


@pytest.mark.parametrize("n", [800, 70_000])
def test_fully_grown_tree_interpolates_distinct_rows(n):
    # 70,000 rows with min_leaf 1 need 32-bit leaf indices (more than 65,535 nodes)
    X, y, _ = _data(n, seed=1)
    forest = ET.Forest.empty(X, 1, min_leaf=1).fit(y, [3])
    assert forest.leaf_dtype is (np.uint16 if n < 2**15 else np.uint32)
    np.testing.assert_array_equal(forest.leaf_of, forest.leaves(X))
    np.testing.assert_array_equal(forest.predict(X), y)


def test_constant_inputs_are_never_split():
    X, y, _ = _data(3000, seed=2, F_=4)
    X[:, 2] = 0.5
    forest = ET.Forest.empty(X, 4, min_leaf=5).fit(y, [1, 2, 3, 4])
    assert not np.any(forest.link[:, :, 0] == 2)


def test_forest_does_not_depend_on_threads_and_is_reproducible():
    X, y, _ = _data(4000, seed=3)
    a = ET.Forest.empty(X, 5, min_leaf=10).fit(y, [11, 12, 13, 14, 15], n_jobs=1)
    b = ET.Forest.empty(X, 5, min_leaf=10).fit(y, [11, 12, 13, 14, 15], n_jobs=2)
    c = ET.Forest.empty(X, 5, min_leaf=10).fit(y, [21, 12, 13, 14, 15], n_jobs=2)
    for name in ("link", "threshold", "value", "leaf_of", "n_nodes"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
    assert not np.array_equal(a.threshold[0], c.threshold[0])
    np.testing.assert_array_equal(a.threshold[1:], c.threshold[1:])  # one seed per tree


def test_as_accurate_as_scikit_learns_extra_trees():
    # the same algorithm with other random numbers: test errors against the noiseless truth of
    # 25 trees on 20,000 rows, at three seeds each; the means agree within 8 % (measured: 2.6 %)
    X, y, _ = _data(20_000, seed=4)
    Xt, _, truth = _data(20_000, seed=5)
    ours, theirs = [], []
    for s in range(3):
        seeds = list(range(100 * s, 100 * s + 25))
        f = ET.Forest.empty(X, 25, min_leaf=20).fit(y, seeds, n_jobs=2)
        ours.append(np.mean((f.predict(Xt) - truth) ** 2))
        sk = ExtraTreesRegressor(25, min_samples_leaf=20, max_features=1.0, random_state=s)
        theirs.append(np.mean((sk.fit(X, y).predict(Xt) - truth) ** 2))
    assert abs(np.mean(ours) / np.mean(theirs) - 1) < 0.08, (ours, theirs)


def test_refit_keeps_the_structure_and_follows_new_targets():
    X, y, _ = _data(5000, seed=6)
    forest = ET.Forest.empty(X, 4, min_leaf=25).fit(y, [1, 2, 3, 4])
    link, thr = forest.link.copy(), forest.threshold.copy()
    y2 = 3.0 * y - 1.0  # an affine change of the targets moves every leaf mean alike
    old = forest.predict(X)
    forest.refit(y2)
    np.testing.assert_array_equal(forest.link, link)
    np.testing.assert_array_equal(forest.threshold, thr)
    np.testing.assert_allclose(forest.predict(X), 3.0 * old - 1.0, rtol=1e-9, atol=1e-9)


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), K=st.integers(1, 7), min_leaf=st.integers(1, 40))
def test_one_descent_of_the_candidates_equals_row_by_row_prediction(seed, K, min_leaf):
    rng = np.random.default_rng(seed)
    X, y, _ = _data(1500, seed=seed % 1000)
    forest = ET.Forest.empty(X, 3, min_leaf=min_leaf).fit(y, list(rng.integers(0, 2**40, 3)))
    # thresholds that are float32 numbers, some of them candidates too: the boundary case
    # candidate == threshold (it goes left) is then exercised, as is a row's equal candidates
    forest.threshold[:] = forest.threshold.astype(np.float32)
    on_release = forest.threshold[forest.link[:, :, 0] == 1]
    m = 200
    base = rng.random((m, 2)).astype(np.float32)
    pool = np.concatenate([np.arange(8) / 8.0, on_release[:20]])
    cand = np.sort(rng.choice(pool, (m, K)), axis=1).astype(np.float32)
    n = rng.integers(1, K + 1, m)
    leaves = ET.candidate_leaves(forest, base, 1, cand, n, n_jobs=2)
    q, k = ET.best_candidates(forest, leaves, n, n_jobs=2)
    rows = [np.array([base[i, 0], cand[i, c], base[i, 1]]) for i in range(m) for c in range(n[i])]
    pred = forest.predict(np.array(rows, dtype=np.float32))
    off = np.concatenate([[0], np.cumsum(n)])
    for i in range(m):
        p = pred[off[i] : off[i + 1]]
        assert q[i] == p.max() and k[i] == int(np.argmax(p))  # bit for bit, first of ties


def test_candidate_input_errors():
    X, y, _ = _data(500)
    forest = ET.Forest.empty(X, 1, min_leaf=5).fit(y, [0])
    base = np.zeros((2, 2), np.float32)
    with pytest.raises(ValueError, match="column must be in"):
        ET.candidate_leaves(forest, base, 3, np.zeros((2, 2)), np.array([2, 2]))
    with pytest.raises(ValueError, match="take 3 inputs, got rows of 4"):
        ET.candidate_leaves(forest, np.zeros((2, 3)), 1, np.zeros((2, 2)), np.array([2, 2]))
    with pytest.raises(ValueError, match="take 3 inputs"):
        forest.predict(np.zeros((4, 2)))
    leaves = ET.candidate_leaves(forest, base, 1, np.zeros((2, 2)), np.array([2, 2]))
    with pytest.raises(ValueError, match="n_candidates must hold 2 counts in"):
        ET.best_candidates(forest, leaves, np.array([2, 3]))
    with pytest.raises(ValueError, match="one target per training row"):
        forest.refit(y[:-1])
    with pytest.raises(ValueError, match="distinct indices"):
        forest.grow(y, [0, 0], [1, 2])
    with pytest.raises(ValueError, match="one seed per grown tree"):
        forest.grow(y, [0], [1, 2])
    with pytest.raises(ValueError, match="increasing"):
        ET.candidate_leaves(forest, base, 1, np.array([[0.5, 0.2], [0.1, 0.2]]), np.array([2, 2]))
    with pytest.raises(ValueError, match="between 1 and 2"):
        ET.candidate_leaves(forest, base, 1, np.zeros((2, 2)), np.array([0, 2]))
    with pytest.raises(ValueError, match="one target per training row"):
        forest.grow(y[:10], [0], [1])
    with pytest.raises(ValueError, match="min_leaf"):
        ET.Forest.empty(X, 1, min_leaf=0)


# --------------------------------------------------------------------------------------------
# in the fitted-Q baselines
# --------------------------------------------------------------------------------------------
def test_candidate_groups_give_the_greedy_of_the_forest():
    # _Groups (sorted for locality, results back in the caller's order) against greedy(), which
    # predicts every candidate pair row by row with Forest.predict
    dom = Reservoir(q=3)
    rng = np.random.default_rng(0)
    grid = F.make_release_grid()
    Xtr = np.column_stack([rng.uniform(0, 200, 3000), rng.uniform(0, 160, 3000),
                           rng.dirichlet(np.ones(3), 3000)]).astype(np.float32)  # fmt: skip
    ytr = np.sin(Xtr[:, 0] / 30) * Xtr[:, 1] / 100 + Xtr[:, 2] - Xtr[:, 4] * Xtr[:, 1] / 80
    forest = ET.Forest.empty(Xtr, 4, min_leaf=10).fit(ytr, [5, 6, 7, 8], n_jobs=2)
    s, W = rng.uniform(0, 200, 400), rng.dirichlet(np.ones(3), 400)
    groups = F._Groups.build(dom, s, grid, W, sort=True)
    assert groups.order is not None
    got = groups.best(forest, groups.leaves(forest, n_jobs=2), 2)
    want = F.greedy(dom, lambda Z: forest.predict(Z.astype(np.float32)), s, grid, W)
    for a, b in zip(got, want, strict=True):
        np.testing.assert_array_equal(a, b)


TINY = dict(n_samples=500, n_iterations=4, n_estimators=6, min_samples_leaf=5, horizon=10,
            eval_episodes=100, n_jobs=2, regressor="compiled")  # fmt: skip


@pytest.mark.parametrize("period", [1, 3])
def test_compiled_mofqi_reproducible_and_thread_independent(period):
    dom = Reservoir(q=3)
    kw = dict(TINY, n_tuples=1500, regrow_period=period)

    def run(seed, n_jobs):
        return F.mofqi(dom, weights=F.weight_grid(3, 2), release_grid=F.make_release_grid(),
                       rng=np.random.default_rng(seed), **{**kw, "n_jobs": n_jobs})  # fmt: skip

    a, b, c = run(7, 2), run(7, 1), run(8, 2)
    np.testing.assert_array_equal(a.theta, b.theta)
    np.testing.assert_array_equal(a.J, b.J)
    assert not np.array_equal(a.theta, c.theta)


def test_compiled_fqi_trades_flooding_for_irrigation():
    dom = Reservoir(q=2)
    res = F.fqi(dom, weights=np.array([[1.0, 0.0], [0.0, 1.0]]), release_grid=F.make_release_grid(),
                rng=np.random.default_rng(0), **{**TINY, "n_samples": 1500, "n_iterations": 6,
                                                  "n_estimators": 10, "eval_episodes": 300})  # fmt: skip
    J_flood, J_irr = res.J
    assert J_flood[0] > J_irr[0] + 0.5 and J_irr[1] > J_flood[1] + 0.2, res.J


def test_regrow_schedule_and_reused_leaves(monkeypatch):
    # fit k grows the trees j = k (mod p) (all at the first fit) and refits every leaf; reusing
    # the kept trees' candidate leaves gives, bit for bit, the run that recomputes them all
    dom = Reservoir(q=3)
    kw = dict(TINY, n_tuples=1500, regrow_period=3, n_iterations=5)

    def run():
        return F.mofqi(dom, weights=F.weight_grid(3, 2), release_grid=F.make_release_grid(),
                       rng=np.random.default_rng(3), **kw)  # fmt: skip

    grown, refits = [], []
    grow, refit, leaves = ET.Forest.grow, ET.Forest.refit, F._Groups.leaves
    monkeypatch.setattr(ET.Forest, "grow", lambda f, y, t, *a, **k: (grown.append(list(t)),
                                                                      grow(f, y, t, *a, **k))[1])  # fmt: skip
    monkeypatch.setattr(
        ET.Forest, "refit", lambda f, *a, **k: (refits.append(1), refit(f, *a, **k))[1]
    )
    ref = run()
    assert grown == [list(range(6)), [1, 4], [2, 5], [0, 3], [1, 4]] and len(refits) == 5
    monkeypatch.setattr(F._Groups, "leaves",
                        lambda g, f, trees=None, out=None, n_jobs=1: leaves(g, f, out=out, n_jobs=n_jobs))  # fmt: skip
    again = run()
    np.testing.assert_array_equal(ref.theta, again.theta)
    np.testing.assert_array_equal(ref.J, again.J)
    other = F.mofqi(dom, weights=F.weight_grid(3, 2), release_grid=F.make_release_grid(),
                    rng=np.random.default_rng(3), **{**kw, "regrow_period": 1})  # fmt: skip
    assert not np.array_equal(ref.theta, other.theta)


def test_regrow_period_needs_the_compiled_regressor():
    dom = Reservoir(q=2)
    kw = dict(TINY, regressor="sklearn", regrow_period=2)
    with pytest.raises(ValueError, match="regrow_period > 1 needs regressor='compiled'"):
        F.fqi(dom, weights=np.array([[1.0, 0.0]]), release_grid=F.make_release_grid(),
              rng=np.random.default_rng(0), **kw)  # fmt: skip
    with pytest.raises(ValueError, match="unknown regressor 'xgb'"):
        F.fqi(dom, weights=np.array([[1.0, 0.0]]), release_grid=F.make_release_grid(),
              rng=np.random.default_rng(0), **{**TINY, "regressor": "xgb"})  # fmt: skip
