"""PMGA (docs/methods.md §9): equation (2) against finite differences and a direct chain rule, the stacking
of the Hessian, the exact LQG results of Table I, the sampled setting, and the front record."""

from __future__ import annotations

import itertools
import json
from collections.abc import Mapping, Sequence
from dataclasses import replace
from typing import Any

import numpy as np
import pytest

from _toy import Quadratics
from mopg import indicators as ind
from mopg import manifolds, metrics
from mopg.algorithms.pmga import (
    ImportanceOracle,
    commutation_matrix,
    equation2,
    front_at,
    objective_and_gradient,
    pmga,
    stack_hessian,
    volume,
)
from mopg.directions import min_norm_weights
from mopg.domains.lqg import LQG
from mopg.domains.lqg_oracle import ExactLQGOracle, lqg_policy
from mopg.domains.reservoir import Reservoir
from mopg.experiments import bindings
from mopg.experiments import manifolds as presets
from mopg.experiments.algorithms import run_pmga
from mopg.experiments.configs import algorithm_config
from mopg.experiments.manifolds import manifold as pmga_manifold
from mopg.indicators import describe_indicator, indicator_from_description
from mopg.manifolds import manifold_from_description
from mopg.oracles import SampledOracle


def _indicators(dom: LQG) -> dict[str, object]:
    q = dom.q
    solver = None if q == 2 else min_norm_weights
    return {
        "utopia": ind.Utopia(dom.utopia),
        "antiutopia": ind.Antiutopia(dom.antiutopia),
        "mixed": ind.Mixed(dom.utopia, dom.antiutopia),
        "mixed_b": ind.Mixed(dom.utopia, dom.antiutopia, beta1=3.0, beta2=1.0),
        "antiutopia_utopia": ind.AntiutopiaUtopia(dom.utopia, dom.antiutopia, beta=0.5),
        "pareto": ind.ParetoNorm(dom.antiutopia, beta=1.5, min_norm_weights=solver),
        "pareto_sq": ind.ParetoNorm(dom.antiutopia, squared=True, min_norm_weights=solver),
        "pareto_raw": ind.ParetoNorm(dom.antiutopia, normalize=False, min_norm_weights=solver),
    }


def _setup(q: int, seed: int = 0):
    dom = LQG(q)
    oracle = ExactLQGOracle(dom, "diagonal")
    m = presets.lqg2_pinned() if q == 2 else presets.lqg3_pinned()
    # interior Gauss nodes: ParetoNorm(normalize=True) is undefined where a gradient is 0, i.e.
    # exactly at the pinned single-objective optima (see the issue note)
    t, w = manifolds.simplex_points(q - 1, 24 if q == 2 else 49, "gauss")
    rho = np.random.default_rng(seed).normal(scale=1.0, size=m.n_params)
    return dom, oracle, m, t, w, rho


def _fd(f, rho: np.ndarray, h: float) -> np.ndarray:
    out = np.empty(rho.size)
    for i in range(rho.size):
        e = np.zeros(rho.size)
        e[i] = h
        out[i] = (f(rho + e) - f(rho - e)) / (2.0 * h)
    return out


# ------------------------------------------------------------------------- equation (2) vs FD
@pytest.mark.parametrize("q", [2, 3])
@pytest.mark.parametrize(
    "name",
    ["utopia", "antiutopia", "mixed", "mixed_b", "antiutopia_utopia", "pareto", "pareto_sq",
     "pareto_raw"],
)  # fmt: skip
def test_gradient_matches_finite_differences(q: int, name: str) -> None:
    dom, oracle, m, t, w, rho = _setup(q, seed=q)
    indicator = _indicators(dom)[name]
    L, dL, _ = objective_and_gradient(m, rho, t, w, oracle, indicator)
    assert np.isfinite(L) and dL.shape == (m.n_params,)
    fd = _fd(lambda r: objective_and_gradient(m, r, t, w, oracle, indicator)[0], rho, 1e-5)
    err = np.abs(dL - fd).max() / np.abs(dL).max()
    assert err < 1e-6, f"q={q} {name}: relative error {err:.2e}\nexact {dL}\nfd    {fd}"


def test_gradient_full_gain_manifold_matches_finite_differences() -> None:
    """A manifold in the full ``vec(K)`` space (d = 4): the Hessians are not diagonal."""
    dom, oracle, m, t, w, rho = _full_gain_setup()
    for indicator in (ind.Mixed(dom.utopia, dom.antiutopia), ind.ParetoNorm(dom.antiutopia)):
        _, dL, _ = objective_and_gradient(m, rho, t, w, oracle, indicator)
        fd = _fd(lambda r, i=indicator: objective_and_gradient(m, r, t, w, oracle, i)[0], rho, 1e-6)
        assert np.abs(dL - fd).max() / np.abs(dL).max() < 1e-6


