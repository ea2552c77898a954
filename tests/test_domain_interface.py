"""A new domain, defined only here and registered through the public interface, runs RA, PFA and
PMGA in both settings with no change to the library: the simulator registered with
``mopg.domains.register_domain``, its defaults with ``mopg.experiments.defaults.register_family``;
the generic bindings of ``mopg.experiments`` give its oracles, evaluation and manifold.

The domain: two objectives ``r_i = −‖a − c_i‖²`` of a one-step episode with a Gaussian action
``a ~ N(θ, σ² I)`` (two actions, a constant bias feature), ``c_1 = (0, 0)``, ``c_2 = (1, 1)``.
Closed forms: ``J_i = −‖θ − c_i‖² − 2σ²``, ``∇J_i = −2 (θ − c_i)``, ``∇²J_i = −2 I``; its Pareto
set is the segment ``θ = t c_2``, and the weighted-sum optimum for ``w`` is ``θ = w_2 c_2``.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from typing import Any

import numpy as np
import pytest

from _targets import C, Targets, TargetsExact
from mopg import metrics
from mopg.domains import make_domain, register_domain, unregister_domain
from mopg.experiments.configs import apply_sets, default_config
from mopg.experiments.defaults import generic_defaults, register_family
from mopg.experiments.runner import run_config
from mopg.simplex import simplex_grid


@dataclass(frozen=True)
class TwoTargets(Targets):
    """The toy domain with its closed forms and its weighted-sum front."""

    exact_structure = "mean"

    def exact_oracle(self, structure: str) -> TargetsExact:
        return TargetsExact(self.sigma)

    def reference_front(self) -> tuple[np.ndarray, np.ndarray]:
        w = simplex_grid(2, 100)
        return w, TargetsExact(self.sigma)(w[:, 1:2] * C[1]).J


def targets_defaults(domain: TwoTargets, algorithm: str, setting: str) -> dict[str, Any]:
    """The test domain's defaults, registered with experiments.defaults.register_family."""
    out = generic_defaults(domain, algorithm, setting)
    if setting == "sampled":
        out.update(sigma=domain.sigma, episodes=400, eval_episodes=100)
    if algorithm in ("ra", "pfa"):
        out.update(theta0=[1.0, 0.0])  # off the Pareto set (θ = 0 optimises J_1 already)
    if algorithm == "ra":
        out.update(directions=10, alpha=0.2, tol=0.05 if setting == "exact" else 0.3)
    if algorithm == "pfa":
        out.update(alpha=0.1, alpha_opt=0.2, alpha_corr=0.1, tol_opt=0.02, tol_corr=0.02)
        if setting == "sampled":
            out.update(require_improvement=False, max_points=30, max_corr_iter=5,
                       tol_opt=0.2, tol_corr=0.3)  # fmt: skip
    if algorithm == "pmga":
        out.update(vertex_theta=[[0.0, 0.0], [1.0, 1.0]], iterations=20, alpha=0.5)
        if setting == "sampled":
            out.update(integration="monte_carlo", n_points=5, tuning="none", alpha=0.05)
    return out


@pytest.fixture
def targets():
    register_domain(
        "targets", r"targets", lambda m, **o: TwoTargets(**o), "targets (a test domain)",
        TwoTargets,
    )  # fmt: skip
    register_family(TwoTargets, defaults=targets_defaults)
    yield
    unregister_domain("targets")


@pytest.mark.parametrize("setting", ["exact", "sampled"])
@pytest.mark.parametrize("algorithm", ["ra", "pfa", "pmga"])
def test_new_domain_runs_every_gradient_algorithm(targets, algorithm: str, setting: str) -> None:
    config = default_config("targets", algorithm, setting, seed=3)
    assert config["domain"] == {"name": "targets", "sigma": 0.5}
    out = run_config(config)
    s = out.summary
    # the learned front is measured with the domain's exact oracle against its reference front
    assert s["loss"] is not None and s["hypervolume"] is not None
    w, ref = TwoTargets().reference_front()
    J = TargetsExact(0.5)(out.result.theta).J
    assert np.allclose(out.result.J, J)
    assert s["loss"] == pytest.approx(metrics.loss(metrics.nondominated(J), ref, w))
    bound = 0.02 if setting == "exact" else 0.1
    assert s["loss"] < bound, s
    # the policies found lie near the Pareto set θ = t (1, 1), t in [0, 1]
    theta = out.result.theta
    assert np.all(np.abs(theta[:, 0] - theta[:, 1]) < (0.05 if setting == "exact" else 0.3))
    assert (s["samples"] == 0) == (setting == "exact")


def test_new_domain_config_is_validated_and_unknown_names_refused(targets) -> None:
    config = default_config("targets", "ra", "exact")
    with pytest.raises(ValueError, match="alpha must be > 0"):
        apply_sets(config, ["alpha=-1"])
    with pytest.raises(ValueError, match="unknown config key"):
        apply_sets(config, ["episodes=10"])  # no sampling protocol in the exact setting
    with pytest.raises(ValueError, match="does not run on"):
        default_config("targets", "sdp")
    unregister_domain("targets")
    with pytest.raises(ValueError, match=re.escape("unknown domain 'targets'")):
        make_domain("targets")
