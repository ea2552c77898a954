"""PFA's weighted correction, its phase-1 objective ``first`` and ``widen_every``
(docs/methods.md §7), against the LQG's exact weighted-sum optima."""

from __future__ import annotations

import numpy as np
import pytest

from mopg.algorithms.pareto_following import Geometry, correct, pareto_following
from mopg.domains.lqg import LQG
from mopg.domains.lqg_oracle import ExactLQGOracle
from mopg.experiments.configs import apply_sets, default_config
from mopg.experiments.runner import run_config
from mopg.oracles import Tally
from mopg.simplex import simplex_grid

KW = {"alpha_opt": 0.5, "alpha": 0.05, "alpha_corr": 0.5, "tol_opt": 1e-6, "tol_corr": 1e-6,
      "max_opt_iter": 20_000, "max_corr_iter": 20_000, "require_improvement": False}  # fmt: skip


def _run(first: int, divisions: int = 4):
    dom = LQG(2)
    oracle = ExactLQGOracle(dom, fisher=True)
    res = pareto_following(
        oracle, np.full(2, -0.5), geometry=Geometry(natural=True), divisions=divisions,
        first=first, **KW,
    )  # fmt: skip
    return dom, oracle, res


@pytest.mark.parametrize("first", [0, 1])
def test_weighted_correction_visits_the_grid_and_ends_at_each_weights_optimum(first: int) -> None:
    """Every grid weight is visited once, phase 1 at ``e_first``; each interior point is the
    Riccati gain of its weight, and ``J`` is in the domain's objective order."""
    dom, oracle, res = _run(first)
    lam = res.extra["lam"]
    grid = simplex_grid(2, 4)
    assert len(lam) == len(grid)
    np.testing.assert_array_equal(np.sort(lam[:, 0]), grid[:, 0])
    np.testing.assert_array_equal(lam[0], np.eye(2)[first])
    interior = (lam > 0).all(axis=1)
    np.testing.assert_allclose(
        res.theta[interior], dom.weighted_sum_gains(lam[interior]), atol=1e-4
    )
    np.testing.assert_allclose(res.J, oracle(res.theta, order=0).J, rtol=1e-12)


def test_the_walk_from_either_end_finds_the_same_points() -> None:
    _, _, a = _run(0)
    _, _, b = _run(1)
    order_a, order_b = np.argsort(a.extra["lam"][:, 0]), np.argsort(b.extra["lam"][:, 0])
    np.testing.assert_allclose(a.theta[order_a][1:-1], b.theta[order_b][1:-1], atol=2e-4)


def test_paper_correction_is_unchanged_by_the_new_options() -> None:
    """``divisions = 0`` and ``first = 0`` are the paper's PFA (min-norm correction)."""
    cfg = default_config("lqg2", "pfa", "exact")
    plain = run_config(cfg).result
    explicit = run_config(apply_sets(cfg, ["correction=pareto", "first=1"])).result
    np.testing.assert_array_equal(plain.theta, explicit.theta)
    assert "lam" not in plain.extra


def test_widen_every_starts_every_correction_at_theta0s_variance() -> None:
    base = default_config("dam2", "pfa", "sampled", seed=100)
    sets = ["max_opt_iter=3", "max_corr_iter=0", "episodes=20", "eval_episodes=10",
            "correction=weighted", "divisions=3", "widen_variance=true", "widen_every=true",
            "first=2", "preferences=box"]  # fmt: skip
    out = run_config(apply_sets(base, sets))
    theta0 = np.array(base["algorithm"]["theta0"])
    theta, lam = out.result.theta, out.result.extra["lam"]
    assert len(theta) == 4
    np.testing.assert_array_equal(lam[0], [0.0, 1.0])
    assert np.all(theta[:, -1] == theta0[-1])  # no correction step: every point at θ0's w


@pytest.mark.parametrize(
    ("sets", "message"),
    [
        (["widen_variance=false", "widen_every=true"], "widen_every has no effect"),
        (["first=3"], "first must be"),
    ],
)
def test_pfa_options_without_effect_or_out_of_range_are_refused(sets, message) -> None:
    base = default_config("dam2", "pfa", "sampled", seed=0)
    with pytest.raises(ValueError, match=message):
        run_config(apply_sets(base, [*sets, "max_opt_iter=1", "episodes=5"]))


@pytest.mark.parametrize("algorithm", ["ra", "pfa"])
def test_sigma_min_keeps_the_logistic_variance_above_its_floor(algorithm: str) -> None:
    """A floor of σ = 3 on dam2 (θ0 starts at σ² = 36.6): every learned policy keeps
    ``v = τ/(1 + e^{−w}) ≥ 9``, and the floor binds (without it the variance falls below)."""
    base = default_config("dam2", algorithm, "sampled", seed=100)
    sets = ["episodes=20", "eval_episodes=10"]
    if algorithm == "ra":
        sets += ["alpha=0.5", "max_iter=20"]
    else:
        sets += [
            "alpha_opt=1",
            "max_opt_iter=20",
            "max_corr_iter=10",
            "widen_variance=false",
            "widen_every=false",
        ]
    tau = base["algorithm"]["tau"]

    def variances(extra: list[str]) -> np.ndarray:
        w = run_config(apply_sets(base, sets + extra)).result.theta[:, -1]
        return tau / (1.0 + np.exp(-w))

    assert variances([]).min() < 9.0
    assert variances(["sigma_min=3"]).min() >= 9.0 * (1 - 1e-12)


def test_sigma_min_needs_a_logistic_variance() -> None:
    with pytest.raises(ValueError, match="logistic variance"):
        run_config(apply_sets(default_config("lqg2", "ra", "sampled"), ["sigma_min=0.1"]))


def test_an_averaged_correction_returns_the_average_of_its_iterates() -> None:
    """``average = β``: a correction returns ``Σ_k β^(N−k)(1−β) θ_k / (1 − β^N)`` over its
    iterates ``θ_1 … θ_N`` — those of the same correction without averaging, stopped after
    ``k`` steps (exact LQG oracle: deterministic)."""
    oracle = ExactLQGOracle(LQG(2), fisher=True)
    start = np.array([[-0.3, -0.6]])
    lam = np.array([[0.3, 0.7]])
    kw = {"alpha_corr": 0.2, "tol_corr": 0.0, "tally": Tally(), "lam": lam, "rng": None}
    plain = Geometry(natural=True)
    beta, n = 0.8, 12
    iterates = [correct(oracle, start, max_corr_iter=k, geometry=plain, **kw).theta[0]
                for k in range(1, n + 1)]  # fmt: skip
    ema = np.zeros(2)
    for t in iterates:
        ema = beta * ema + (1 - beta) * t
    averaged = correct(oracle, start, max_corr_iter=n, geometry=Geometry(natural=True, average=beta),
                       **kw).theta[0]  # fmt: skip
    np.testing.assert_allclose(averaged, ema / (1 - beta**n), rtol=1e-12)
    assert np.abs(averaged - iterates[-1]).max() > 1e-4  # the average is not the last iterate
    with pytest.raises(ValueError, match="average must be in"):
        Geometry(average=1.0)