# ------------------------------------------------------------------------- direct chain rule
def _direct_chain_rule(m, rho, t, oracle, indicator) -> np.ndarray:
    """Slow reference: ∂(I·Vol)/∂ρ_i per node by the plain chain rule, loops and no Kronecker
    products. ``dVol = d det(G) / (2 Vol)`` with ``d det G = det G · tr(G⁻¹ dG)``,
    ``dG = dTᵀT + TᵀdT``, ``dT = Σ_m (∂DJ/∂θ_m) (D_ρφ)_m D_tφ + DJ ∂(D_tφ)/∂ρ_i``."""
    jet = m.jet(rho, t)
    est = oracle(jet.theta, order=2)
    out = np.zeros((t.shape[0], m.n_params))
    for n in range(t.shape[0]):
        J, DJ, HJ = est.J[n : n + 1], est.DJ[n], est.HJ[n]
        Dt, Dr, DrDt = jet.D_t[n], jet.D_rho[n], jet.D_rho_D_t[n]
        T = DJ @ Dt
        G = T.T @ T
        detG = np.linalg.det(G)
        vol = np.sqrt(detG)
        if isinstance(indicator, ind.ParetoNorm):
            I, dI_dJ, dI_dDJ = indicator.value_and_partials(J, DJ[None])
            dI_dJ, dI_dDJ = dI_dJ[0], dI_dDJ[0]
        else:
            I, dI_dJ = indicator.value_and_grad(J)
            dI_dJ, dI_dDJ = dI_dJ[0], np.zeros_like(DJ)
        for i in range(m.n_params):
            dtheta = Dr[:, i]
            dDJ = np.einsum("qdm,m->qd", HJ, dtheta)  # ∂DJ/∂ρ_i
            dJ = DJ @ dtheta
            dI = dI_dJ @ dJ + np.sum(dI_dDJ * dDJ)
            dT = dDJ @ Dt + DJ @ DrDt[:, :, i]
            dG = dT.T @ T + T.T @ dT
            dvol = detG * np.trace(np.linalg.solve(G, dG)) / (2.0 * vol)
            out[n, i] = dI * vol + I[0] * dvol
    return out


@pytest.mark.parametrize("q", [2, 3])
@pytest.mark.parametrize("name", ["mixed", "antiutopia_utopia", "pareto"])
def test_equation2_equals_direct_chain_rule(q: int, name: str) -> None:
    dom, oracle, m, t, w, rho = _setup(q, seed=10 + q)
    indicator = _indicators(dom)[name]
    _, _, info = objective_and_gradient(m, rho, t, w, oracle, indicator)
    ref = _direct_chain_rule(m, rho, t, oracle, indicator)
    scale = np.abs(ref).max()
    assert np.abs(info.grad_nodes - ref).max() < 1e-10 * scale


# ------------------------------------------------------------------------- Hessian stacking
def test_stacked_hessian_is_the_jacobian_of_vec_DJ() -> None:
    dom = LQG(2)
    oracle = ExactLQGOracle(dom, "full")
    theta = np.array([[-0.5, 0.1, -0.05, -0.4]])
    h = 1e-6
    cols = []
    for m in range(4):
        e = np.zeros(4)
        e[m] = h
        up, dn = oracle(theta + e).DJ[0], oracle(theta - e).DJ[0]
        cols.append(((up - dn) / (2 * h)).reshape(-1, order="F"))  # column-major vec(DJ)
    fd = np.stack(cols, axis=1)  # (q·d, d)
    D = stack_hessian(oracle(theta, order=2).HJ)[0]
    assert np.allclose(D, fd, rtol=1e-6, atol=1e-6 * np.abs(fd).max())
    # row i + q·m holds ∂²J_i/∂θ_m∂θ_·
    HJ = oracle(theta, order=2).HJ[0]
    assert np.array_equal(D[1 + 2 * 3], HJ[1, 3])


def _full_gain_setup():
    dom = LQG(2)
    oracle = ExactLQGOracle(dom, "full")
    V = [[-0.6, 0.05, 0.0, -0.3], [-0.3, 0.0, 0.05, -0.7]]
    m = manifolds.PolynomialManifold(b=1, degree=3, dim=4, vertex_theta=V)
    rho = np.random.default_rng(3).normal(scale=0.05, size=m.n_params)
    t, w = manifolds.simplex_points(1, 16, "gauss")
    return dom, oracle, m, t, w, rho


@pytest.mark.parametrize("case", ["lqg2", "lqg3", "lqg2_full"])
def test_blockwise_stacking_gives_a_wrong_gradient(case: str) -> None:
    """The reference toolbox's block-wise stacking (docs/methods.md §14) against the interleaved one."""
    if case == "lqg2_full":
        dom, oracle, m, t, w, rho = _full_gain_setup()
        h, min_err = 1e-6, 1e-2
    else:
        q = int(case[3])
        dom, oracle, m, t, w, rho = _setup(q, seed=20 + q)
        # diagonal K: only the cross-objective rows are permuted, a smaller but clear error
        h, min_err = 1e-5, 1e-3
    indicator = ind.Mixed(dom.utopia, dom.antiutopia)
    jet = m.jet(rho, t)
    est = oracle(jet.theta, order=2)
    good = w @ equation2(jet, est, indicator)[3]
    blockwise = stack_hessian(est.HJ, layout="blockwise")
    bad = w @ equation2(jet, est, indicator, D_theta_DJ=blockwise)[3]
    fd = _fd(lambda r: objective_and_gradient(m, r, t, w, oracle, indicator)[0], rho, h)
    scale = np.abs(fd).max()
    assert np.abs(good - fd).max() < 1e-6 * scale
    err = np.abs(bad - fd).max() / scale
    assert err > min_err, f"{case}: block-wise relative error only {err:.2e}"


def test_blockwise_equals_interleaved_only_in_degenerate_shapes() -> None:
    HJ = np.random.default_rng(0).normal(size=(3, 1, 4, 4))  # q = 1
    assert np.array_equal(stack_hessian(HJ), stack_hessian(HJ, layout="blockwise"))
    HJ = np.random.default_rng(0).normal(size=(3, 2, 2, 2))
    assert not np.array_equal(stack_hessian(HJ), stack_hessian(HJ, layout="blockwise"))
    with pytest.raises(ValueError, match="layout"):
        stack_hessian(HJ, layout="rows")


