"""Natural gradients, the KL step and the statistical stopping rule (docs/methods.md §4–§7).

* The exact Fisher of the LQG policy is the Hessian of the KL divergence between nearby policies
  (checked by finite differences of a KL computed from state moments summed step by step), and
  the natural gradient has the closed form ``−2 Σ (R_i K + γ P_i A_K)``.
* The KL step ``√(ε / gᵀF⁻¹g) F⁻¹g`` has second-order KL ``ε/2``.
* The Pareto-direction test stops rarely at a non-optimal θ and mostly at a Pareto-optimal one,
  measured over fixed seeds.
"""

from __future__ import annotations

import numpy as np
import pytest

from mopg.directions import direction_se, fisher_metric, gradient_frame, pareto_direction
from mopg.domains.lqg import LQG
from mopg.domains.lqg_oracle import ExactLQGOracle, lqg_policy
from mopg.experiments.configs import apply_sets, default_config
from mopg.experiments.runner import run_config
from mopg.oracles import SampledOracle
from mopg.steps import KL, Unit


def _kl(dom: LQG, theta: np.ndarray, delta: np.ndarray, weights: np.ndarray) -> float:
    """``Σ_t w_t E_{s_t}[KL(π_θ(·|s) || π_{θ+δ}(·|s))]`` with the state moments of π_θ summed
    step by step (for equal covariances the Gaussian KL is ``½ ‖ΔK s‖²_{Σ⁻¹}``)."""
    K = dom.gain(theta[None], "full")[0]
    dK = dom.gain(delta[None], "full")[0]
    A = np.eye(dom.q) + K
    S = np.outer(dom.s0, dom.s0)
    total = 0.0
    for w in weights:
        total += w * 0.5 * np.trace(dK.T @ dK @ S) / dom.sigma**2
        S = A @ S @ A.T + dom.Sigma
    return total


def _hessian_fd(f, d: int, h: float = 1e-3) -> np.ndarray:
    E = np.eye(d) * h
    return np.array(
        [[(f(E[i] + E[j]) - f(E[i] - E[j]) - f(-E[i] + E[j]) + f(-E[i] - E[j])) / (4 * h * h)
          for j in range(d)] for i in range(d)]
    )  # fmt: skip


@pytest.mark.parametrize("q", [2, 3])
def test_exact_fisher_is_the_hessian_of_the_kl(q: int) -> None:
    dom = LQG(q)
    theta = (-0.5 * np.eye(q) + 0.05 * np.ones((q, q))).reshape(-1, order="F")
    d = q * q
    discounted = dom.gamma ** np.arange(400)  # the discounted state distribution (to 1e-18)
    F_kl = _hessian_fd(lambda dl: _kl(dom, theta, dl, discounted), d)
    np.testing.assert_allclose(dom.discounted_fisher(theta[None], "full")[0], F_kl, rtol=1e-6)
    trajectory = np.ones(dom.horizon)  # the H-step trajectory: what eNAC estimates
    F_traj = _hessian_fd(lambda dl: _kl(dom, theta, dl, trajectory), d)
    np.testing.assert_allclose(dom.fisher(theta[None], "full")[0], F_traj, rtol=1e-6)


def test_natural_gradient_closed_form() -> None:
    dom = LQG(3)
    theta = (-0.5 * np.eye(3) + 0.05).reshape(1, -1, order="F")
    est = ExactLQGOracle(dom, "full", fisher=True)(theta)
    nat = np.linalg.solve(est.F[0], est.DJ[0].T).T  # (q, d)
    K = dom.gain(theta, "full")[0]
    A = np.eye(3) + K
    # P_i from its Lyapunov equation P = Q_i + KᵀR_iK + γ AᵀPA, by fixed-point iteration
    for i in range(3):
        P = np.zeros((3, 3))
        for _ in range(2000):
            P = dom.Q[i] + K.T @ dom.R[i] @ K + dom.gamma * A.T @ P @ A
        closed = -2.0 * dom.Sigma @ (dom.R[i] @ K + dom.gamma * P @ A)
        np.testing.assert_allclose(nat[i], closed.reshape(-1, order="F"), rtol=1e-8)


def test_kl_step_has_the_requested_divergence() -> None:
    rng = np.random.default_rng(5)
    M = rng.normal(size=(4, 6, 6))
    F = M @ M.transpose(0, 2, 1) + np.eye(6)
    g = rng.normal(size=(4, 6))
    metric = fisher_metric(F, 0.0)
    h = metric.whiten(g[:, None, :])[:, 0]
    n = metric.ascent(h)  # F⁻¹ g
    np.testing.assert_allclose(n, np.linalg.solve(F, g[..., None])[..., 0], rtol=1e-10)
    delta, _ = KL().update(n, None, 0.01, norm2=(h * h).sum(-1))
    kl2 = 0.5 * np.einsum("pi,pij,pj->p", delta, F, delta)
    np.testing.assert_allclose(kl2, 0.005, rtol=1e-10)


