"""Natural-gradient steps on PMGA's ρ (docs/methods.md §9): the pulled-back Fisher metric and the
KL step, on the LQG's exact oracle."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from mopg.algorithms.pmga import objective_and_gradient
from mopg.domains.lqg import LQG
from mopg.domains.lqg_oracle import ExactLQGOracle
from mopg.experiments.algorithms import make_indicator
from mopg.experiments.configs import apply_sets, default_config, from_dict
from mopg.experiments.manifolds import manifold as pmga_manifold
from mopg.experiments.runner import run_config
from mopg.manifolds import simplex_points


def test_kl_step_on_rho_has_the_requested_divergence() -> None:
    """One KL step of size ε from ρ0: ``Δᵀ F_ρ Δ = ε`` with ``F_ρ`` the node average of
    ``D_ρφᵀ F D_ρφ`` (the exact Fisher of the LQG policies), up to the regulariser."""
    eps = 1e-3
    cfg = default_config("lqg2", "pmga", "exact")
    sets = ["gradient=natural", "step=kl", f"alpha={eps}", "iterations=1", "tuning=none",
            "fisher_reg=0"]  # fmt: skip
    out = run_config(apply_sets(cfg, sets))
    rho0 = np.asarray(cfg["algorithm"]["rho0"], dtype=float)
    delta = np.asarray(out.result.extra["rho"]) - rho0
    dom = LQG(2)
    params = from_dict(cfg).params
    manifold, _ = pmga_manifold(dom, params)
    t, w = simplex_points(1, 512, "trapezoid")
    oracle = ExactLQGOracle(dom, fisher=True)
    _, g, info = objective_and_gradient(manifold, rho0, t, w, oracle, make_indicator(params, 2))
    assert info.F_rho is not None
    np.testing.assert_allclose(delta @ info.F_rho @ delta, eps, rtol=1e-9)
    # and it is the natural direction F_ρ⁻¹ ∇L
    nat = np.linalg.solve(info.F_rho, g)
    np.testing.assert_allclose(delta / np.linalg.norm(delta), nat / np.linalg.norm(nat), atol=1e-9)


def test_natural_pmga_ascends_the_exact_objective() -> None:
    cfg = apply_sets(default_config("lqg2", "pmga", "exact"),
                     ["gradient=natural", "step=kl", "alpha=0.01", "iterations=30"])  # fmt: skip
    out = run_config(cfg)
    L = [h["L"] for h in out.result.history]
    assert all(b >= a for a, b in itertools.pairwise(L))  # revert_halve keeps ascending steps
    assert L[-1] > L[0]


def test_kl_step_needs_natural_gradients() -> None:
    with pytest.raises(ValueError, match="gradient=natural"):
        run_config(apply_sets(default_config("lqg2", "pmga", "exact"), ["step=kl"]))