def test_commutation_matrix_and_volume() -> None:
    rng = np.random.default_rng(1)
    for b in (1, 2, 3):
        A = rng.normal(size=(b, b))
        K = commutation_matrix(b)
        assert np.array_equal(K @ A.reshape(-1, order="F"), A.T.reshape(-1, order="F"))
    T = rng.normal(size=(5, 3, 2))
    v = volume(T)
    # the area of the parallelogram spanned by the two columns
    assert np.allclose(v, np.linalg.norm(np.cross(T[:, :, 0], T[:, :, 1]), axis=1))


# ------------------------------------------------------------------------- exact LQG, Table I
def _evaluate(dom: object, cfg: object, res: object, seed: int) -> np.ndarray:
    """The returns the runner measures a PMGA front with (the domain's evaluation)."""
    return bindings.evaluate(dom, res.theta, cfg, seed=seed, structure=res.extra["structure"])


def _loss(dom: LQG, J: np.ndarray) -> float:
    W, _, F = dom.weighted_sum_front()
    return metrics.loss(metrics.nondominated(J), F, W)


def test_exact_lqg2_mixed_reaches_table1() -> None:
    dom = LQG(2)
    cfg = algorithm_config(dom, "pmga", "exact")
    assert cfg.rho0 == (2.0, 2.0) and cfg.indicator == "mixed"
    res = run_pmga(dom, cfg, setting="exact", seed=0)
    assert res.iterations <= 46
    assert res.samples == 0
    assert res.theta.shape == (1001, 2) and res.J.shape == (1001, 2)
    assert _loss(dom, res.J) <= 4.2515e-4
    # L never decreases under revert-and-halve
    L = [h["L"] for h in res.history]
    assert all(b >= a for a, b in itertools.pairwise(L))
    assert np.allclose(_evaluate(dom, cfg, res, 0), res.J)


def test_exact_lqg3_without_the_fold_beats_table1_tenfold() -> None:
    dom = LQG(3)
    cfg = algorithm_config(dom, "pmga", "exact")
    assert cfg.indicator == "antiutopia_utopia" and cfg.rel_tol > 0
    res = run_pmga(dom, cfg, setting="exact", seed=0)
    assert 0 < res.iterations < cfg.iterations  # stopped by the relative-improvement test
    assert res.theta.shape[0] >= 1000 and res.J.shape[1] == 3
    assert _loss(dom, res.J) <= 4.5e-4


def test_exact_lqg3_mixed_folds() -> None:
    """The mixed indicator is negative on part of the manifold, so I·Vol gains by folding it:
    the loss grows from ρ0 (docs/methods.md §9)."""
    dom = LQG(3)
    cfg = algorithm_config(dom, "pmga", "exact").replace(indicator="mixed", iterations=20)
    res = run_pmga(dom, cfg, setting="exact", seed=0)
    assert res.history[0]["L"] < 0
    m = presets.lqg3_pinned()
    J0 = front_at(m, np.zeros(9), np.array(res.extra["t"]), ExactLQGOracle(dom))[1]
    assert _loss(dom, res.J) > 5 * _loss(dom, J0)


# ------------------------------------------------------------------------- stopping rules
def test_target_loss_stops_and_counts() -> None:
    dom = LQG(2)
    cfg = algorithm_config(dom, "pmga", "exact").replace(target_loss=1e-4)
    res = run_pmga(dom, cfg, setting="exact", seed=0)
    assert res.extra["reached_target"] is True
    assert res.extra["iterations_to_target"] == res.iterations
    assert res.extra["samples_to_target"] == res.samples == 0
    losses = [h["loss"] for h in res.history]
    assert losses[-1] < 1e-4 and all(x >= 1e-4 for x in losses[:-1])
    assert _loss(dom, res.J) == pytest.approx(losses[-1], rel=1e-12)
    # without a target the same run goes on to the relative-improvement test
    full = run_pmga(dom, cfg.replace(target_loss=0.0), setting="exact", seed=0)
    assert full.iterations > res.iterations and full.extra["reached_target"] is None


def test_sampled_target_counts_only_the_samples_that_made_the_front() -> None:
    dom = LQG(2)
    cfg = algorithm_config(dom, "pmga", "sampled").replace(target_loss=1e-3, iterations=300)
    res = run_pmga(dom, cfg, setting="sampled", seed=3)
    per_eval = cfg.n_points * cfg.episodes * cfg.horizon
    assert res.extra["reached_target"]
    # tuning="none": the manifold that reaches the target is not estimated any more
    assert res.samples == res.extra["samples_to_target"] == res.iterations * per_eval
    assert _loss(dom, _evaluate(dom, cfg, res, 3)) < 1e-3
    never = run_pmga(dom, cfg.replace(target_loss=1e-12, iterations=3), setting="sampled", seed=3)
    assert never.extra["reached_target"] is False and never.extra["samples_to_target"] is None


# ------------------------------------------------------------------------- sample reuse
def test_importance_oracle_with_one_policy_is_the_plain_estimator() -> None:
    dom = LQG(2)
    oracle = SampledOracle(dom, lqg_policy(dom, "diagonal"), episodes=20, horizon=15)
    theta = np.array([[-0.5, -0.4]])
    a = oracle(theta, order=2, rng=np.random.default_rng(1))
    b = ImportanceOracle(oracle)(theta, order=2, rng=np.random.default_rng(1))
    for x, y in ((a.J, b.J), (a.DJ, b.DJ), (a.HJ, b.HJ)):
        np.testing.assert_allclose(y, x, rtol=1e-10, atol=1e-10)
    assert b.samples == a.samples


