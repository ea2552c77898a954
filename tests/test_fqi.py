"""FQI and MOFQI on the reservoir (docs/methods.md §11).

Data collection, determinism and sanity of the policies. Sizes are tiny (a few hundred
transitions, a handful of trees) so the module runs in seconds; the properties checked are ones
that hold by wide margins at these sizes.
"""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("sklearn")

from mopg.algorithms import fqi as F
from mopg.domains.reservoir import Reservoir
from mopg.experiments.algorithms import run_mofqi
from mopg.experiments.configs import algorithm_config

TINY = dict(
    n_samples=1500,
    n_iterations=6,
    n_estimators=10,
    min_samples_leaf=5,
    horizon=10,
    eval_episodes=300,
    n_jobs=2,
)


def _grid() -> np.ndarray:
    return F.make_release_grid(10.0, 160.0)


# --------------------------------------------------------------------------------------------
# data collection
# --------------------------------------------------------------------------------------------
def _slow_collect(domain: Reservoir, s0, u, eps, grid):
    """One episode, one step at a time: list the candidate releases, pick one by ``u``."""
    rows = []
    for e in range(u.shape[0]):
        s = float(s0[e])
        for t in range(u.shape[1]):
            a_lo, a_hi = max(s - 100.0, 0.0), s
            allowed = sorted({a_lo, a_hi, *(float(g) for g in grid if a_lo <= g <= a_hi)})
            a = allowed[min(int(np.floor(u[e, t] * len(allowed))), len(allowed) - 1)]
            s_next, r = domain.transition(np.array([[s]]), np.array([[a]]), np.array([[eps[e, t]]]))
            rows.append((s, a, r[0].copy(), float(s_next[0, 0])))
            s = float(s_next[0, 0])
    return rows


@pytest.mark.parametrize("q", [2, 3])
def test_collection_equals_slow_loop_twin(q):
    dom = Reservoir(q=q).learning(horizon=7)
    rng = np.random.default_rng(11)
    E, H = 40, 7
    s0 = rng.uniform(0, 160, size=E)
    s0[:4] = [0.0, 160.0, 250.0, 30.0]  # empty, full, beyond max(grid) + 100, on the grid
    u = rng.random((E, H))
    u[0, :] = 1.0 - 1e-16  # the top admissible release
    eps = rng.normal(40, 10, size=(E, H))
    eps[1, 0] = -5.0  # a negative inflow: s' = max(·, 0)
    grid = _grid()
    fast = F.collect_from_draws(dom, s0, u, eps, grid)
    slow = _slow_collect(dom, s0, u, eps, grid)
    assert len(fast) == E * H
    np.testing.assert_array_equal(fast.s, [row[0] for row in slow])
    np.testing.assert_array_equal(fast.a, [row[1] for row in slow])
    np.testing.assert_array_equal(fast.r, np.array([row[2] for row in slow]))
    np.testing.assert_array_equal(fast.s_next, [row[3] for row in slow])


def test_collect_learning_physics_and_admissible_releases():
    dom = Reservoir(q=2)
    data = F.collect(dom, n_samples=995, horizon=10, release_grid=_grid(),
                     rng=np.random.default_rng(0))  # fmt: skip
    assert len(data) == 995  # the last of the 100 episodes is cut short
    s0 = data.s[::10]
    assert s0.min() >= 0 and s0.max() <= 160  # learning protocol: s0 ~ U(0, 160)
    assert np.all(data.a >= np.maximum(data.s - 100, 0)) and np.all(data.a <= data.s)
    on_grid = np.isin(data.a, _grid())
    bound = (data.a == data.s) | (data.a == np.maximum(data.s - 100, 0))
    assert np.all(on_grid | bound) and on_grid.mean() > 0.5
    assert np.all(data.r <= 0)  # raw rewards, no (printed) penalty bonus
    np.testing.assert_array_equal(data.s[1:10], data.s_next[:9])  # consecutive steps chain


def test_greedy_over_the_admissible_candidates():
    dom = Reservoir(q=2)
    grid = _grid()
    s = np.array([0.0, 3.0, 55.0, 130.0, 300.0])

    def q_fn(X):  # prefers the largest release: the argmax is the top admissible one
        return X[:, 1].astype(float)

    v, a = F.greedy(dom, q_fn, s, grid)
    np.testing.assert_array_equal(a, s)  # "release everything" is a candidate
    np.testing.assert_array_equal(v, s)
    _, a = F.greedy(dom, lambda X: -X[:, 1].astype(float), s, grid)
    np.testing.assert_array_equal(a, [0.0, 0.0, 0.0, 30.0, 200.0])  # the lower bound
    _, a = F.greedy(dom, lambda X: -np.abs(X[:, 1] - 47.0), s, grid)  # nearest to 47
    np.testing.assert_array_equal(a, [0.0, 3.0, 50.0, 50.0, 200.0])