def _stop_rate(theta: np.ndarray, seeds: range, z: float) -> float:
    dom = LQG(2)
    oracle = SampledOracle(
        dom, lqg_policy(dom, "full"), episodes=400, horizon=50, fisher=True, contributions=True
    )
    stops = 0
    for seed in seeds:
        est = oracle(theta[None], rng=np.random.default_rng(seed))
        metric, H, norms = gradient_frame(est.DJ, est.F, natural=True, reg=1e-6, unit=False)
        d, lam = pareto_direction(H)
        se = direction_se(est.DJ_episodes, metric, lam, norms)
        stops += int(np.linalg.norm(d[0]) < 0.01 + z * se[0])
    return stops / len(seeds)


def test_statistical_stop_rarely_fires_off_the_front_and_mostly_on_it() -> None:
    """The preset's z = 0.5 with 400 episodes, over 40 fixed seeds: no false stop at RA's start
    ``−0.5 I`` (measured 0/40; 1/40 at ``−0.55 I``, nearer the front), and at the equal-weight
    optimum a stop in 16/40 evaluations, so a chain that has arrived stops within a few steps
    (``0.6⁵ ≈ 8 %`` chance of five more)."""
    dom = LQG(2)
    off = (-0.5 * np.eye(2)).reshape(-1, order="F")
    on = np.diag(dom.weighted_sum_gains(np.array([[0.5, 0.5]]))[0]).reshape(-1, order="F")
    assert _stop_rate(off, range(40), 0.5) <= 0.05
    assert _stop_rate(on, range(40), 0.5) >= 0.3


def test_widen_variance_resets_the_variance_after_phase_one() -> None:
    base = default_config("dam2", "pfa", "sampled", seed=100)
    sets = ["max_opt_iter=3", "max_points=2", "max_corr_iter=0", "episodes=50", "eval_episodes=10",
            "widen_every=false"]  # fmt: skip
    plain = run_config(apply_sets(base, [*sets, "widen_variance=false"])).result.theta
    widened = run_config(apply_sets(base, [*sets, "widen_variance=true"])).result.theta
    theta0 = np.array(base["algorithm"]["theta0"])
    assert plain[0, -1] != theta0[-1]  # the phase 1 moved the logistic-variance parameter
    assert widened[0, -1] == theta0[-1]
    assert np.array_equal(widened[0, :-1], plain[0, :-1])  # same draws, same mean parameters
    with pytest.raises(ValueError, match="variance parameters"):
        run_config(apply_sets(default_config("lqg2", "pfa", "sampled"), ["widen_variance=true"]))


def test_direction_stop_ends_each_chain_at_its_weighted_sum_optimum() -> None:
    """``stop_on="direction"`` (exact, vanilla, no unit scaling): chain ``λ`` stops where
    ``Σ λ_j ∇J_j = 0``, i.e. at the weighted-sum optimum of ``λ`` (the Riccati gain)."""
    from mopg.algorithms.radial import radial
    from mopg.simplex import simplex_grid

    dom = LQG(2)
    oracle = ExactLQGOracle(dom, fisher=True)
    lam = simplex_grid(2, 4)[1:-1]  # interior weights: the extremes' optima lie at the boundary
    kw = {"alpha": 0.5, "tol": 1e-5, "max_iter": 20_000, "natural": True}
    by_dir = radial(oracle, np.full(2, -0.5), lam, stop_on="direction", **kw)
    gains = dom.weighted_sum_gains(lam)  # (p, 2) diagonal gains
    assert bool(np.all(by_dir.extra["converged"]))
    np.testing.assert_allclose(by_dir.theta, gains, atol=1e-4)


def test_stop_patience_needs_consecutive_passes() -> None:
    """With an exact oracle a chain that passes the test keeps passing it, so ``stop_patience=k``
    takes exactly ``k − 1`` more steps per chain than ``k = 1``."""
    from mopg.algorithms.radial import radial
    from mopg.simplex import simplex_grid

    dom = LQG(2)
    oracle = ExactLQGOracle(dom, fisher=True)
    lam = simplex_grid(2, 4)
    kw = {"alpha": 0.5, "tol": 1e-3, "max_iter": 20_000, "stop_on": "direction", "natural": True}
    one = radial(oracle, np.full(2, -0.5), lam, **kw)
    three = radial(oracle, np.full(2, -0.5), lam, stop_patience=3, **kw)
    np.testing.assert_array_equal(three.extra["steps"], one.extra["steps"] + 2)


def test_shared_sample_budget_is_never_exceeded_and_is_used() -> None:
    """``max_samples``: the chains together spend at most the budget, and stop only when one
    more iteration of the active chains would not fit."""
    from mopg.algorithms.radial import radial
    from mopg.simplex import simplex_grid

    dom = LQG(2)
    oracle = SampledOracle(dom, lqg_policy(dom, "diagonal"), episodes=20, horizon=10)
    lam = simplex_grid(2, 3)
    per_iteration = 20 * 10  # environment steps of one chain's estimate
    budget = 37 * per_iteration + 50
    res = radial(
        oracle, np.full(2, -0.5), lam, alpha=0.005, tol=0.0, max_iter=10_000, step=Unit(),
        max_samples=budget, rng=np.random.default_rng(0),
    )  # fmt: skip
    assert res.samples <= budget
    assert budget - res.samples < len(lam) * per_iteration
    assert int(res.extra["steps"].sum()) == res.iterations
