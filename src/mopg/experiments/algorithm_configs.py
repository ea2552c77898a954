"""The typed config of every algorithm (frozen dataclasses with documented, range-checked
fields; :mod:`mopg.params`) and :data:`ALGORITHMS`, the table of them. A config class's defaults
are those of a generic domain; :mod:`mopg.experiments.defaults` holds the presets per family."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from mopg.params import Config, param


# ------------------------------------------------------------------------------ algorithm configs
@dataclass(frozen=True)
class WSConfig(Config):
    """Exact weighted-sum front of the LQG (docs/methods.md §10)."""

    divisions: int = param(1000, "divisions of the simplex grid of weights", ge=1)


@dataclass(frozen=True)
class LimitConfig(Config):
    """Policy-class limit of the reservoir's linear releases (docs/methods.md §10)."""

    episodes: int = param(100, "learning episodes per objective evaluation (common draws)", ge=1)
    horizon: int = param(100, "steps per learning episode", ge=1)
    max_evaluations: int = param(1500, "Nelder-Mead evaluations per weight", ge=10)
    eval_episodes: int = param(10_000, "evaluation episodes per optimised policy", ge=1)


@dataclass(frozen=True)
class SDPConfig(Config):
    """Stochastic dynamic programming front of the reservoir (docs/methods.md §10, docs/sdp.md).

    The defaults are those of dam2's reference front (``mopg.algorithms.sdp.defaults(2)``, which
    the cached reference is computed with; tests/test_defaults.py holds them equal); dam3's
    weight grid is set by :mod:`mopg.experiments.defaults`."""

    quadrature: Literal["equiprobable", "gauss-hermite"] = param(
        "equiprobable", "inflow quadrature rule"
    )
    divisions: int = param(10, "divisions of the simplex grid of weights", ge=1)
    storage_nodes: int = param(81, "storage grid nodes on [0, storage_max]", ge=2)
    release_nodes: int = param(41, "post-release storage candidates on [0, 100]", ge=2)
    inflow_nodes: int = param(21, "inflow quadrature cells", ge=1)
    storage_max: float = param(200.0, "upper end of the storage grid", gt=0)
    criterion: Literal["discounted", "average"] = param("discounted", "SDP criterion")
    discount: float = param(0.99, "discount of the discounted criterion", gt=0, lt=1)
    normalisation: Literal["box", "reference", "none"] = param(
        "box", "divisors of the objectives before weighting"
    )
    tie_break: float = param(1e-3, "pull of the weights towards the centroid", ge=0, lt=1)
    tolerance: float = param(1e-9, "value-iteration stop: span seminorm of the update", gt=0)
    max_iterations: int = param(20_000, "maximum value-iteration sweeps", ge=1)
    eval_episodes: int = param(200_000, "evaluation episodes per policy", ge=1)
    eval_horizon: int = param(100, "steps per evaluation episode", ge=1)


@dataclass(frozen=True)
class FQIConfig(Config):
    """Fitted Q-iteration with Extra-Trees, one run per weight (docs/methods.md §11, docs/fqi.md).

    The defaults are dam2's (the options of ``mopg.algorithms.fqi.fqi`` beside them are its
    Python defaults, held equal by tests/test_defaults.py); more objectives change the sizes in
    :mod:`mopg.experiments.defaults`."""

    n_samples: int = param(10_000, "one-step transitions collected", ge=1)
    normalisation: Literal["box", "reference", "none"] = param(
        "box", "divisors of the objectives before weighting"
    )
    horizon: int = param(10, "steps per collection episode", ge=1)
    n_iterations: int = param(20, "fitted-Q iterations", ge=1)
    gamma: float = param(0.99, "discount of the fitted Q-functions", gt=0, lt=1)
    release_step: float = param(10.0, "spacing of the candidate releases", gt=0)
    release_max: float = param(160.0, "largest candidate release", gt=0)
    n_estimators: int = param(50, "trees per Extra-Trees regressor", ge=1)
    min_samples_leaf: int = param(50, "minimum samples per leaf", ge=1)
    max_features: float = param(1.0, "fraction of features tried per split", gt=0, le=1)
    weight_divisions: int = param(10, "divisions of the simplex grid of weights", ge=1)
    storage_step: float = param(0.5, "spacing of the greedy-policy storage grid", gt=0)
    storage_max: float = param(200.0, "upper end of the greedy-policy storage grid", gt=0)
    eval_episodes: int = param(10_000, "evaluation episodes per policy", ge=1)
    n_jobs: int = param(2, "parallel jobs of the regressor", ge=1)
    regressor: Literal["sklearn", "compiled"] = param(
        "sklearn", "Extra-Trees implementation: scikit-learn's, or mopg's compiled one"
    )
    regrow_period: int = param(
        1,
        "compiled: each tree is grown anew every this many fits, its leaves refitted between",
        ge=1,
    )