def test_evaluate_tables_matches_step_loop():
    dom = Reservoir(q=3)
    sg = F.make_storage_grid(0.5, 200.0)
    tables = np.stack([np.full(sg.size, 50.0), np.maximum(sg - 40.0, 0.0)])
    J = F.evaluate_tables(dom, sg, tables, episodes=50, rng=np.random.default_rng(3))
    rng = np.random.default_rng(3)
    ev = dom.evaluation()
    s0 = ev.reset(50, rng)
    eps = [rng.normal(40, 10, size=(50, 1)) for _ in range(ev.horizon)]
    for p in range(2):
        s, total = s0.copy(), np.zeros(3)
        for t in range(ev.horizon):
            a = tables[p][np.clip(np.rint(s[:, 0] / 0.5).astype(int), 0, sg.size - 1)][:, None]
            s, r = ev.transition(s, a, eps[t])
            total += r.sum(0)
        np.testing.assert_allclose(J[p], total / (50 * ev.horizon), rtol=1e-12)


def test_deterministic_prediction_equals_sklearn():
    from sklearn.ensemble import ExtraTreesRegressor

    rng = np.random.default_rng(0)
    X = rng.uniform(0, 100, size=(500, 2)).astype(np.float32)
    y = np.sin(X[:, 0] / 10) + X[:, 1] / 50
    forest = ExtraTreesRegressor(n_estimators=7, random_state=1).fit(X, y)
    Z = rng.uniform(0, 100, size=(300, 2))
    for n_jobs in (1, 2, 3):
        np.testing.assert_allclose(F._predict(forest, Z, n_jobs), forest.predict(Z), rtol=1e-12)


def test_direct_trees_are_those_of_extra_trees_regressor():
    """``_fit`` builds the trees ``ExtraTreesRegressor(random_state=seed)`` builds, bit for bit."""
    from sklearn.ensemble import ExtraTreesRegressor

    rng = np.random.default_rng(2)
    X = np.column_stack([rng.uniform(0, 160, 800), rng.uniform(0, 1, (800, 2))]).astype(np.float32)
    y = np.sin(X[:, 0] / 20) + X[:, 1] - X[:, 2] ** 2 + rng.normal(0, 0.1, 800)
    opts = F._TreeOptions(n_estimators=6, min_samples_leaf=5, max_features=1.0, n_jobs=2)
    ref = ExtraTreesRegressor(n_estimators=6, min_samples_leaf=5, max_features=1.0,
                              bootstrap=False, random_state=12345).fit(X, y)  # fmt: skip
    for threads in (1, 2):
        forest = F._fit(X, y, opts, 12345, threads)
        for a, b in zip(forest.trees, ref.estimators_, strict=True):
            np.testing.assert_array_equal(a.tree_.threshold, b.tree_.threshold)
            np.testing.assert_array_equal(a.tree_.feature, b.tree_.feature)
            np.testing.assert_array_equal(a.tree_.value, b.tree_.value)


def test_prediction_does_not_depend_on_the_number_of_threads():
    """The trees are summed in fixed groups (not one per thread): bit for bit the same sums."""
    rng = np.random.default_rng(4)
    X = np.column_stack([rng.uniform(0, 160, 600), rng.uniform(0, 160, 600)]).astype(np.float32)
    y = np.sin(X[:, 0] / 25) - X[:, 1] / 80 + rng.normal(0, 0.1, 600)
    forests = [F._fit(X, y, F._TreeOptions(7, 5, 1.0, n_jobs), 3, n_jobs) for n_jobs in (1, 2, 3)]
    Z = rng.uniform(0, 160, size=(400, 2))
    ref = F._predict(forests[0], Z, 1)
    for forest in forests:
        for n_jobs in (1, 2, 3):
            np.testing.assert_array_equal(F._predict(forest, Z, n_jobs), ref)


def test_fqi_and_mofqi_do_not_depend_on_n_jobs():
    dom = Reservoir(q=2)
    kw = dict(TINY, n_samples=400, n_iterations=3, n_estimators=5, eval_episodes=50)
    for algo, extra in ((F.fqi, {}), (F.mofqi, {"n_tuples": 800})):
        one, two = (
            algo(
                dom,
                weights=F.weight_grid(2, 2),
                release_grid=_grid(),
                rng=np.random.default_rng(5),
                **{**kw, "n_jobs": n},
                **extra,
            )
            for n in (1, 2)
        )
        np.testing.assert_array_equal(one.theta, two.theta)
        np.testing.assert_array_equal(one.J, two.J)


