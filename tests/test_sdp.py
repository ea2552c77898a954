"""Tests of the SDP reference front of the reservoir (mopg.algorithms.sdp, docs/methods.md §10).

Fast tests use small grids and few evaluation episodes; the default-grid checks and the grid
convergence of the acceptance criterion are marked ``slow``.

Bounds used for the extremes (per-step averages over H = 100 steps, inflow ε ~ N(40, 10²)):

* flooding: the next storage is ``s' = s + ε − ã ≥ ε`` (``ã ≤ s``), so every policy floods at
  least ``E max(ε − 50, 0) = 10 φ(1) − 10 (1 − Φ(1)) = 0.83315`` per step, and releasing
  everything attains it — the flooding-only policy must sit at ``J1 ≈ −0.8332``;
* irrigation: ``Σ_t ã_t = s0 + Σ_t ε_t − s_H`` and ``s_H ≥ ε_{H−1}``, so the mean deficit is at
  least ``50 − (E s0 + (H − 1)·40)/H = 9.6274`` for any policy (``E s0`` = the mean of the ten
  evaluation storages) — the irrigation-only policy must sit at ``J2 ≈ −9.627``.
"""

from __future__ import annotations

import json
import math
from dataclasses import fields, replace

import numpy as np
import pytest

from mopg import metrics
from mopg.algorithms import sdp
from mopg.domains.reservoir import EVALUATION_S0, Reservoir
from mopg.results import Result

FLOOD_MIN = 10.0 * (math.exp(-0.5) / math.sqrt(2 * math.pi)) - 10.0 * 0.5 * math.erfc(
    1 / math.sqrt(2)
)  # E max(ε − 50, 0) = 0.833155
IRR_MIN = 50.0 - (EVALUATION_S0.mean() + 99 * 40.0) / 100.0  # 9.6274

SMALL = {"storage_nodes": 41, "release_nodes": 21, "inflow_nodes": 11}


def strictly_dominated(J: np.ndarray) -> np.ndarray:
    """Rows of J (maximised) that another row dominates (>= everywhere, > somewhere).

    Identical rows (two weights with the same policy) do not dominate each other.
    """
    ge = np.all(J[None, :, :] >= J[:, None, :], axis=2)  # ge[i, j]: row j >= row i
    gt = np.any(J[None, :, :] > J[:, None, :], axis=2)
    return np.any(ge & gt, axis=1)


@pytest.fixture(scope="module")
def small_fronts(tmp_path_factory) -> dict[int, Result]:
    cache = tmp_path_factory.mktemp("sdp-cache")
    return {
        q: sdp.sdp_front(Reservoir(q=q), **SMALL, eval_episodes=2000, seed=3, cache_dir=cache)
        for q in (2, 3)
    }


# --------------------------------------------------------------------------------------------
# the model and the solver against slow loop twins
# --------------------------------------------------------------------------------------------
def _loop_candidates(dom: Reservoir, s: float, ygrid: np.ndarray) -> list[float]:
    """Candidate releases at storage ``s`` in the documented order (grid, minimum, kinks)."""
    cap = min(s, dom.s_min_rel)
    ys = [float(y) for y in ygrid if y < cap] + [cap]
    ys += [min(max(s - a, 0.0), cap) for a in sdp.kink_releases(dom)]
    return [s - y for y in ys]


def _loop_backup(dom, grid, ygrid, eps, prob, w_scaled, v, beta):
    """One Bellman backup by scalar loops: ``Q[j][c]`` for every storage node and candidate."""
    Q = []
    for j, s in enumerate(grid):
        row = []
        for a in _loop_candidates(dom, float(s), ygrid):
            total = 0.0
            for e, p in zip(eps, prob, strict=True):
                s_next, r = dom.transition(np.array([[s]]), np.array([[a]]), np.array([[e]]))
                x = min(max(float(s_next[0, 0]), grid[0]), grid[-1])
                total += p * (float(r[0] @ w_scaled) + beta * float(np.interp(x, grid, v)))
            row.append(total)
        Q.append(row)
        del j
    return Q