@dataclass(frozen=True)
class MOFQIConfig(FQIConfig):
    """Multi-objective FQI: one regressor with the weight as an input (docs/methods.md §11)."""

    tuple_weights: Literal["random", "grid"] = param("random", "weights of the tuples")
    n_tuples: int = param(50_000, "weight-augmented tuples per iteration", ge=1)


@dataclass(frozen=True)
class _Exploration(Config):
    """How the gradient algorithms explore (docs/methods.md §4, §17)."""

    exploration: Literal["action", "parameter"] = param(
        "action",
        "noise on every action, likelihood ratios over trajectories; or parameter: a Gaussian "
        "hyper-policy over the controller's parameters, one draw per episode (PGPE, "
        "docs/methods.md §17)",
    )
    param_sigma: float = param(
        1.0, "parameter exploration: the hyper-policy's initial standard deviation", gt=0
    )
    learn_param_sigma: bool = param(
        True, "parameter exploration: learn the hyper-policy's sigma (as log sigma)"
    )
    param_crn: bool = param(
        True, "parameter exploration: the two episodes of an antithetic pair share their noise"
    )
    param_fixed_noise: bool = param(
        False,
        "parameter exploration: every estimate simulates from the same environment noise, drawn "
        "once per run (PEGASUS; docs/methods.md §17)",
    )
    param_starts: Literal["domain", "noise_equivalent"] = param(
        "domain",
        "parameter exploration: episodes start from the domain's initial states, or (LQG) from "
        "s0 + N(0, γΣ/(1−γ)), where the deterministic returns are the Gaussian policy's up to a "
        "constant (docs/methods.md §17)",
    )
    param_basis: Literal["identity", "whitened"] = param(
        "identity",
        "parameter exploration: perturb the raw parameters, or whitened ones (isotropic in the "
        "controller's actions over the initial states; docs/methods.md §17)",
    )


@dataclass(frozen=True)
class _FromTheta0(_Exploration):
    """Gradient algorithms that start from one policy (RA, PFA): the start, the geometry of the
    steps and the statistical stopping test (docs/methods.md §5–§7)."""

    theta0: tuple[float, ...] | None = param(None, "initial policy parameters (null: zeros)")
    gradient: Literal["vanilla", "natural"] = param(
        "vanilla", "natural: steps and Pareto directions in the Fisher metric, F⁻¹∇J"
    )
    fisher_reg: float = param(1e-6, "natural: Fisher regulariser, F + fisher_reg·(tr F/d)·I", ge=0)
    stop_z: float = param(
        0.0, "sampled: a Pareto direction counts as zero below tol + stop_z standard errors", ge=0
    )
    sigma_min: float = param(
        0.0, "logistic variance: keep sigma >= sigma_min during learning (0: no floor)", ge=0
    )