def test_deduplicated_prediction_is_bit_identical():
    rng = np.random.default_rng(5)
    X = np.column_stack([rng.uniform(0, 160, 2000), rng.choice(np.arange(0, 170, 10), 2000)])
    X = X.astype(np.float32)
    y = np.cos(X[:, 0] / 30) * X[:, 1] / 100 + rng.normal(0, 0.05, 2000)
    opts = F._TreeOptions(n_estimators=8, min_samples_leaf=10, max_features=1.0, n_jobs=2)
    forest = F._fit(X, y, opts, 7, 1)
    # queries: the data, exact thresholds (ties go left), their float32 neighbours, duplicates
    thr = np.concatenate([t.tree_.threshold[t.tree_.feature >= 0] for t in forest.trees])
    s = np.concatenate([X[:, 0], thr.astype(np.float32), np.nextafter(thr.astype(np.float32), 1e9)])
    Z = np.column_stack([s, rng.choice(np.arange(0, 170, 10), s.size)]).astype(np.float32)
    Z = np.vstack([Z, Z[:500]])
    plain = F._predict(forest, Z, 2)
    for threads in (1, 2):
        np.testing.assert_array_equal(F._predict(forest, Z, 2, dedupe=True, threads=threads), plain)
    np.testing.assert_allclose(plain, np.mean([t.predict(Z) for t in forest.trees], 0), rtol=1e-12)
    key = forest.cell_keys(Z)
    assert key is not None and np.unique(key).size < Z.shape[0]


def test_sorted_candidate_rows_give_the_same_greedy_values():
    dom = Reservoir(q=3)
    rng = np.random.default_rng(0)
    s = rng.uniform(0, 200, 300)
    W = rng.dirichlet(np.ones(3), 300)
    plain = F._CandidateRows.build(dom, s, _grid(), W)
    sorted_ = F._CandidateRows.build(dom, s, _grid(), W, sort=True)
    assert sorted_.order is not None

    def q_fn(X):
        return np.sin(X[:, 0].astype(float) / 7) * X[:, 1] + X[:, 2] * X[:, 4]

    for a, b in zip(plain.best(q_fn(plain.X)), sorted_.best(q_fn(sorted_.X)), strict=True):
        np.testing.assert_array_equal(a, b)


# --------------------------------------------------------------------------------------------
# the algorithms
# --------------------------------------------------------------------------------------------
W_EXTREMES = np.array([[1.0, 0.0], [0.0, 1.0]])


def test_fqi_reproducible_from_the_seed():
    dom = Reservoir(q=2)
    kw = dict(TINY, n_samples=600, n_iterations=3, n_estimators=4, eval_episodes=100)
    a = F.fqi(dom, weights=W_EXTREMES, release_grid=_grid(), rng=np.random.default_rng(7), **kw)
    b = F.fqi(dom, weights=W_EXTREMES, release_grid=_grid(), rng=np.random.default_rng(7), **kw)
    c = F.fqi(dom, weights=W_EXTREMES, release_grid=_grid(), rng=np.random.default_rng(8), **kw)
    np.testing.assert_array_equal(a.theta, b.theta)
    np.testing.assert_array_equal(a.J, b.J)
    assert not np.array_equal(a.theta, c.theta)
    assert a.samples == 600 and a.iterations == 2 * 3 and a.theta.shape == (2, 401)


def test_mofqi_reproducible_from_the_seed():
    dom = Reservoir(q=3)
    W = F.weight_grid(3, 2)
    kw = dict(TINY, n_samples=500, n_tuples=1500, n_iterations=3, n_estimators=4,
              eval_episodes=100)  # fmt: skip
    a = F.mofqi(dom, weights=W, release_grid=_grid(), rng=np.random.default_rng(7), **kw)
    b = F.mofqi(dom, weights=W, release_grid=_grid(), rng=np.random.default_rng(7), **kw)
    np.testing.assert_array_equal(a.theta, b.theta)
    np.testing.assert_array_equal(a.J, b.J)
    assert a.J.shape == (6, 3) and a.samples == 500 and a.extra["n_tuples"] == 1500


@pytest.mark.parametrize("seed", [0, 1])
def test_fqi_extreme_weights_trade_flooding_for_irrigation(seed):
    dom = Reservoir(q=2)
    res = F.fqi(dom, weights=W_EXTREMES, release_grid=_grid(),
                rng=np.random.default_rng(seed), **TINY)  # fmt: skip
    J_flood, J_irr = res.J  # rows: weight (1, 0) then (0, 1)
    assert J_flood[0] > J_irr[0] + 0.5, res.J  # (1, 0) floods less
    assert J_irr[1] > J_flood[1] + 0.2, res.J  # (0, 1) irrigates better