@pytest.mark.parametrize("q", [2, 3, 4])
def test_bellman_backup_equals_loop_twin(q):
    dom = Reservoir(q=q)
    S, R, E = 9, 5, 4
    model = sdp.build_model(dom, storage_nodes=S, release_nodes=R, inflow_nodes=E, storage_max=160)
    grid, ygrid = model.grid, sdp.post_release_grid(dom, R)
    eps, prob = sdp.inflow_quadrature(dom, E)
    rng = np.random.default_rng(q)
    W = rng.dirichlet(np.ones(q), size=2)
    scale = sdp.objective_scale(dom)
    v = rng.normal(size=(S, 2)) * 5.0
    fast = sdp.bellman(model, sdp.scalarised_rewards(model, W, scale), v, 0.9)  # (S, C, 2)
    for k in range(2):
        slow = _loop_backup(dom, grid, ygrid, eps, prob, W[k] / scale, v[:, k], 0.9)
        for j in range(S):
            vals = fast[j, model.valid[j], k]
            assert np.allclose(vals, slow[j], rtol=1e-12, atol=1e-10), (q, k, j)
        assert np.all(np.isneginf(fast[~model.valid, k]))
    # the candidate releases are exactly the loop's, all feasible
    for j, s in enumerate(grid):
        assert np.allclose(model.releases[j, model.valid[j]], _loop_candidates(dom, s, ygrid))
    lo = np.maximum(grid - dom.s_min_rel, 0.0)[:, None]
    ok = model.valid
    assert np.all(model.releases[ok] >= np.broadcast_to(lo, ok.shape)[ok] - 1e-12)
    assert np.all(model.releases[ok] <= np.broadcast_to(grid[:, None], ok.shape)[ok] + 1e-12)


def test_single_objective_policies_are_the_known_ones():
    """Flooding only: release everything. Irrigation only: release the demand, never waste.

    The storage grid (spacing 1.25) and the post-release grid (spacing 5) are chosen so that a
    release of exactly 50 is not on the grid at most storages: the kink candidate provides it.
    """
    dom = Reservoir(q=2)
    pol = sdp.sdp_policies(
        dom, [[0.0, 1.0], [1.0, 0.0]], storage_nodes=161, release_nodes=21, inflow_nodes=11
    )
    s = pol.grid
    assert np.array_equal(pol.tables[0], np.maximum(np.minimum(s, 50.0), s - 100.0))
    assert np.array_equal(pol.tables[1], s)
    no_kink = sdp.sdp_policies(
        dom, [[0.0, 1.0]], storage_nodes=161, release_nodes=21, inflow_nodes=11, kinks=False
    )
    assert not np.array_equal(no_kink.tables[0], pol.tables[0])


def _loop_value_iteration(dom, W, *, S, R, E, storage_max, beta, tol):
    """Plain value iteration with the loop backup, one weight at a time; returns tables[W, S]."""
    model = sdp.build_model(
        dom, storage_nodes=S, release_nodes=R, inflow_nodes=E, storage_max=storage_max
    )
    grid, ygrid = model.grid, sdp.post_release_grid(dom, R)
    eps, prob = sdp.inflow_quadrature(dom, E)
    scale = sdp.objective_scale(dom)
    tables = []
    for w in W:
        v = np.zeros(S)
        for _ in range(5000):
            Q = _loop_backup(dom, grid, ygrid, eps, prob, w / scale, v, beta)
            v_new = np.array([max(row) for row in Q])
            diff = v_new - v
            v = v_new
            if diff.max() - diff.min() < tol:
                break
        Q = _loop_backup(dom, grid, ygrid, eps, prob, w / scale, v, beta)
        rows = zip(grid, Q, strict=True)
        tables.append([_loop_candidates(dom, s, ygrid)[int(np.argmax(r))] for s, r in rows])
    return np.array(tables)


def test_solver_equals_loop_value_iteration():
    dom = Reservoir(q=2)
    W = np.array([[1.0, 0.0], [0.5, 0.5], [0.0, 1.0]])
    kw = {"S": 7, "R": 4, "E": 3, "storage_max": 120.0}
    pol = sdp.sdp_policies(
        dom, W, storage_nodes=7, release_nodes=4, inflow_nodes=3, storage_max=120.0,
        criterion="discounted", discount=0.9, tie_break=0.0, tolerance=1e-11,
    )  # fmt: skip
    slow = _loop_value_iteration(dom, W, beta=0.9, tol=1e-11, **kw)
    assert pol.converged
    assert np.allclose(pol.tables, slow, atol=1e-9)