@dataclass(frozen=True)
class RAConfig(_FromTheta0):
    """Radial algorithm, paper Algorithm 1 (docs/methods.md §6)."""

    step: Literal["fixed", "unit", "kl"] = param("fixed", "alpha·S, alpha·S/|S|, √(alpha/SᵀFS)·S")
    directions: int = param(20, "divisions of the simplex grid of preferences", ge=1)
    preferences: Literal["uniform", "box"] = param(
        "uniform",
        "grid uniform on the simplex of the learning objectives, or of the objectives "
        "normalised by utopia − antiutopia (the reference fronts' weights)",
    )
    weights: tuple[tuple[float, ...], ...] | None = param(
        None,
        "the chains' preference vectors, one row of q non-negative weights per chain, on the "
        "objectives `preferences` names; rows are normalised to sum 1, repeats run as separate "
        "chains (null: the grid of `directions`)",
    )
    alpha: float = param(0.1, "step size (kl: the KL bound ε)", gt=0)
    tol: float = param(0.05, "a chain stops when its Pareto direction is shorter", ge=0)
    stop_on: Literal["pareto", "direction"] = param(
        "pareto", "the stopping test's direction: the Pareto direction or the chain's own S(λ, θ)"
    )
    stop_patience: int = param(1, "a chain stops after this many consecutive passed tests", ge=1)
    average: float = param(
        0.0,
        "return each chain's exponential average of its iterates (factor β; 0: last)",
        ge=0,
        lt=1,
    )
    step_tol: float = param(0.0, "a chain stops when its step is shorter", ge=0)
    max_iter: int = param(100, "maximum steps per chain", ge=1)
    max_samples: int = param(
        0, "sampled: environment steps shared by all chains (0: no shared budget)", ge=0
    )
    unit_gradients: bool = param(False, "scale every objective's gradient to unit length")
    warm_start: Literal["none", "neighbour", "first"] = param(
        "none",
        "neighbour: only the chain of the vertex of objective `root` starts from theta0; every "
        "other starts from the end of its grid neighbour one step closer to that vertex. "
        "first: the first preference (the first row of `weights`, or of the grid) starts from "
        "theta0, every other chain from its end",
    )
    root: int = param(
        1, "warm_start=neighbour: the objective (1 to q) whose vertex is the root", ge=1
    )
    warm_iter: int = param(
        0, "warm_start=neighbour|first: maximum steps of a warm-started chain (0: max_iter)", ge=0
    )
    archive_every: int = param(
        0,
        "also return every chain's iterate after each archive_every-th step (an archive the "
        "front is filtered from, as PGMORL's; 0: the chains' ends only)",
        ge=0,
    )
    top_pairs: int = param(
        0,
        "exploration=parameter: each chain's gradient from its top_pairs antithetic pairs by "
        "the better episode's weighted return (ARS's top directions; 0: every pair)",
        ge=0,
    )


@dataclass(frozen=True)
class PFAConfig(_FromTheta0):
    """Pareto-following algorithm, paper Algorithm 2 (docs/methods.md §7).

    Single-objective ascent on J_1, then moves along each objective corrected back to the front.
    """

    alpha_opt: float = param(0.1, "step size of the single-objective phase", gt=0)
    alpha: float = param(0.1, "step size of the move along one objective, (1)", gt=0)
    unit_step: bool = param(True, "the move (1) has length alpha (unit gradient)")
    alpha_corr: float = param(0.1, "step size of the correction Γ", gt=0)
    tol_opt: float = param(0.05, "an objective is optimal when its gradient is shorter", ge=0)
    tol_corr: float = param(0.05, "the correction stops when its direction is shorter", ge=0)
    unit_gradients: bool = param(False, "unit gradients in the phase 1 and the correction")
    require_improvement: bool = param(True, "end a branch whose point does not improve")
    improve_z: float = param(
        0.0, "sampled: 'does not improve' means more than improve_z standard errors worse", ge=0
    )
    stop_patience: int = param(
        1, "the single-objective phase ends after this many consecutive passed tests", ge=1
    )
    step: Literal["fixed", "kl"] = param(
        "fixed", "step rule of the phase 1 and the correction (kl: alpha is the KL bound ε)"
    )
    widen_variance: bool = param(
        False, "after the phase 1, reset the policy's variance parameters to theta0's (IV-B)"
    )
    max_opt_iter: int = param(10_000, "maximum steps of the single-objective phase", ge=0)
    max_corr_iter: int = param(100, "maximum steps of one correction", ge=0)
    average: float = param(
        0.0,
        "return each correction's exponential average of its iterates (factor β; 0: last)",
        ge=0,
        lt=1,
    )
    max_points: int = param(20_000, "maximum points in all", ge=1)
    correction: Literal["pareto", "weighted"] = param(
        "pareto", "Γ follows the min-norm Pareto direction (paper) or a grid weight's direction"
    )
    divisions: int = param(
        10, "weighted correction: grid divisions; a child moves 1/divisions of the weight", ge=1
    )
    preferences: Literal["uniform", "box"] = param(
        "uniform", "weighted correction: the grid on the learned or the box-normalised objectives"
    )
    widen_every: bool = param(False, "widen_variance before every correction, not only phase 1's")
    first: int = param(1, "the objective of the single-objective phase (1 = the paper's)", ge=1)