def test_importance_oracle_pools_policies_and_iterations() -> None:
    dom = LQG(2)
    base = SampledOracle(dom, lqg_policy(dom, "diagonal"), episodes=400, horizon=40)
    theta = np.array([[-0.5, -0.4], [-0.55, -0.35], [-0.6, -0.3]])
    exact = ExactLQGOracle(dom, "diagonal")(theta, order=2)
    io = ImportanceOracle(base, memory=2)
    rng = np.random.default_rng(5)
    io(theta, order=2, rng=rng)
    est = io(theta + 0.01, order=2, rng=rng)  # pools 2 × 3 × 400 episodes
    assert est.samples == 3 * 400 * 40  # fresh samples only
    ex = ExactLQGOracle(dom, "diagonal")(theta + 0.01, order=2)
    np.testing.assert_allclose(est.J, ex.J, rtol=0.01)
    np.testing.assert_allclose(est.DJ, ex.DJ, rtol=0.1, atol=0.05 * np.abs(ex.DJ).max())
    assert exact.J.shape == est.J.shape
    # order 0 is the plain oracle (the written front is never importance-weighted)
    assert io(theta, order=0, rng=np.random.default_rng(0)).DJ is None


def test_reuse_reaches_the_target_with_few_fresh_samples() -> None:
    dom = LQG(2)
    cfg = algorithm_config(dom, "pmga", "sampled").replace(reuse="importance", target_loss=5e-4)
    res = run_pmga(dom, cfg, setting="sampled", seed=0)
    # (docs/results.md: 2.9e4 fresh samples on average over seeds 0-9; this one seed is slower)
    assert res.extra["reached_target"] and res.extra["samples_to_target"] <= 1.0e5
    assert _loss(dom, _evaluate(dom, cfg, res, 0)) < 5e-4


# ------------------------------------------------------------------------- sampled setting
def _sampled_cfg(iterations: int = 60) -> object:
    cfg = algorithm_config(LQG(2), "pmga", "sampled")
    return cfg.replace(iterations=iterations)


def test_sampled_lqg2_is_reproducible_and_improves() -> None:
    dom = LQG(2)
    cfg = _sampled_cfg()
    a = run_pmga(dom, cfg, setting="sampled", seed=7)
    b = run_pmga(dom, cfg, setting="sampled", seed=7)
    c = run_pmga(dom, cfg, setting="sampled", seed=8)
    assert a.extra["rho"] == b.extra["rho"]
    assert np.array_equal(a.J, b.J)
    assert [h["L"] for h in a.history] == [h["L"] for h in b.history]
    assert a.extra["rho"] != c.extra["rho"]
    # counters: every learning evaluation is n_points x episodes x horizon steps
    per_eval = cfg.n_points * cfg.episodes * cfg.horizon
    assert a.iterations == cfg.iterations
    assert a.samples == a.extra["evaluations"] * per_eval
    assert a.history[-1]["samples"] == a.samples
    # L (the exact integral) and the loss improve from rho0
    oracle = ExactLQGOracle(dom, "diagonal")
    m = presets.lqg2_pinned()
    t, w = manifolds.simplex_points(1, 512)
    indicator = ind.Mixed(dom.utopia, dom.antiutopia)
    L0 = objective_and_gradient(m, np.array(cfg.rho0), t, w, oracle, indicator)[0]
    L1 = objective_and_gradient(m, np.array(a.extra["rho"]), t, w, oracle, indicator)[0]
    assert L1 > L0
    J0 = front_at(m, np.array(cfg.rho0), t, oracle)[1]
    assert _loss(dom, _evaluate(dom, cfg, a, 7)) < _loss(dom, J0)


def test_monte_carlo_revert_halve_terminates_and_adam_runs() -> None:
    dom = LQG(2)
    oracle = SampledOracle(dom, lqg_policy(dom, "diagonal"), episodes=5, horizon=20)
    m = presets.lqg2_pinned()
    indicator = ind.Mixed(dom.utopia, dom.antiutopia)
    front = np.linspace(0, 1, 3)[:, None]
    res = pmga(
        oracle, m, np.array([2.0, 2.0]), indicator, alpha=1.0, iterations=10_000,
        integration="monte_carlo", n_points=2, tuning="revert_halve", min_alpha=1e-3,
        front_t=front, rng=np.random.default_rng(0),
    )  # fmt: skip
    assert res.history[-1]["alpha"] < 1e-3 or res.iterations == 10_000
    assert res.extra["evaluations"] == res.iterations + res.extra["rejected"] + 1
    exact = ExactLQGOracle(dom, "diagonal")
    res = pmga(
        exact, m, np.array([2.0, 2.0]), indicator, alpha=0.3, iterations=30, step="adam",
        tuning="none", front_t=front,
    )  # fmt: skip
    assert res.history[-1]["L"] > res.history[0]["L"]


def test_invalid_options_are_rejected() -> None:
    dom = LQG(2)
    oracle = ExactLQGOracle(dom, "diagonal")
    m = presets.lqg2_pinned()
    I = ind.Mixed(dom.utopia, dom.antiutopia)
    rho0 = np.zeros(2)
    for kwargs, match in [
        ({"integration": "simpson"}, "integration"),
        ({"step": "sgd"}, "step"),
        ({"tuning": "armijo"}, "tuning"),
        ({"alpha": 0.0}, "alpha"),
    ]:
        opts = {"alpha": 1.0, "iterations": 1, **kwargs}
        with pytest.raises(ValueError, match=match):
            pmga(oracle, m, rho0, I, **opts)
    cfg = algorithm_config(dom, "pmga", "exact")
    cfg = cfg.replace(rho0=[0.0, 0.0, 0.0])
    with pytest.raises(ValueError, match="rho0"):
        run_pmga(dom, cfg, setting="exact", seed=0)
    with pytest.raises(ValueError, match="no exact oracle"):
        bindings.oracle(Reservoir(2), algorithm_config(Reservoir(2), "pmga", "sampled"), "exact")