def test_relative_value_iteration_converges_and_matches_long_discount():
    dom = Reservoir(q=2)
    W = sdp.default_weights(2)
    common = {"storage_nodes": 41, "release_nodes": 21, "inflow_nodes": 11}
    avg = sdp.sdp_policies(dom, W, criterion="average", **common)
    assert avg.converged and avg.iterations < 1000
    # the RVI gain is the optimal average of the normalised scalarised reward; (1 − γ) V of a
    # long discount tends to it, up to (1 − γ) times the bias (the worth of the stored water,
    # a few tens of normalised units): 1e-4 · 30 = 3e-3
    disc = sdp.sdp_policies(dom, W, criterion="discounted", discount=0.9999, **common)
    assert np.allclose(avg.gain, disc.gain, atol=5e-3)
    assert np.all(np.diff(avg.gain) > 0)  # the flooding-heavy end has the larger (less negative)
    # w = (1, 0) (pulled by the tie-break to (0.9995, 0.0005)): release everything, so the gain
    # is about −E max(ε − 50, 0)/c1 (the model's flooding, 11 inflow cells, is 2 % low)
    assert avg.gain[-1] == pytest.approx(-FLOOD_MIN / 2.0, abs=0.015)


def test_inflow_quadrature():
    dom = Reservoir(q=2)
    exact_flood = FLOOD_MIN  # E max(ε − 50, 0)
    errors = {}
    for rule in ("equiprobable", "gauss-hermite"):
        for E in (1, 5, 21, 81):
            eps, p = sdp.inflow_quadrature(dom, E, rule)
            assert eps.shape == p.shape == (E,) and np.all(np.diff(eps) > 0)
            assert p.sum() == pytest.approx(1.0)
            assert p @ eps == pytest.approx(40.0)
            var = p @ (eps - 40.0) ** 2
            if rule == "gauss-hermite" and E > 1:
                assert var == pytest.approx(100.0)
            if rule == "equiprobable":  # σ² minus the within-cell variance
                assert var < 100.0 and (E < 81 or var > 99.5)
            errors[rule, E] = abs(p @ np.maximum(eps - 50.0, 0.0) - exact_flood)
    # the equiprobable rule is exact on each cell's linear pieces: fast on the flooding kink
    assert errors["equiprobable", 81] < 1e-3 < errors["gauss-hermite", 81]
    # and it agrees with the exact cell means of a large Monte-Carlo sample
    rng = np.random.default_rng(0)
    x = np.sort(rng.normal(40.0, 10.0, size=2_000_000))
    eps, _ = sdp.inflow_quadrature(dom, 4)
    assert np.allclose(eps, x.reshape(4, -1).mean(axis=1), atol=0.02)
    with pytest.raises(ValueError, match="quadrature"):
        sdp.inflow_quadrature(dom, 5, "simpson")  # type: ignore[arg-type]


def test_interpolate_release_matches_np_interp():
    rng = np.random.default_rng(0)
    grid = np.linspace(0.0, 200.0, 17)
    tables = rng.uniform(0, 100, size=(3, 17))
    s = rng.uniform(-5, 230, size=(3, 50))
    fast = sdp.interpolate_release(tables, grid, s)
    slow = np.stack([np.interp(s[w], grid, tables[w]) for w in range(3)])
    assert np.allclose(fast, slow, atol=1e-12)


def test_evaluate_tables_equals_loop_twin():
    dom = Reservoir(q=3)
    grid = np.linspace(0.0, 200.0, 11)
    tables = np.stack([np.minimum(grid, 50.0), np.maximum(grid - 60.0, 0.0)])
    n, H = 4, 7
    J, _ = sdp.evaluate_tables(
        dom, tables, grid, episodes=n, horizon=H, rng=np.random.default_rng(5)
    )
    rng = np.random.default_rng(5)  # same draws, same order: s0 (n, 1), then ε (n, 1) per step
    s0 = rng.choice(EVALUATION_S0, size=(n, 1))
    eps = [rng.normal(40.0, 10.0, size=(n, 1)) for _ in range(H)]
    slow = np.zeros((2, 3))
    for w in range(2):
        for i in range(n):
            s = float(s0[i, 0])
            for t in range(H):
                a = np.interp(s, grid, tables[w])
                s_next, r = dom.transition(np.array([[s]]), np.array([[a]]), eps[t][i : i + 1])
                s = float(s_next[0, 0])
                slow[w] += r[0] / H / n
    assert np.allclose(J, slow, atol=1e-12)