@dataclass(frozen=True)
class PMGAConfig(_Exploration):
    """Policy-manifold gradient algorithm, paper V, equation (2) (docs/methods.md §9)."""

    indicator: Literal[
        "mixed",
        "utopia",
        "antiutopia",
        "antiutopia_utopia",
        "pareto",
        "hypervolume",
        "weighted_sum",
    ] = param(
        "mixed",
        "Pareto-optimality indicator I maximised over the manifold (hypervolume: of the nodes' "
        "images, a set indicator; weighted_sum: each node's box-normalised objectives weighted "
        "by its barycentric coordinates)",
    )
    p_U: tuple[float, ...] | None = param(None, "utopia point of the indicators")
    p_AU: tuple[float, ...] | None = param(None, "antiutopia point of the indicators")
    beta1: float = param(1.0, "mixed indicator: weight of the antiutopia term")
    beta2: float = param(1.0, "mixed indicator: weight of the utopia term")
    beta: float = param(1.0, "antiutopia_utopia and pareto indicators: penalty weight")
    vertex_theta: tuple[tuple[float, ...], ...] | None = param(
        None, "policies pinned at the manifold's vertices, one per objective (null: the domain's)"
    )
    rho0: tuple[float, ...] | None = param(None, "initial manifold parameters (null: zeros)")
    pin_vertices: bool = param(
        True,
        "keep the manifold pinned at vertex_theta (false: start from the pinned manifold at rho0 "
        "and learn the vertices too, an unpinned polynomial of the same degree)",
    )
    degree: int = param(
        2, "polynomial degree of the pinned manifolds (reservoir, registered and gym domains)", ge=2
    )
    alpha: float = param(1.0, "step size", gt=0)
    iterations: int = param(100, "maximum accepted updates of rho", ge=0)
    integration: Literal["quadrature", "monte_carlo"] = param(
        "quadrature", "integration of L over the generative space"
    )
    n_points: int = param(512, "integration nodes (monte_carlo: fresh points per iteration)", ge=1)
    node_weights: Literal["quadrature", "equal"] = param(
        "quadrature",
        "weights of the nodes in L (equal: every node the same, not its cubature weight; no effect "
        "on the hypervolume, which ignores them, or with monte_carlo nodes, already equal)",
    )
    quadrature: Literal["", "trapezoid", "grid", "gauss", "sobol"] = param(
        "", "quadrature rule ('' = the default for the dimension)"
    )
    step: Literal["unit", "fixed", "adam", "kl"] = param(
        "unit", "step rule of the rho update (kl: alpha is the KL bound ε; natural only)"
    )
    gradient: Literal["vanilla", "natural"] = param(
        "vanilla", "natural: F_rho⁻¹∇L, F_rho the Fisher information pulled back to rho"
    )
    fisher_reg: float = param(1e-6, "natural: Fisher regulariser, F + fisher_reg·(tr F/d)·I", ge=0)
    tuning: Literal["revert_halve", "none"] = param(
        "revert_halve", "reject a step that lowers L and halve alpha"
    )
    tol: float = param(0.0, "stop when the norm of the gradient of L is smaller", ge=0)
    min_alpha: float = param(1e-10, "stop when alpha falls below", ge=0)
    rel_tol: float = param(
        0.0, "stop when an accepted update improves L by less than rel_tol·|L|", ge=0
    )
    alpha_decay: float = param(0.0, "update k uses alpha / (1 + alpha_decay·k)", ge=0)
    average: float = param(
        0.0,
        "write the front from the exponential average of the iterates of rho (β; 0: last; not "
        "with target_loss)",
        ge=0,
        lt=1,
    )
    target_loss: float = param(
        0.0, "stop once the loss against the reference front is below (0: off)", ge=0
    )
    reuse: Literal["none", "importance"] = param(
        "none", "reuse the trajectories of all points of an iteration (importance sampling)"
    )
    reuse_iterations: int = param(
        1, "reuse: iterations whose trajectories are pooled (1: the current one)", ge=1
    )
    learn_param_sigma: bool = param(
        False, "parameter exploration: learn the hyper-policy's sigma (as log sigma; not with PMGA)"
    )


# ------------------------------------------------------------------------------ algorithms
#: Every algorithm: its typed config and a one-line description (the runners are
#: :data:`mopg.experiments.algorithms.RUNNERS`).
ALGORITHMS: dict[str, tuple[type[Config], str]] = {
    "ws": (WSConfig, "exact weighted-sum reference front (Riccati gain per weight)"),
    "sdp": (SDPConfig, "stochastic dynamic programming reference front of the reservoir"),
    "limit": (LimitConfig, "policy-class limit: the best linear release per SDP weight"),
    "ra": (RAConfig, "Radial algorithm (paper Algorithm 1)"),
    "pfa": (PFAConfig, "Pareto-following algorithm (paper Algorithm 2)"),
    "fqi": (FQIConfig, "fitted Q-iteration with Extra-Trees, one run per weight"),
    "mofqi": (MOFQIConfig, "multi-objective FQI, one regressor with the weight as input"),
    "pmga": (PMGAConfig, "Policy-manifold gradient algorithm (paper V, equation (2))"),
}
