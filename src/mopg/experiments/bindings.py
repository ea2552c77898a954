"""How a learner talks to each domain family: the oracle of a setting, the evaluation of learned
policies, and the one-policy oracle of ``mopg evaluate``.

Each is a function dispatched on the domain's class (:func:`functools.singledispatch`; a new
domain family adds its own with ``.register(cls, function)``). The generic implementations serve
any simulator with a fixed-σ linear-Gaussian policy ``policy(sigma=...)`` and, optionally, closed
forms (:class:`~mopg.simulator.ExactOracle`), such as a :class:`~mopg.domains.base.DomainBase`.
"""

from __future__ import annotations

import functools
from typing import Any

import numpy as np

from mopg.domains.gym import Budget, GymDomain, GymOracle, GymPGPEOracle, MeanActionPolicy
from mopg.domains.lqg import LQG
from mopg.domains.lqg_oracle import ExactLQGOracle, lqg_policy
from mopg.domains.reservoir import DETERMINISTIC_SIGMA, Reservoir
from mopg.estimators import rollout
from mopg.oracles import SampledOracle
from mopg.pgpe import HyperPolicy, PGPEOracle, whitening_basis
from mopg.simulator import ExactOracle

#: Initial states (and the seed of their stream) behind ``param_basis = whitened``'s metric
WHITENING_STATES, WHITENING_SEED = 4096, 2024


def exploring_parameters(cfg: Any) -> bool:
    """Whether ``cfg`` explores in parameter space (PGPE) rather than with every action."""
    return getattr(cfg, "exploration", "action") == "parameter"  # only RA/PFA/PMGA have it


def _pgpe(
    sim: Any,
    controller: Any,
    cfg: Any,
    setting: str,
    cls: type[PGPEOracle] = PGPEOracle,
    **extra: Any,
) -> PGPEOracle:
    """The parameter-space oracle (:mod:`mopg.pgpe`) over ``controller``'s mean parameters, on
    ``sim``'s episodes of ``cfg.horizon`` steps (``null``: the simulator's); ``cls`` and its
    ``extra`` fields for a subclass (the gym oracle's budget)."""
    if setting != "sampled":
        raise ValueError("exploration=parameter applies to the sampled setting only "
                         "(--setting sampled)")  # fmt: skip
    if cfg.param_starts == "noise_equivalent":
        if not hasattr(sim, "noise_equivalent_starts"):
            raise ValueError(f"param_starts=noise_equivalent is available on the LQG (lqgQ) only, "
                             f"not on {sim.name}; accepted here: domain")  # fmt: skip
        sim = sim.noise_equivalent_starts()
    basis = None
    if cfg.param_basis == "whitened":
        if isinstance(sim, GymDomain):
            raise ValueError("param_basis=whitened is not available on gym:ENV_ID domains (their "
                             "observation normalisation changes while learning)")  # fmt: skip
        # the metric's states: WHITENING_STATES initial states from a fixed stream (no steps)
        states = sim.reset(WHITENING_STATES, np.random.default_rng(WHITENING_SEED))
        basis = whitening_basis(controller, states)
    hyper = HyperPolicy(controller.d_mean, learn_sigma=cfg.learn_param_sigma, sigma=cfg.param_sigma,
                        basis=basis)  # fmt: skip
    return cls(sim, controller, hyper, pairs=cfg.episodes // 2,
               horizon=cfg.horizon or sim.horizon, crn=cfg.param_crn,
               fixed_noise=cfg.param_fixed_noise, **extra)  # fmt: skip


def _no_exact(domain: Any) -> ValueError:
    return ValueError(f"{domain.name} has no exact oracle; use --setting sampled")