# ------------------------------------------------------------------------- the front record
def test_front_at_saved_rho_reproduces_the_run() -> None:
    dom = LQG(3)
    cfg = algorithm_config(dom, "pmga", "exact")
    cfg = cfg.replace(iterations=5)
    res = run_pmga(dom, cfg, setting="exact", seed=0)
    saved = json.loads(json.dumps(res.extra))  # everything in extra is JSON-able
    m = manifold_from_description(saved["manifold"])
    assert m == presets.lqg3_pinned()
    theta, J = front_at(m, np.array(saved["rho"]), np.array(saved["t"]), ExactLQGOracle(dom))
    assert np.array_equal(theta, res.theta)
    assert np.array_equal(J, res.J)
    rebuilt = indicator_from_description(saved["indicator"])
    assert rebuilt == ind.AntiutopiaUtopia(dom.utopia, dom.antiutopia, beta=1.0)
    # any t can be queried, e.g. the vertices: the single-objective optima
    _, Jv = front_at(m, np.array(saved["rho"]), manifolds.simplex_vertices(2), ExactLQGOracle(dom))
    assert np.allclose(Jv, dom.extreme_points())


def test_indicator_descriptions_round_trip() -> None:
    for q in (2, 3):
        dom = LQG(q)
        for indicator in _indicators(dom).values():
            desc = json.loads(json.dumps(describe_indicator(indicator)))
            again = indicator_from_description(desc)
            J = dom.extreme_points().mean(0, keepdims=True)
            DJ = ExactLQGOracle(dom)(J * 0 - 0.5).DJ
            HJ = ExactLQGOracle(dom)(J * 0 - 0.5, order=2).HJ
            a = indicator.value_and_grad_theta(J, DJ, HJ)
            b = again.value_and_grad_theta(J, DJ, HJ)
            assert np.allclose(a[0], b[0]) and np.allclose(a[1], b[1])


def test_reservoir_run_smoke() -> None:
    dom = Reservoir(2)
    cfg = algorithm_config(dom, "pmga", "sampled")
    assert len(cfg.vertex_theta) == 2 and cfg.rho0 == (-20.0,) * 5
    cfg = cfg.replace(iterations=2, episodes=4, horizon=10, eval_episodes=3)
    res = run_pmga(dom, cfg, setting="sampled", seed=0)
    assert res.theta.shape == (1001, 5) and res.J.shape == (1001, 2)
    assert res.samples == res.extra["evaluations"] * cfg.n_points * 4 * 10
    # the pinned vertices are the configured release policies
    assert np.allclose(res.theta[[0, -1]], cfg.vertex_theta)
    rows = [0, 500, 1000]
    J = _evaluate(dom, cfg, replace(res, theta=res.theta[rows], J=res.J[rows]), 0)
    assert J.shape == (3, 2) and np.all(J <= 0)


# ------------------------------------------------------------------------- hypervolume indicator
@pytest.mark.parametrize("q", [2, 3])
def test_hypervolume_gradient_matches_finite_differences(q: int) -> None:
    """With a set indicator ``L(ρ) = HV({J(φ_ρ(t_n))})`` and ``∂L/∂ρ = Σ_n ∂HV/∂J_n DJ_n D_ρφ_n``."""
    dom, oracle, m, t, w, rho = _setup(q, seed=q)
    indicator = ind.Hypervolume(dom.utopia, dom.antiutopia)
    L, dL, info = objective_and_gradient(m, rho, t, w, oracle, indicator)
    assert L == pytest.approx(indicator.value(info.J)) and np.all(info.vol == 1.0)
    fd = _fd(lambda r: objective_and_gradient(m, r, t, w, oracle, indicator)[0], rho, 1e-5)
    err = np.abs(dL - fd).max() / np.abs(dL).max()
    assert err < 1e-5, f"q={q}: relative error {err:.2e}\nexact {dL}\nfd    {fd}"


@pytest.mark.parametrize(("q", "sets", "bound"), [
    (2, {"n_points": 21}, 2.0e-5),  # measured 1.69e-5 (the mixed indicator: 4.25e-4 bound)
    (3, {"n_points": 66, "quadrature": "grid", "iterations": 100, "rel_tol": 0.0}, 4.5e-4),
])  # fmt: skip
def test_exact_hypervolume_pmga(q: int, sets: dict, bound: float) -> None:
    """The hypervolume of the manifold's nodes, maximised by exact PMGA: 2-obj 1.69e-5 (25
    times under the paper's 4.25e-4), 3-obj 3.83e-4 with no fold (docs/methods.md §9)."""
    dom = LQG(q)
    cfg = algorithm_config(dom, "pmga", "exact").replace(indicator="hypervolume", **sets)
    res = run_pmga(dom, cfg, setting="exact", seed=0)
    assert _loss(dom, res.J) <= bound
    L = [h["L"] for h in res.history]
    assert all(b >= a for a, b in itertools.pairwise(L)) and L[-1] > L[0]
    desc = json.loads(json.dumps(res.extra["indicator"]))
    again = indicator_from_description(desc)
    assert again == ind.Hypervolume(dom.utopia, dom.antiutopia)