def test_tables_are_feasible_so_the_simulator_never_clips(small_fronts):
    res = small_fronts[3]
    grid = res.extra["storage_grid"]
    s = np.linspace(0.0, grid[-1], 997)
    a = sdp.interpolate_release(res.theta, grid, np.broadcast_to(s, (len(res.theta), len(s))))
    assert np.all(a >= np.maximum(s - 100.0, 0.0) - 1e-9)
    assert np.all(a <= s + 1e-9)


# --------------------------------------------------------------------------------------------
# the front
# --------------------------------------------------------------------------------------------
@pytest.mark.parametrize("q", [2, 3])
def test_front_is_non_dominated(small_fronts, q):
    res = small_fronts[q]
    assert res.algorithm == "sdp"
    assert res.theta.shape == (len(res.J), SMALL["storage_nodes"])
    assert res.J.shape == (len(sdp.default_weights(q)), q)
    assert not np.any(strictly_dominated(res.J)), res.J


def test_front_reaches_both_extremes_2obj(small_fronts):
    res = small_fronts[2]
    J, se, W = res.J, res.extra["J_se"], res.extra["weights"]
    flood, irr = int(np.argmax(W[:, 0])), int(np.argmax(W[:, 1]))
    assert W[flood].tolist() == [1.0, 0.0] and W[irr].tolist() == [0.0, 1.0]
    # flooding only: at the flooding floor −E max(ε − 50, 0) (release everything)
    assert abs(J[flood, 0] + FLOOD_MIN) < 4 * se[flood, 0] + 0.01
    # irrigation only: at the deficit floor (use all water, never exceed the demand)
    assert abs(J[irr, 1] + IRR_MIN) < 4 * se[irr, 1] + 0.02
    # they are the best of the front in their objective, and they trade off
    assert J[flood, 0] >= J[:, 0].max() - 1e-12
    assert J[irr, 1] >= J[:, 1].max() - 1e-12
    assert J[flood, 1] < J[irr, 1] - 0.5 and J[irr, 0] < J[flood, 0] - 1.0


def test_front_reaches_the_extremes_3obj(small_fronts):
    res = small_fronts[3]
    J, se, W = res.J, res.extra["J_se"], res.extra["weights"]
    for i in range(3):
        k = int(np.argmax(W[:, i]))
        assert W[k, i] == 1.0
        assert J[k, i] >= J[:, i].max() - 3 * se[:, i].max()
    flood = int(np.argmax(W[:, 0]))
    assert abs(J[flood, 0] + FLOOD_MIN) < 4 * se[flood, 0] + 0.01
    hydro = int(np.argmax(W[:, 2]))
    assert J[hydro, 2] > -0.05  # the hydropower deficit almost vanishes with a full lake
    assert J[hydro, 0] > -65.0  # ... and the tie-break keeps its flooding inside the box


@pytest.mark.parametrize("q", [2, 3])
def test_sdp_beats_constant_releases(small_fronts, q):
    res = small_fronts[q]
    dom = Reservoir(q=q)
    W, scale = res.extra["weights"], res.extra["objective_scale"]
    grid = res.extra["storage_grid"]
    constants = np.arange(0.0, 101.0, 5.0)
    J_const, _ = sdp.evaluate_tables(
        dom, np.repeat(constants[:, None], len(grid), axis=1), grid,
        episodes=2000, horizon=100, rng=np.random.default_rng(3),
    )  # fmt: skip
    ours = np.einsum("wq,wq->w", res.J / scale, W)
    best_const = (W / scale) @ J_const.T  # (W, constants)
    assert np.all(ours >= best_const.max(axis=1) - 1e-3), ours - best_const.max(axis=1)


def test_results_per_weight_do_not_depend_on_the_other_weights(tmp_path):
    dom = Reservoir(q=2)
    full = sdp.sdp_front(dom, **SMALL, eval_episodes=300, cache=False)
    W = full.extra["weights"][[1, 4, 9]]
    part = sdp.sdp_front(dom, weights=W, **SMALL, eval_episodes=300, cache=False)
    assert np.array_equal(part.theta, full.theta[[1, 4, 9]])
    assert np.allclose(part.J, full.J[[1, 4, 9]], rtol=0, atol=1e-12)