# ------------------------------------------------------------------------------ learning oracles
@functools.singledispatch
def oracle(domain: Any, cfg: Any, setting: str, structure: str | None = None) -> tuple[Any, str]:
    """The oracle a gradient algorithm learns with on ``domain`` in ``setting``, and the name of
    the policy parameterisation (``structure``) it uses."""
    exact = isinstance(domain, ExactOracle)
    structure = structure or (domain.exact_structure if exact else None) or "policy"
    if exploring_parameters(cfg):
        return _pgpe(domain, domain.policy(sigma=float(cfg.sigma)), cfg, setting), structure
    if setting == "exact":
        if not exact:
            raise _no_exact(domain)
        return domain.exact_oracle(structure), structure
    learner = SampledOracle(
        domain, domain.policy(sigma=float(cfg.sigma)), episodes=cfg.episodes,
        horizon=cfg.horizon or domain.horizon, estimator=cfg.estimator,
    )  # fmt: skip
    return learner, structure


@oracle.register
def _(domain: LQG, cfg: Any, setting: str, structure: str | None = None) -> tuple[Any, str]:
    """Exact: the closed forms (docs/methods.md §1); sampled: ``a ~ N(K s, σ² I)`` rollouts.
    RA and PFA learn full gains; PMGA's manifolds give diagonal ones."""
    structure = structure or "full"
    if exploring_parameters(cfg):
        controller = lqg_policy(domain, structure)  # type: ignore[arg-type]
        return _pgpe(domain, controller, cfg, setting), structure
    if setting == "exact":
        return ExactLQGOracle(domain, structure), structure  # type: ignore[arg-type]
    learner = SampledOracle(
        domain, lqg_policy(domain, structure), episodes=cfg.episodes,  # type: ignore[arg-type]
        horizon=cfg.horizon or domain.horizon, estimator=cfg.estimator,
    )  # fmt: skip
    return learner, structure


@oracle.register
def _(domain: Reservoir, cfg: Any, setting: str, structure: str | None = None) -> tuple[Any, str]:
    """The learning protocol of ``cfg`` (docs/methods.md §2): its domain and exploring policy."""
    if setting == "exact":
        raise _no_exact(domain)
    if exploring_parameters(cfg):  # the release weights of the paper's features, deterministic
        sim = cfg.learning_domain(domain)  # its horizon is cfg.horizon
        return _pgpe(sim, sim.policy(sigma=DETERMINISTIC_SIGMA), cfg, setting), "policy"
    learner = SampledOracle(
        cfg.learning_domain(domain), cfg.learning_policy(domain), episodes=cfg.episodes,
        horizon=cfg.horizon, estimator=cfg.estimator,
    )  # fmt: skip
    return learner, "policy"


@oracle.register
def _(domain: GymDomain, cfg: Any, setting: str, structure: str | None = None) -> tuple[Any, str]:
    """The budgeted sampled oracle of :class:`~mopg.domains.gym.GymOracle`."""
    if setting == "exact":
        raise _no_exact(domain)
    domain.start_learning()
    if exploring_parameters(cfg):  # deterministic controllers: the mean action, no variance
        learner = gym_pgpe_oracle(domain, cfg, Budget(max_steps=cfg.max_steps), setting)
        domain.watch(learner.diagnostics)
        return learner, structure or "policy"
    learner = GymOracle(
        domain.learning_domain(cfg.horizon), domain.policy(), episodes=cfg.episodes,
        horizon=cfg.horizon or domain.horizon, estimator=cfg.estimator,
        budget=Budget(max_steps=cfg.max_steps), label=domain.name,
    )  # fmt: skip
    domain.watch(learner.diagnostics)
    return learner, structure or "policy"


def gym_pgpe_oracle(
    domain: GymDomain, cfg: Any, budget: Budget | None = None, setting: str = "sampled"
) -> GymPGPEOracle:
    """The parameter-space oracle of a gym run: deterministic linear controllers (the mean
    action of the fixed-variance policy) on the learning domain, charged to ``budget``
    (``None``: a budget of its own without a cap)."""
    return _pgpe(domain.learning_domain(cfg.horizon), domain.policy(variance="fixed"), cfg,
                 setting, GymPGPEOracle, budget=budget or Budget(), label=domain.name)  # fmt: skip


@functools.singledispatch
def archive_coordinates(domain: Any) -> tuple[Any, Any] | None:
    """``(freeze, thaw)`` for RA's archive on ``domain`` (:func:`~mopg.algorithms.radial.radial`):
    none where a policy's parameters mean the same controller throughout learning."""
    del domain
    return None