def test_reservoir_learn_sigma_explores_and_evaluates_with_sigma() -> None:
    """``learn_sigma``: the oracle explores with it, the written front is evaluated with ``sigma``."""
    dom = Reservoir(2)
    cfg = algorithm_config(dom, "pmga", "sampled").replace(learn_sigma=3.0)
    oracle, _ = bindings.oracle(dom, cfg, "sampled")
    assert oracle.policy.sigma == 3.0 and cfg.policy(dom).sigma == cfg.sigma == 0.1
    assert bindings.oracle(dom, cfg.replace(learn_sigma=0.0), "sampled")[0].policy.sigma == 0.1
    cfg = cfg.replace(iterations=1, episodes=4, horizon=10, eval_episodes=3)
    res = run_pmga(dom, cfg, setting="sampled", seed=0)
    rows = [0, 500, 1000]
    J = _evaluate(dom, cfg, replace(res, theta=res.theta[rows], J=res.J[rows]), 0)
    want = bindings.evaluate(dom, res.theta[rows], cfg, seed=0, structure="policy")
    np.testing.assert_array_equal(J, want)
    with pytest.raises(ValueError, match="learn_sigma"):
        cfg.replace(learn_sigma=-1.0)


def test_reservoir_hypervolume_gradient_is_estimated_at_sigma_3() -> None:
    """On dam2 at ρ0 the G(PO)MDP estimate of ``∇HV`` (21 nodes × 1,000 episodes × 100 steps)
    exploring with σ = 3 points where the common-random-number finite difference of the same
    objective points (measured cos 0.97–1.0 at seeds 0–7; at σ = 0.1 the sign is random,
    docs/methods.md §9)."""
    dom = Reservoir(2)
    cfg = algorithm_config(dom, "pmga", "sampled").replace(indicator="hypervolume",
                                                           learn_sigma=3.0, episodes=1000)  # fmt: skip
    m, _ = pmga_manifold(dom, cfg)
    oracle, _ = bindings.oracle(dom, cfg, "sampled")
    indicator = ind.Hypervolume(tuple(cfg.p_U), tuple(cfg.p_AU))
    rho = np.asarray(cfg.rho0, dtype=float)
    t = np.linspace(0.0, 1.0, 21)[:, None]
    sim, policy = cfg.learning_domain(dom), oracle.policy

    def hv(r: np.ndarray) -> float:
        shared = np.random.default_rng(5)
        noise = [np.random.default_rng(6) for _ in range(len(t))]
        return indicator.value(sim._simulate(policy, m.phi(r, t), 2000, shared, noise).mean(1))

    fd = _fd(hv, rho, 0.5)
    for seed in (0, 1):
        _, g, _ = objective_and_gradient(m, rho, t, np.ones(len(t)), oracle, indicator,
                                         rng=np.random.default_rng(seed))  # fmt: skip
        cos = float(g @ fd / np.linalg.norm(g) / np.linalg.norm(fd))
        assert cos > 0.9, f"seed {seed}: cos {cos:.3f}"


# ------------------------------------------------------------------------- weighted-sum indicator
@pytest.mark.parametrize("q", [2, 3])
def test_weighted_sum_gradient_matches_finite_differences(q: int) -> None:
    """``L(ρ) = Σ_n w_n λ(t_n)ᵀ z_n / Σ w_n`` and ``∂L/∂ρ = Σ_n ∂L/∂J_n DJ_n D_ρφ_n`` (the
    node indicator gets ``t`` and ``w``; its gradient needs no ``J``)."""
    dom, oracle, m, t, w, rho = _setup(q, seed=q)
    indicator = ind.WeightedSum(dom.utopia, dom.antiutopia)
    L, dL, info = objective_and_gradient(m, rho, t, w, oracle, indicator)
    lam = indicator.preferences(t)
    z = (info.J - np.asarray(dom.antiutopia)) / (np.asarray(dom.utopia) - dom.antiutopia)
    assert L == pytest.approx(float(w @ np.sum(lam * z, axis=1)) / w.sum())
    np.testing.assert_allclose(info.I, np.sum(lam * z, axis=1))
    fd = _fd(lambda r: objective_and_gradient(m, r, t, w, oracle, indicator)[0], rho, 1e-5)
    err = np.abs(dL - fd).max() / np.abs(dL).max()
    assert err < 1e-6, f"q={q}: relative error {err:.2e}\nexact {dL}\nfd    {fd}"


@pytest.mark.parametrize(("q", "alpha"), [(2, 20.0), (3, 100.0)])
def test_weighted_sum_pmga_finds_the_curve_of_weighted_optima(q: int, alpha: float) -> None:
    """On concave quadratics ``J_i = −‖θ − c_i‖²`` the ``λ``-weighted optimum is ``Σ λ_i c_i``:
    the pinned manifold ``ρ = 0`` (the affine map of the vertices) when the box widths are
    equal. Exact PMGA from a random ``ρ0`` must find it."""
    c = np.random.default_rng(q).normal(size=(q, 4))
    oracle = Quadratics(c)
    m = manifolds.PolynomialManifold(b=q - 1, degree=2, dim=4, vertex_theta=c)
    t, _ = manifolds.simplex_points(q - 1, 11 if q == 2 else 21, "trapezoid" if q == 2 else "grid")
    lam = np.column_stack([1.0 - t.sum(1), t])
    np.testing.assert_allclose(m.phi(np.zeros(m.n_params), t), lam @ c, atol=1e-12)
    indicator = ind.WeightedSum((1.0,) * q, (-9.0,) * q)
    rho0 = np.random.default_rng(10 + q).normal(size=m.n_params)
    res = pmga(oracle, m, rho0, indicator, alpha=alpha, iterations=400, step="fixed",
               tuning="none", integration="quadrature", n_points=len(t),
               quadrature="trapezoid" if q == 2 else "grid")  # fmt: skip
    assert np.abs(res.extra["rho"]).max() < 1e-6 * max(1.0, np.abs(rho0).max())
    L = [h["L"] for h in res.history]
    assert all(b >= a - 1e-12 for a, b in itertools.pairwise(L)) and L[-1] > L[0]
    again = indicator_from_description(json.loads(json.dumps(res.extra["indicator"])))
    assert again == indicator


