"""The sampling protocols of the domains: the typed, domain-specific part of a run's config.

A run's ``algorithm`` section is the algorithm's own config (:mod:`mopg.experiments.configs`)
combined with the protocol of its domain and setting (:func:`mopg.experiments.defaults.
protocol_config`): how episodes are sampled for the gradient estimates, with which policy, and
how learned policies are evaluated (docs/methods.md §2, §4, §15).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from mopg.domains.reservoir import Reservoir
from mopg.estimators import GradientEstimator as Estimator
from mopg.params import Config, param
from mopg.policies import LinearGaussianPolicy


@dataclass(frozen=True)
class SampledProtocol(Config):
    """Sampling protocol of a generic domain: fixed-σ linear-Gaussian policy on the domain's
    features, fresh episodes for evaluation."""

    estimator: Estimator = param("gpomdp", "gradient estimator (docs/methods.md §4)")
    episodes: int = param(100, "episodes per gradient estimate", ge=2)
    horizon: int | None = param(None, "steps per learning episode (null: the domain's)", ge=1)
    sigma: float = param(0.1, "standard deviation of the Gaussian policy", gt=0)
    eval_episodes: int = param(1000, "episodes per evaluation of a learned policy", ge=1)


@dataclass(frozen=True)
class LQGSampling(Config):
    """Sampled setting on the LQG: ``episodes`` rollouts of ``horizon`` steps per estimate."""

    estimator: Estimator = param("gpomdp", "gradient estimator (docs/methods.md §4)")
    episodes: int = param(200, "episodes per estimate", ge=2)
    horizon: int = param(50, "steps per episode", ge=1)


@dataclass(frozen=True)
class ReservoirSampling(Config):
    """Learning protocol shared by the gradient algorithms (docs/methods.md §2): ``s0 ~ U(0, 160)``
    rollouts, then every learned policy evaluated under the evaluation protocol."""

    estimator: Estimator = param("gpomdp", "gradient estimator (docs/methods.md §4)")
    episodes: int = param(1000, "learning episodes per estimate", ge=2)
    horizon: int = param(10, "steps per learning episode", ge=1)
    eval_episodes: int = param(10_000, "evaluation episodes per learned policy", ge=1)
    eval_crn: bool = param(
        True, "common random numbers: one draw of storages and inflows for every evaluated policy"
    )

    def learning_policy(self, domain: Reservoir) -> LinearGaussianPolicy:
        """The policy the oracle explores with: the evaluated ``policy`` unless a protocol
        says otherwise (PMGA's ``learn_sigma``)."""
        return self.policy(domain)  # type: ignore[attr-defined]


@dataclass(frozen=True)
class ReservoirLearning(ReservoirSampling):
    """RA/PFA on the reservoir: logistic-variance policy, penalised and scaled learning rewards."""

    penalty: Literal["none", "printed", "hinge"] = param(
        "hinge", "penalty on infeasible releases during learning (docs/methods.md §2)"
    )
    reward_scale: bool = param(
        True, "divide the learning rewards by the reference code's (20, 20, 2, 1)"
    )
    tau: float = param(50.0, "maximum policy variance of the logistic variance", gt=0)

    def policy(self, domain: Reservoir) -> LinearGaussianPolicy:
        return domain.policy(variance="logistic", tau=self.tau)

    def learning_domain(self, domain: Reservoir) -> Reservoir:
        return domain.learning(
            penalty=self.penalty, normalise=self.reward_scale, horizon=self.horizon
        )


@dataclass(frozen=True)
class ReservoirPMGALearning(ReservoirSampling):
    """PMGA on the reservoir: fixed-σ policy, raw unpenalised learning rewards, 100 steps."""

    sigma: float = param(0.1, "standard deviation of the release policy", gt=0)
    learn_sigma: float = param(
        0.0,
        "standard deviation of the releases while learning (0: sigma); evaluation uses sigma",
        ge=0,
    )

    def policy(self, domain: Reservoir) -> LinearGaussianPolicy:
        return domain.policy(sigma=self.sigma)

    def learning_policy(self, domain: Reservoir) -> LinearGaussianPolicy:
        """The policy the oracle explores with: the same mean weights with ``σ = learn_sigma``.

        The likelihood-ratio gradient's noise grows as ``1/σ``; at the paper's σ = 0.1 the
        estimate of PMGA's ``∇L`` on the reservoir is pure noise (docs/methods.md §9), while
        the gradient of the slightly smoothed objective at σ = 3 is estimated well."""
        return domain.policy(sigma=self.learn_sigma or self.sigma)

    def learning_domain(self, domain: Reservoir) -> Reservoir:
        return domain.learning(penalty="none", normalise=False, horizon=self.horizon)


@dataclass(frozen=True)
class GymProtocol(Config):
    """Sampling protocol of a gym domain: the policy is the domain's (``features``, ``variance``,
    ``sigma``, ``tau`` are domain options), learning budgets in environment steps."""

    estimator: Estimator = param("gpomdp", "gradient estimator (docs/methods.md §4)")
    episodes: int = param(20, "episodes per gradient estimate", ge=2)
    horizon: int | None = param(
        None, "steps per learning episode, at most the domain's horizon (null: the domain's)", ge=1
    )
    max_steps: int | None = param(
        None, "learning budget in environment steps; then the gradients are 0 (null: none)", ge=1
    )
    eval_episodes: int = param(100, "episodes per evaluation of a learned policy", ge=1)
    eval_deterministic: bool = param(
        False, "evaluate the mean action (no exploration noise) instead of the learned Gaussian"
    )
    morl_eval: bool = param(
        False,
        "also evaluate the front by MORL-Baselines' protocol (mean actions, 5 episodes, discounted "
        "returns γ = 0.99: hypervolume, EUM, cardinality): result.json's morl_eval",
    )


@dataclass(frozen=True)
class GymPMGAProtocol(GymProtocol):
    """PMGA on a gym domain: the manifold is pinned at single-objective optima found first
    (``vertex_iters`` unit-gradient steps per objective from θ0) unless ``vertex_theta`` is given."""

    vertex_iters: int = param(30, "single-objective gradient steps per vertex policy", ge=0)
    vertex_alpha: float = param(0.2, "step length of the vertex search (unit gradients)", gt=0)
    vertex_weights: tuple[tuple[float, ...], ...] | None = param(
        None,
        "the vertex search's objective weights, one row of q per vertex (rows summing to 1): "
        "vertex i ascends the weighted sum of row i (null: objective i alone)",
    )
    vertex_seed: int | None = param(
        None,
        "random stream of the vertex search (null: the run's seed; set one to share the "
        "vertices across runs)",
        ge=0,
    )
    front_points: int = param(
        0,
        "points of the returned front, each one evaluated (0: 1001 on 2 objectives, the grid of "
        "1035 on 3; at least 2 otherwise, on 3 objectives the triangular grid nearest)",
        ge=0,
    )
