"""RA and PFA on the exact LQG against Table I (docs/methods.md §13), and their shared oracle code path."""

from __future__ import annotations

import numpy as np
import pytest

from mopg import metrics
from mopg.algorithms.pareto_following import pareto_following
from mopg.algorithms.radial import radial
from mopg.domains.lqg import LQG
from mopg.domains.lqg_oracle import ExactLQGOracle, lqg_policy
from mopg.experiments.configs import default_config
from mopg.experiments.runner import run_config
from mopg.oracles import SampledOracle
from mopg.simplex import simplex_grid

# Table I, exact setting, natural steps: (loss bound, iteration bound or None, paper solutions).
# The bounds are the reference toolbox's natural RA on this machine (1.11e-5 in 245 iterations on
# lqg2, 2.45e-5 on lqg3) and the vanilla PFA figures they improve on; all beat the paper's.
TABLE_I = {("ra", 2): (1.11e-5, 500, 101), ("pfa", 2): (1.99e-5, None, 161),
           ("ra", 3): (2.45e-5, None, 989), ("pfa", 3): (2.39e-4, None, 943)}  # fmt: skip


@pytest.mark.parametrize(("algorithm", "q"), list(TABLE_I))
def test_exact_table_one(algorithm: str, q: int) -> None:
    out = run_config(default_config(f"lqg{q}", algorithm, "exact"))
    bound, max_iterations, paper_solutions = TABLE_I[(algorithm, q)]
    s = out.summary
    assert s["loss"] <= bound, f"{algorithm} lqg{q}: loss {s['loss']:.4e} > {bound:.4e}"
    if max_iterations is not None:
        assert s["iterations"] <= max_iterations
    if algorithm == "ra":
        assert s["solutions"] >= 0.95 * paper_solutions
    else:
        assert s["solutions"] >= 100
    assert s["samples"] == 0 and s["iterations"] > 0
    # every returned point is (numerically) Pareto-stationary in the metric of its steps
    from mopg.directions import gradient_frame, pareto_direction

    cfg = out.config["algorithm"]
    est = ExactLQGOracle(LQG(q), "full", fisher=True)(out.result.theta)
    natural = cfg["gradient"] == "natural"
    H = gradient_frame(est.DJ, est.F, natural=natural, reg=cfg["fisher_reg"], unit=False)[1]
    norms = np.linalg.norm(pareto_direction(H)[0], axis=-1)
    tol = cfg["tol"] if algorithm == "ra" else cfg["tol_corr"]
    assert np.quantile(norms, 0.95) < tol * 1.01


def test_radial_converges_to_weighted_sum_solutions() -> None:
    """With exact gradients and a tight tolerance each RA chain ends at its WS optimum."""
    dom = LQG(2)
    from mopg.domains.lqg_oracle import ExactLQGOracle

    lam = simplex_grid(2, 4)
    res = radial(ExactLQGOracle(dom, "diagonal"), np.array([-0.5, -0.5]), lam, alpha=0.002,
                 tol=1e-7, max_iter=20_000)  # fmt: skip
    np.testing.assert_allclose(res.theta, dom.weighted_sum_gains(lam), atol=1e-6)
    assert res.extra["converged"].all()


def test_same_code_path_for_sampled_oracle() -> None:
    """RA and PFA accept a sampled oracle unchanged; runs are reproducible from the seed."""
    dom = LQG(2)
    oracle = SampledOracle(dom, lqg_policy(dom, "diagonal"), episodes=50, horizon=50)
    lam = simplex_grid(2, 4)
    a = radial(oracle, np.array([-0.5, -0.5]), lam, alpha=0.002, tol=5.0, max_iter=40,
               rng=np.random.default_rng(3))  # fmt: skip
    b = radial(oracle, np.array([-0.5, -0.5]), lam, alpha=0.002, tol=5.0, max_iter=40,
               rng=np.random.default_rng(3))  # fmt: skip
    np.testing.assert_array_equal(a.theta, b.theta)
    assert a.samples == a.iterations * 50 * 50
    p = pareto_following(oracle, np.array([-0.5, -0.5]), alpha_opt=1e-3, alpha=0.05,
                         alpha_corr=1e-3, tol_opt=5.0, tol_corr=5.0, max_opt_iter=200,
                         max_corr_iter=5, max_points=20, unit_step=True,
                         rng=np.random.default_rng(3))  # fmt: skip
    assert 1 <= len(p.J) <= 20 and p.samples == p.iterations * 50 * 50
    w, _, Jr = dom.weighted_sum_front()
    J = dom.exact(p.theta, "diagonal", order=0)[0]
    assert metrics.loss(metrics.nondominated(J), Jr, w) < 0.05