def test_loss_weights_and_reference_front(tmp_path, monkeypatch):
    W2 = sdp.default_weights(2)
    assert np.array_equal(sdp.loss_weights(W2, np.array([2.0, 2.0])), W2)
    dom3 = Reservoir(q=3)
    W3, c3 = sdp.default_weights(3), sdp.objective_scale(dom3)
    lw = sdp.loss_weights(W3, c3)
    assert np.allclose(lw.sum(axis=1), 1.0)
    rng = np.random.default_rng(0)
    F, G = rng.normal(size=(5, 3)), rng.normal(size=(7, 3))
    assert metrics.loss(F, G, lw) == pytest.approx(metrics.loss(F / c3, G / c3, W3))
    # reference_front = the default front's (loss weights, J), computed once then cached
    calls = []
    real = sdp.sdp_policies

    def tiny(domain, weights, **kw):
        calls.append(1)
        return real(domain, weights, **{**kw, **SMALL})

    monkeypatch.setattr(sdp.front, "sdp_policies", tiny)  # the name sdp_front calls
    monkeypatch.setenv("MOPG_CACHE_DIR", str(tmp_path))
    w_a, J_a = sdp.reference_front(Reservoir(q=2))
    _, J_b = sdp.reference_front(Reservoir(q=2, protocol="learning"))
    assert len(calls) == 1  # the learning twin has the same physics: a cache hit
    assert np.array_equal(w_a, W2) and np.array_equal(J_a, J_b)
    assert len(list((tmp_path / "sdp").glob("*.npz"))) == 1


# --------------------------------------------------------------------------------------------
# settings, defaults and the disk cache
# --------------------------------------------------------------------------------------------
def test_defaults_cover_every_setting():
    for q in (2, 3, 4):
        d = sdp.defaults(q)
        for key in ("storage_nodes", "release_nodes", "inflow_nodes", "eval_episodes",
                    "eval_horizon", "divisions", "seed"):  # fmt: skip
            assert key in d
        assert d["eval_episodes"] == 200_000 and d["eval_horizon"] == 100
        settings = sdp.front_settings(Reservoir(q=q), **{k: v for k, v in d.items()
                                                         if k != "divisions"})  # fmt: skip
        assert settings == sdp.front_settings(Reservoir(q=q))
        json.dumps(d)  # JSON-ready, so --show-config can print it
    assert len(sdp.default_weights(2)) == 11 and len(sdp.default_weights(3)) == 28
    with pytest.raises(ValueError, match="q in 2, 3, 4"):
        sdp.defaults(5)


def test_every_setting_changes_the_cache_key():
    dom = Reservoir(q=2)
    base = sdp.settings_key(sdp.front_settings(dom))
    assert base == sdp.settings_key(sdp.front_settings(Reservoir(q=2, protocol="learning")))
    changes = {
        "storage_nodes": 82, "release_nodes": 42, "inflow_nodes": 22, "storage_max": 210.0,
        "quadrature": "gauss-hermite", "criterion": "average", "discount": 0.98,
        "normalisation": "reference", "tie_break": 0.0, "tolerance": 1e-8, "max_iterations": 999, "eval_episodes": 9999,
        "eval_horizon": 99, "seed": 1,
    }  # fmt: skip
    assert set(changes) == set(sdp.defaults(2)) - {"divisions"}
    keys = {base}
    for k, v in changes.items():
        keys.add(sdp.settings_key(sdp.front_settings(dom, **{k: v})))
    keys.add(sdp.settings_key(sdp.front_settings(dom, divisions=5)))
    keys.add(sdp.settings_key(sdp.front_settings(dom, weights=sdp.default_weights(2)[::-1])))
    keys.add(sdp.settings_key(sdp.front_settings(Reservoir(q=3))))
    physics = [f.name for f in fields(Reservoir) if f.name not in sdp.cache._NON_PHYSICS_FIELDS]
    assert {"S", "h_flo", "w_irr", "s_min_rel", "inflow_mean", "inflow_std", "w_hyd"} <= set(
        physics
    )
    for name in physics:
        if name == "q":
            continue
        changed = replace(dom, **{name: getattr(dom, name) * 1.01 + 0.01})
        keys.add(sdp.settings_key(sdp.front_settings(changed)))
    assert len(keys) == 1 + len(changes) + 3 + len(physics) - 1