@archive_coordinates.register
def _(domain: GymDomain) -> tuple[Any, Any] | None:
    """Gym domains: the controllers on the raw observations (``GymDomain.raw_controllers``),
    so that the running normalisation's later statistics do not change an archived one."""
    return domain.raw_controllers, functools.partial(domain.raw_controllers, inverse=True)


# ------------------------------------------------------------------------------ evaluation
@functools.singledispatch
def evaluate(domain: Any, theta: np.ndarray, cfg: Any, *, seed: int, structure: str) -> np.ndarray:
    """``J[n, q]`` of learned policies for the metrics (never the learning estimates): the
    closed form where there is one, else ``eval_episodes`` fresh episodes on the stream
    ``[seed, 1]``."""
    if isinstance(domain, ExactOracle):
        return domain.exact_oracle(structure)(theta, order=0).J
    batch = rollout(
        domain, domain.policy(sigma=float(cfg.sigma)), theta, episodes=cfg.eval_episodes,
        horizon=domain.horizon, rng=np.random.default_rng([seed, 1]), scores=False,
    )  # fmt: skip
    domain.close()
    return batch.returns.mean(1)


@evaluate.register
def _(domain: LQG, theta: np.ndarray, cfg: Any, *, seed: int, structure: str) -> np.ndarray:
    """The exact infinite-horizon returns of the learned gains (docs/methods.md §1)."""
    del cfg, seed
    return domain.exact(theta, structure, order=0)[0]  # type: ignore[arg-type]


@evaluate.register
def _(domain: Reservoir, theta: np.ndarray, cfg: Any, *, seed: int, structure: str) -> np.ndarray:
    """The evaluation protocol (docs/methods.md §2), on its own random stream ``[seed, 1]``;
    with ``cfg.eval_crn`` every policy sees the same initial storages and inflows (the
    differences between the points of a front have a smaller variance, and a 1001-point PMGA
    front costs one draw of the inflows instead of 1001)."""
    del structure
    policy = cfg.policy(domain)
    if exploring_parameters(cfg):  # the learned means as deterministic controllers
        policy = domain.policy(sigma=DETERMINISTIC_SIGMA)
    return domain.evaluate_policies(
        policy, theta, episodes=cfg.eval_episodes, rng=np.random.default_rng([seed, 1]),
        crn=cfg.eval_crn,
    )  # fmt: skip


@evaluate.register
def _(domain: GymDomain, theta: np.ndarray, cfg: Any, *, seed: int, structure: str) -> np.ndarray:
    """``eval_episodes`` fresh episodes of the environment itself per policy, on the random
    stream ``[seed, 1]`` (duplicate rows simulated once), observation statistics frozen; the
    mean action with ``eval_deterministic``."""
    del structure
    if exploring_parameters(cfg):  # the learned means as deterministic controllers
        return domain.evaluate_policies(
            theta, episodes=cfg.eval_episodes, rng=np.random.default_rng([seed, 1]),
            deterministic=True, policy=domain.policy(variance="fixed"),
        )  # fmt: skip
    return domain.evaluate_policies(
        theta, episodes=cfg.eval_episodes, rng=np.random.default_rng([seed, 1]),
        deterministic=bool(cfg.eval_deterministic),
    )  # fmt: skip


# ------------------------------------------------------------------------------ one policy
@functools.singledispatch
def policy_oracle(
    domain: Any, n_params: int, *, exact: bool, episodes: int, horizon: int | None,
    deterministic: bool = False,
) -> tuple[Any, dict[str, Any]]:  # fmt: skip
    """An oracle for one policy of ``n_params`` parameters (``mopg evaluate``) and what to
    report about it; a one-line ``ValueError`` naming the accepted sizes otherwise."""
    if deterministic:
        raise ValueError("--deterministic applies to gym:ENV_ID domains only")
    if exact:
        if not isinstance(domain, ExactOracle):
            raise ValueError(f"{domain.name} has no closed form; use --episodes N (Monte Carlo)")
        exact_oracle = domain.exact_oracle(domain.exact_structure)
        if n_params != exact_oracle.dim:
            raise ValueError(
                f"--theta has {n_params} values; {domain.name} takes {exact_oracle.dim}"
            )
        return exact_oracle, {"setting": "exact"}
    policy = domain.policy()
    if n_params != policy.d:
        raise ValueError(f"--theta has {n_params} values; {domain.name} takes {policy.d}")
    h = horizon or domain.horizon
    return SampledOracle(domain, policy, episodes=episodes, horizon=h), {
        "setting": "sampled", "episodes": episodes, "horizon": h,
    }  # fmt: skip