@pytest.mark.parametrize("seed", [0, 1])
def test_mofqi_returns_move_with_the_weight(seed):
    dom = Reservoir(q=2)
    W = F.weight_grid(2, 4)  # w1 = 0, 0.25, ..., 1 (weight of flooding)
    res = F.mofqi(dom, weights=W, n_tuples=4 * TINY["n_samples"], release_grid=_grid(),
                  rng=np.random.default_rng(seed), **TINY)  # fmt: skip
    J1, J2 = res.J[:, 0], res.J[:, 1]
    # the ends are ordered by wide margins ...
    assert J1[-1] > J1[0] + 0.5 and J2[0] > J2[-1] + 0.2, res.J
    # ... and in between the trade-off J1 − J2 (flooding against irrigation) rises with the
    # flooding weight, monotone in rank up to a swap (Spearman's rho; no ties at these sizes)
    trade = J1 - J2
    rank = np.argsort(np.argsort(trade))
    rho = np.corrcoef(rank, np.arange(len(W)))[0, 1]
    assert rho >= 0.6, res.J


# --------------------------------------------------------------------------------------------
# configuration
# --------------------------------------------------------------------------------------------
def _defaults(q: int, algo: str) -> dict:
    """What ``mopg run damQ fqi|mofqi`` runs with (experiments.defaults over the configs)."""
    return algorithm_config(Reservoir(q=q), algo).to_dict()


@pytest.mark.parametrize("q", [2, 3])
def test_defaults_hold_every_size(q):
    f, m = _defaults(q, "fqi"), _defaults(q, "mofqi")
    for key in ("n_samples", "n_iterations", "n_estimators", "min_samples_leaf", "gamma",
                "release_step", "eval_episodes", "horizon", "storage_step", "n_jobs"):  # fmt: skip
        assert key in f and key in m
    assert "n_tuples" in m and "n_tuples" not in f
    assert set(f) < set(m)
    assert m["n_jobs"] <= 2


def test_dam3_fqi_defaults_are_the_faster_ones():
    # docs/fqi.md "Faster dam3 FQI": 10 iterations of 30 trees on dam3; dam2 and MOFQI unchanged
    assert (_defaults(3, "fqi")["n_iterations"], _defaults(3, "fqi")["n_estimators"]) == (10, 30)
    for q, algo in ((2, "fqi"), (2, "mofqi"), (3, "mofqi")):
        cfg = _defaults(q, algo)
        assert (cfg["n_iterations"], cfg["n_estimators"], cfg["min_samples_leaf"]) == (20, 50, 50)


def test_dam3_mofqi_defaults_use_the_compiled_trees():
    # docs/fqi.md "Compiled trees for dam3 MOFQI": every other default keeps scikit-learn's trees
    m3 = _defaults(3, "mofqi")
    assert (m3["regressor"], m3["regrow_period"]) == ("compiled", 4)
    for q, algo in ((2, "fqi"), (3, "fqi"), (2, "mofqi")):
        cfg = _defaults(q, algo)
        assert (cfg["regressor"], cfg["regrow_period"]) == ("sklearn", 1)


def test_run_rejects_unknown_keys_and_bad_input():
    dom = Reservoir(q=2)
    with pytest.raises(ValueError, match="unknown config key"):
        algorithm_config(dom, "fqi", n_tuple=5)
    with pytest.raises(ValueError, match="strictly increasing"):
        F.fqi(dom, weights=W_EXTREMES, release_grid=np.array([5.0, 10.0, 7.0]),
              rng=np.random.default_rng(0), **TINY)  # fmt: skip
    with pytest.raises(ValueError, match="sum to 1"):
        F.fqi(dom, weights=np.array([[0.5, 0.6]]), release_grid=_grid(),
              rng=np.random.default_rng(0), **TINY)  # fmt: skip
    with pytest.raises(ValueError, match="n_samples"):
        F.fqi(dom, weights=W_EXTREMES, release_grid=_grid(), rng=np.random.default_rng(0),
              **{**TINY, "n_samples": 0})  # fmt: skip


def test_run_from_config_tiny():
    dom = Reservoir(q=2)
    cfg = {"n_samples": 400, "n_iterations": 2, "n_estimators": 3, "eval_episodes": 50,
           "weight_divisions": 2, "n_tuples": 800, "storage_step": 1.0}  # fmt: skip
    res = run_mofqi(dom, algorithm_config(dom, "mofqi", **cfg), setting="sampled", seed=3)
    assert res.algorithm == "mofqi" and res.J.shape == (3, 2) and res.theta.shape == (3, 201)
    np.testing.assert_array_equal(res.extra["weights"], F.weight_grid(2, 2))