def test_weighted_sum_preferences_and_errors() -> None:
    indicator = ind.WeightedSum((0.0, 1.0, 2.0), (-1.0, 0.0, 0.0))
    t = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0], [0.25, 0.5]])
    np.testing.assert_allclose(indicator.preferences(t),
                               [[1, 0, 0], [0, 1, 0], [0, 0, 1], [0.25, 0.25, 0.5]])  # fmt: skip
    with pytest.raises(ValueError, match="p_U > p_AU"):
        ind.WeightedSum((0.0, 1.0), (0.0, 0.0))
    with pytest.raises(ValueError, match="2 coordinates"):
        indicator.preferences(np.zeros((3, 1)))
    with pytest.raises(ValueError, match="positive sum"):
        indicator.value_and_grad(np.zeros((4, 3)), t, np.zeros(4))


@pytest.mark.parametrize(("b", "degree", "squash"), [(1, 2, "none"), (2, 3, "none"),
                                                     (1, 2, "lqg_sigmoid")])  # fmt: skip
def test_unpinned_manifold_starts_as_the_pinned_one(b: int, degree: int, squash: str) -> None:
    """``pin_vertices = false``: the unpinned polynomial at the converted ``ρ`` is the pinned
    manifold at every ``t`` (values and tangents), and its vertices are free parameters."""
    rng = np.random.default_rng(b + degree)
    V = -rng.uniform(0.2, 0.8, size=(b + 1, 3)) if squash != "none" else rng.normal(size=(b + 1, 3))
    pinned = manifolds.PolynomialManifold(b=b, degree=degree, dim=3, squash=squash, vertex_theta=V)
    rho = rng.normal(scale=0.3, size=pinned.n_params)
    free, rho_free = pinned.unpinned(rho)
    assert not free.pinned and free.n_params == 3 * len(pinned.exponents)
    t, _ = manifolds.simplex_points(b, 7 if b == 1 else 16, "gauss")
    np.testing.assert_allclose(free.phi(rho_free, t), pinned.phi(rho, t), atol=1e-12)
    np.testing.assert_allclose(free.D_t(rho_free, t), pinned.D_t(rho, t), atol=1e-12)
    np.testing.assert_allclose(free.phi(rho_free, manifolds.simplex_vertices(b)), V, atol=1e-12)


def test_free_vertices_move_to_the_single_objective_optima() -> None:
    """Pinned at wrong vertices the weighted-sum manifold cannot reach the optima's curve; with
    its vertices free (the unpinned polynomial from the same start) PMGA finds ``Σ λ_i c_i``."""
    c = np.random.default_rng(7).normal(size=(2, 3))
    oracle, indicator = Quadratics(c), ind.WeightedSum((1.0, 1.0), (-9.0, -9.0))
    V = c + np.random.default_rng(8).normal(scale=0.5, size=c.shape)
    pinned = manifolds.PolynomialManifold(b=1, degree=2, dim=3, vertex_theta=V)
    t, _ = manifolds.simplex_points(1, 11, "trapezoid")
    want = np.column_stack([1.0 - t[:, 0], t[:, 0]]) @ c
    # fixed steps: the monomial basis of the free polynomial is ill-conditioned (α 8 diverges)
    kw = dict(alpha=6.0, iterations=3000, step="fixed", tuning="none", n_points=11,
              quadrature="trapezoid")  # fmt: skip
    res = pmga(oracle, pinned, np.zeros(pinned.n_params), indicator, **kw)
    err_pinned = np.abs(pinned.phi(np.array(res.extra["rho"]), t) - want).max()
    free, rho0 = pinned.unpinned(np.zeros(pinned.n_params))
    res = pmga(oracle, free, rho0, indicator, **kw)
    err_free = np.abs(free.phi(np.array(res.extra["rho"]), t) - want).max()
    assert err_pinned > 0.1 and err_free < 1e-5, (err_pinned, err_free)


def test_pin_vertices_false_needs_a_pinned_manifold() -> None:
    dom = Reservoir(2)
    cfg = algorithm_config(dom, "pmga", "sampled").replace(vertex_theta=None, rho0=None,
                                                           pin_vertices=False)  # fmt: skip
    with pytest.raises(ValueError, match="pin_vertices=false"):
        run_pmga(dom, cfg, setting="sampled", seed=0)


@pytest.mark.parametrize("node_weights", ["quadrature", "equal"])
def test_node_weights_of_the_weighted_sum(node_weights: str) -> None:
    """``L`` is the node indicator's contributions averaged with the grid's cubature weights
    (a vertex's is a sixth of an interior node's) or, with ``node_weights = equal``, plainly."""
    c = np.random.default_rng(3).normal(size=(3, 4))
    oracle, indicator = Quadratics(c), ind.WeightedSum((1.0,) * 3, (-9.0,) * 3)
    m = manifolds.PolynomialManifold(b=2, degree=2, dim=4, vertex_theta=c + 0.3)
    rho0 = np.random.default_rng(4).normal(scale=0.2, size=m.n_params)
    res = pmga(oracle, m, rho0, indicator, alpha=1.0, iterations=1, step="fixed", tuning="none",
               n_points=28, quadrature="grid", node_weights=node_weights)  # fmt: skip
    t, w = manifolds.simplex_points(2, 28, "grid")
    assert w.max() / w.min() == pytest.approx(6.0)
    contrib = indicator.contributions(oracle(m.phi(rho0, t), order=0).J, t)
    want = contrib.mean() if node_weights == "equal" else w @ contrib / w.sum()
    assert res.history[0]["L"] == pytest.approx(want, rel=1e-12)
    assert abs(contrib.mean() - w @ contrib / w.sum()) > 1e-3  # the two differ here