@policy_oracle.register
def _(
    domain: LQG, n_params: int, *, exact: bool, episodes: int, horizon: int | None,
    deterministic: bool = False,
) -> tuple[Any, dict[str, Any]]:  # fmt: skip
    """A diagonal (``q`` values) or full (``q²``, column-major) gain."""
    if deterministic:
        raise ValueError("--deterministic applies to gym:ENV_ID domains only")
    if n_params == domain.q:
        structure = "diagonal"
    elif n_params == domain.q * domain.q:
        structure = "full"
    else:
        raise ValueError(
            f"--theta has {n_params} values; {domain.name} takes {domain.q} (diagonal K) or "
            f"{domain.q * domain.q} (full K, column-major)"
        )
    if exact:
        return ExactLQGOracle(domain, structure), {"structure": structure, "setting": "exact"}
    h = horizon or domain.horizon
    learner = SampledOracle(domain, lqg_policy(domain, structure), episodes=episodes, horizon=h)
    info = {"structure": structure, "setting": "sampled", "episodes": episodes, "horizon": h}
    return learner, info


@policy_oracle.register
def _(
    domain: Reservoir, n_params: int, *, exact: bool, episodes: int, horizon: int | None,
    deterministic: bool = False,
) -> tuple[Any, dict[str, Any]]:  # fmt: skip
    """The fixed-σ release policy under this domain's (evaluation) protocol."""
    if deterministic:
        raise ValueError("--deterministic applies to gym:ENV_ID domains only")
    if exact:
        raise ValueError(f"{domain.name} has no closed form; use --episodes N (Monte Carlo)")
    if n_params != 5:
        raise ValueError(
            f"--theta has {n_params} values; {domain.name} takes 5 (the mean weights of the "
            "bias and the 4 radial features; sigma = 0.1 is fixed)"
        )
    h = horizon or domain.horizon
    learner = SampledOracle(domain, domain.policy(), episodes=episodes, horizon=h)
    info = {"setting": "sampled", "protocol": domain.protocol, "returns": "per-step average",
            "episodes": episodes, "horizon": h}  # fmt: skip
    return learner, info


@policy_oracle.register
def _(
    domain: GymDomain, n_params: int, *, exact: bool, episodes: int, horizon: int | None,
    deterministic: bool = False,
) -> tuple[Any, dict[str, Any]]:  # fmt: skip
    """The domain's policy (or its mean action), observation statistics frozen."""
    if exact:
        raise ValueError(f"{domain.name} has no closed form; use --episodes N (Monte Carlo)")
    policy = domain.policy()
    if n_params != policy.d:
        var = (f"sigma = {domain.sigma:g} fixed" if domain.variance == "fixed"
               else f"then {policy.d_var} logistic-variance w")  # fmt: skip
        raise ValueError(
            f"--theta has {n_params} values; {domain.name} with features {domain.features!r} "
            f"takes {policy.d} ({domain.action_dim} action(s) x {domain.n_features} features, "
            f"column-major; {var}); `mopg describe {domain.name}` prints the layout"
        )
    h = horizon or domain.horizon
    domain.learning_domain(h)  # refuses a horizon beyond the episodes' end
    domain.freeze()
    if deterministic:
        policy = MeanActionPolicy(policy)
    learner = SampledOracle(domain, policy, episodes=episodes, horizon=h)
    info = {"setting": "sampled", "returns": domain.describe()["returns"],
            "episodes": episodes, "horizon": h, "deterministic": deterministic}  # fmt: skip
    return learner, info