def test_cache_returns_identical_results(tmp_path):
    dom = Reservoir(q=2)
    kw = {**SMALL, "eval_episodes": 200, "cache_dir": tmp_path}
    first = sdp.sdp_front(dom, **kw)
    assert not first.extra["cached"]
    files = sorted(p.name for p in tmp_path.iterdir())
    key = first.extra["cache_key"]
    assert files == [f"{key}.json", f"{key}.npz"]  # no temporary files left behind
    meta = json.loads((tmp_path / f"{key}.json").read_text())
    assert meta["key"] == key and meta["settings"]["storage_nodes"] == SMALL["storage_nodes"]
    second = sdp.sdp_front(dom, **kw)
    assert second.extra["cached"]
    assert np.array_equal(first.theta, second.theta) and np.array_equal(first.J, second.J)
    for name in ("weights", "storage_grid", "J_se", "gain", "loss_weights"):
        assert np.array_equal(first.extra[name], second.extra[name])
    assert first.iterations == second.iterations
    # recomputing without the cache gives the same numbers (the cache is a pure memo)
    fresh = sdp.sdp_front(dom, **{**kw, "cache_dir": None}, cache=False)
    assert np.array_equal(fresh.J, first.J)
    # a different setting is a different entry; a damaged entry is recomputed, not trusted
    other = sdp.sdp_front(dom, **{**kw, "seed": 1})
    assert other.extra["cache_key"] != key and not other.extra["cached"]
    (tmp_path / f"{key}.npz").write_bytes(b"not an npz")
    again = sdp.sdp_front(dom, **kw)
    assert not again.extra["cached"] and np.array_equal(again.J, first.J)


def test_cache_location(tmp_path, monkeypatch):
    monkeypatch.setenv("MOPG_CACHE_DIR", str(tmp_path / "root"))
    assert sdp.cache_directory() == tmp_path / "root" / "sdp"
    assert sdp.cache_directory(tmp_path / "x") == tmp_path / "x"
    monkeypatch.delenv("MOPG_CACHE_DIR")
    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    assert sdp.cache_directory() == tmp_path / "home" / ".cache" / "mopg" / "sdp"


def test_bad_input_is_refused():
    dom = Reservoir(q=2)
    with pytest.raises(ValueError, match="shape"):
        sdp.front_settings(dom, weights=np.ones((3, 3)) / 3)
    with pytest.raises(ValueError, match="non-negative"):
        sdp.front_settings(dom, weights=[[1.5, -0.5]])
    with pytest.raises(ValueError, match="either weights or divisions"):
        sdp.front_settings(dom, weights=[[0.5, 0.5]], divisions=4)
    with pytest.raises(ValueError, match="unknown SDP setting"):
        sdp.front_settings(dom, storage=10)
    with pytest.raises(ValueError, match="criterion"):
        sdp.front_settings(dom, criterion="finite")
    with pytest.raises(ValueError, match="quadrature"):
        sdp.front_settings(dom, quadrature="simpson")
    with pytest.raises(ValueError, match="normalisation"):
        sdp.front_settings(dom, normalisation="max")
    with pytest.raises(ValueError, match="storage_max"):
        sdp.front_settings(dom, storage_max=80.0)
    with pytest.raises(ValueError, match="storage_nodes"):
        sdp.front_settings(dom, storage_nodes=1)
    with pytest.raises(TypeError, match="Reservoir"):
        sdp.front_settings(object())  # type: ignore[arg-type]


# --------------------------------------------------------------------------------------------
# slow: the default fronts and the grid convergence (acceptance criteria)
# --------------------------------------------------------------------------------------------
@pytest.mark.slow
@pytest.mark.parametrize("q", [2, 3])
def test_default_front_converged_and_non_dominated(q, tmp_path):
    dom = Reservoir(q=q)
    default = sdp.sdp_front(dom, cache_dir=tmp_path)
    assert default.wall_seconds < {2: 120, 3: 600}[q]
    assert default.extra["converged"]
    assert not np.any(strictly_dominated(default.J))
    finer = sdp.sdp_front(
        dom, storage_nodes=641, release_nodes=321, inflow_nodes=161, cache_dir=tmp_path
    )
    lw = finer.extra["loss_weights"]
    assert metrics.loss(default.J, finer.J, lw) <= 0.005
    W, J, se = default.extra["weights"], default.J, default.extra["J_se"]
    flood = int(np.argmax(W[:, 0]))
    assert abs(J[flood, 0] + FLOOD_MIN) < 4 * se[flood, 0] + 0.005
    if q == 2:
        irr = int(np.argmax(W[:, 1]))
        assert abs(J[irr, 1] + IRR_MIN) < 4 * se[irr, 1] + 0.01