def _average(entries: Sequence[Mapping[str, Any]], beta: float) -> np.ndarray:
    """The bias-corrected exponential average of the ``rho`` of history ``entries``, by hand."""
    ema = 0.0
    for h in entries:
        ema = beta * ema + (1.0 - beta) * np.asarray(h["rho"], dtype=float)
    return ema / (1.0 - beta ** len(entries))


def test_average_writes_the_front_from_the_mean_of_the_iterates() -> None:
    """``average = β``: the written ``ρ`` is the bias-corrected exponential average of the
    accepted iterates (``history[1:]``), the front is the manifold there, and ``rho_last`` the
    last iterate; ``β = 0`` writes the last iterate."""
    c = np.random.default_rng(5).normal(size=(2, 3))
    oracle, indicator = Quadratics(c), ind.WeightedSum((1.0, 1.0), (-9.0, -9.0))
    m = manifolds.PolynomialManifold(b=1, degree=3, dim=3, vertex_theta=c)
    rho0 = np.random.default_rng(6).normal(size=m.n_params)
    kw = dict(alpha=2.0, iterations=25, step="fixed", tuning="none", n_points=11,
              quadrature="trapezoid")  # fmt: skip
    last = pmga(oracle, m, rho0, indicator, **kw)
    assert "rho_last" not in last.extra
    np.testing.assert_array_equal(last.extra["rho"], last.history[-1]["rho"])
    beta = 0.8
    res = pmga(oracle, m, rho0, indicator, average=beta, **kw)
    assert len(res.history[1:]) == 25
    np.testing.assert_allclose(res.extra["rho"], _average(res.history[1:], beta), rtol=1e-12)
    np.testing.assert_array_equal(res.extra["rho_last"], last.extra["rho"])
    t = np.asarray(res.extra["t"])
    np.testing.assert_allclose(res.theta, m.phi(np.asarray(res.extra["rho"]), t), rtol=1e-12)
    assert np.abs(np.subtract(res.extra["rho"], res.extra["rho_last"])).max() > 1e-6
    for bad in ({"average": 1.0}, {"node_weights": "cubature"}):
        with pytest.raises(ValueError, match=r"average|node_weights"):
            pmga(oracle, m, rho0, indicator, **{**kw, **bad})


def test_average_skips_rejected_trials_and_reaches_the_runner() -> None:
    """With ``revert_halve`` a rejected trial is not an iterate: the average runs over the
    accepted ones only. Through the runner (``average``, ``node_weights`` of the config) the
    run writes the averaged ``ρ`` and the last iterate; with ``target_loss`` it is refused."""
    c = np.random.default_rng(9).normal(size=(2, 3))
    oracle, indicator = Quadratics(c), ind.WeightedSum((1.0, 1.0), (-9.0, -9.0))
    m = manifolds.PolynomialManifold(b=1, degree=2, dim=3, vertex_theta=c)
    rho0 = np.random.default_rng(10).normal(size=m.n_params)
    beta = 0.7
    res = pmga(oracle, m, rho0, indicator, alpha=1000.0, iterations=12, step="fixed",
               tuning="revert_halve", n_points=11, quadrature="trapezoid", average=beta)  # fmt: skip
    assert res.extra["rejected"] > 0 and res.iterations == 12
    np.testing.assert_allclose(res.extra["rho"], _average(res.history[1:], beta), rtol=1e-12)
    with pytest.raises(ValueError, match="target_loss"):
        pmga(oracle, m, rho0, indicator, alpha=1.0, iterations=2, average=beta,
             monitor=lambda r: 1.0, target_loss=1e-3)  # fmt: skip

    dom = Reservoir(2)
    cfg = algorithm_config(dom, "pmga", "sampled", exploration="parameter").replace(
        iterations=3, episodes=4, n_points=3, quadrature="trapezoid", eval_episodes=20,
        average=0.5, node_weights="equal",
    )  # fmt: skip
    out = run_pmga(dom, cfg, setting="sampled", seed=0)
    rhos = np.array([h["rho"] for h in out.history])
    np.testing.assert_allclose(out.extra["rho_last"], rhos[-1])
    assert len(rhos) == 4  # rho0, then the 3 iterates
    np.testing.assert_allclose(out.extra["rho"], _average(out.history[1:], 0.5), rtol=1e-12)
    L = {}
    for weights in ("quadrature", "equal"):
        run = run_pmga(dom, cfg.replace(iterations=0, node_weights=weights), setting="sampled",
                       seed=0)  # fmt: skip
        L[weights] = run.history[0]["L"]
    assert L["equal"] != pytest.approx(L["quadrature"], rel=1e-6)  # the same episodes, reweighted


@pytest.mark.parametrize(("n", "size"), [(2, 3), (21, 21), (100, 105), (1035, 1035)])
def test_front_nodes_on_three_objectives_take_the_nearest_triangular_grid(n, size):
    from mopg.algorithms.pmga import front_nodes

    t = front_nodes(2, n)
    assert t.shape == (size, 2) and np.all(t >= 0) and np.all(t.sum(1) <= 1 + 1e-12)
    np.testing.assert_array_equal(front_nodes(2), front_nodes(2, 1035))  # the default grid
