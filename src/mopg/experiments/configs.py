"""Run configurations: typed algorithm configs, domain defaults, validated overrides.

A run's configuration is a nested mapping ``{"domain": {...}, "algorithm": {...}, "setting": ...,
"seed": ...}`` (what ``mopg run ... --show-config`` prints and ``--config FILE`` reads). The
``algorithm`` section holds the fields of a typed config (:mod:`mopg.config`): the algorithm's own
dataclass below, plus, where the domain has one, the dataclass of its sampling protocol
(:meth:`~mopg.domains.base.Domain.protocol_config`). Defaults come from the dataclasses and from
the domain (:meth:`~mopg.domains.base.Domain.algorithm_defaults`); every change is validated by
building the typed config again, so a run never sees an unchecked value.
"""

from __future__ import annotations

import copy
import functools
import importlib
import json
import typing
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

from mopg.config import Config, coerce, combine, param, parse_text
from mopg.domains import make_domain
from mopg.results import Result

SETTINGS = ("exact", "sampled")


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
    """Stochastic dynamic programming front of the reservoir (docs/methods.md §10, docs/sdp.md)."""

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
    eval_episodes: int = param(10_000, "evaluation episodes per policy", ge=1)
    eval_horizon: int = param(100, "steps per evaluation episode", ge=1)


@dataclass(frozen=True)
class FQIConfig(Config):
    """Fitted Q-iteration with Extra-Trees, one run per weight (docs/methods.md §11, docs/fqi.md)."""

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
class _FromTheta0(Config):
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
class PMGAConfig(Config):
    """Policy-manifold gradient algorithm, paper V, equation (2) (docs/methods.md §9)."""

    indicator: Literal[
        "mixed", "utopia", "antiutopia", "antiutopia_utopia", "pareto", "hypervolume"
    ] = param(
        "mixed",
        "Pareto-optimality indicator I maximised over the manifold (hypervolume: of the nodes' "
        "images, a set indicator)",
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
    degree: int = param(
        2, "polynomial degree of the pinned manifolds (reservoir, registered and gym domains)", ge=2
    )
    alpha: float = param(1.0, "step size", gt=0)
    iterations: int = param(100, "maximum accepted updates of rho", ge=0)
    integration: Literal["quadrature", "monte_carlo"] = param(
        "quadrature", "integration of L over the generative space"
    )
    n_points: int = param(512, "integration nodes (monte_carlo: fresh points per iteration)", ge=1)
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
    target_loss: float = param(
        0.0, "stop once the loss against the reference front is below (0: off)", ge=0
    )
    reuse: Literal["none", "importance"] = param(
        "none", "reuse the trajectories of all points of an iteration (importance sampling)"
    )
    reuse_iterations: int = param(
        1, "reuse: iterations whose trajectories are pooled (1: the current one)", ge=1
    )


# ------------------------------------------------------------------------------ algorithms
@dataclass(frozen=True)
class AlgorithmSpec:
    """What the runner needs to know about one algorithm.

    ``config`` is its typed config class; ``run(domain, cfg, setting=, seed=)`` returns a
    :class:`Result`; ``evaluates`` says whether the learned policies are then measured with
    :meth:`~mopg.domains.base.Domain.evaluate` (RA, PFA, PMGA) rather than by the algorithm.
    Where an algorithm runs, and in which settings, is the domain's to say.
    """

    name: str
    description: str
    config: type[Config]
    run: Callable[..., Result]
    evaluates: bool = False


def _lazy(module: str, name: str) -> Callable[..., Any]:
    """The function ``name`` of ``module``, imported on first call (keeps the CLI start fast)."""

    def call(*args: Any, **kwargs: Any) -> Any:
        return getattr(importlib.import_module(module), name)(*args, **kwargs)

    return call


_PRESETS = "mopg.experiments.presets"

ALGORITHMS: dict[str, AlgorithmSpec] = {
    spec.name: spec
    for spec in (
        AlgorithmSpec("ws", "exact weighted-sum reference front (Riccati gain per weight)",
                      WSConfig, _lazy(_PRESETS, "run_ws")),
        AlgorithmSpec("sdp", "stochastic dynamic programming reference front of the reservoir",
                      SDPConfig, _lazy(_PRESETS, "run_sdp")),
        AlgorithmSpec("limit", "policy-class limit: the best linear release per SDP weight",
                      LimitConfig, _lazy(_PRESETS, "run_limit")),
        AlgorithmSpec("ra", "Radial algorithm (paper Algorithm 1)", RAConfig,
                      _lazy(_PRESETS, "run_ra"), evaluates=True),
        AlgorithmSpec("pfa", "Pareto-following algorithm (paper Algorithm 2)", PFAConfig,
                      _lazy(_PRESETS, "run_pfa"), evaluates=True),
        AlgorithmSpec("fqi", "fitted Q-iteration with Extra-Trees, one run per weight",
                      FQIConfig, _lazy(_PRESETS, "run_fqi")),
        AlgorithmSpec("mofqi", "multi-objective FQI, one regressor with the weight as input",
                      MOFQIConfig, _lazy(_PRESETS, "run_mofqi")),
        AlgorithmSpec("pmga", "Policy-manifold gradient algorithm (paper V, equation (2))",
                      PMGAConfig, _lazy(_PRESETS, "run_pmga"), evaluates=True),
    )
}  # fmt: skip


def algorithm_spec(name: str) -> AlgorithmSpec:
    if name not in ALGORITHMS:
        raise ValueError(f"unknown algorithm {name!r}; valid algorithms: {', '.join(ALGORITHMS)}")
    return ALGORITHMS[name]


@functools.cache
def _combined(algorithm: type[Config], protocol: type[Config] | None) -> type[Config]:
    if protocol is None:
        return algorithm
    return combine(f"{algorithm.__name__.removesuffix('Config')}{protocol.__name__}", algorithm,
                   protocol)  # fmt: skip


def config_class(domain: Any, algorithm: str, setting: str) -> type[Config]:
    """The typed config of ``algorithm`` on ``domain`` in ``setting`` (algorithm + protocol)."""
    return _combined(algorithm_spec(algorithm).config, domain.protocol_config(algorithm, setting))


def check_setting(domain: Any, algorithm: str, setting: str | None) -> str:
    """The setting of a run (``None``: the algorithm's default on the domain), validated."""
    allowed = domain.settings(algorithm_spec(algorithm).name)
    if not allowed:
        runs_on = "the domains that list it" if algorithm != "ws" else "lqgQ"
        raise ValueError(f"algorithm {algorithm!r} does not run on {domain.name!r} ({runs_on})")
    if setting is None:
        return allowed[0]
    if setting not in SETTINGS:
        raise ValueError(f"unknown setting {setting!r}; valid settings: {', '.join(SETTINGS)}")
    if setting not in allowed:
        raise ValueError(
            f"algorithm {algorithm!r} supports --setting {' or '.join(allowed)} only on "
            f"{domain.name!r}"
        )
    return setting


def typed(config: Mapping[str, Any], domain: Any | None = None) -> tuple[Any, Config]:
    """``(domain, algorithm config)`` of a configuration mapping, both validated."""
    if domain is None:
        domain = build_domain(config)
    name = config["algorithm"]["name"]
    setting = check_setting(domain, name, config["setting"])
    params = {k: v for k, v in config["algorithm"].items() if k != "name"}
    return domain, config_class(domain, name, setting).from_mapping(params, where="algorithm")


def build_domain(config: Mapping[str, Any]) -> Any:
    """The domain a configuration names, built with its options."""
    options = {k: v for k, v in config["domain"].items() if k != "name"}
    return make_domain(config["domain"]["name"], **options)


def default_config(domain: str, algorithm: str, setting: str | None = None, seed: int = 0) -> dict:
    """The full default configuration of a run; ``setting=None`` picks the algorithm's first."""
    dom = make_domain(domain)
    setting = check_setting(dom, algorithm, setting)
    params = algorithm_config(dom, algorithm, setting)
    return {
        "domain": {"name": domain, **dom.options()},
        "algorithm": {"name": algorithm_spec(algorithm).name, **params.to_dict()},
        "setting": setting,
        "seed": int(seed),
    }


def algorithm_config(
    domain: Any, algorithm: str, setting: str | None = None, **overrides: Any
) -> Any:
    """The typed config of ``algorithm`` on ``domain``: its defaults there, then ``overrides``."""
    setting = check_setting(domain, algorithm, setting)
    cls = config_class(domain, algorithm, setting)
    values = {**domain.algorithm_defaults(algorithm, setting), **overrides}
    return cls.from_mapping(values, where="algorithm")


def validate(config: dict[str, Any]) -> dict[str, Any]:
    """``config`` with every value checked (and normalised) by its typed config."""
    _check_seed(config["seed"])
    _, params = typed(config)
    return {**config, "algorithm": {"name": config["algorithm"]["name"], **params.to_dict()}}


def _field_types(config: Mapping[str, Any]) -> Callable[[str, str], Any]:
    """``types(section, key)``: the annotation of a config field. The domain is built once, on
    first use, from ``config`` as given (its class and the run's algorithm and setting fix the
    fields; changed option values do not)."""
    cache: dict[str, Any] = {}

    def types(section: str, key: str) -> Any:
        if "domain" not in cache:
            cache["domain"] = build_domain(config)
        domain = cache["domain"]
        if section == "algorithm":
            cls = config_class(domain, config["algorithm"]["name"], config["setting"])
            return cls.field_types()[key]
        return typing.get_type_hints(type(domain)).get(key, Any)

    return types


def _resolve_key(config: Mapping[str, Any], key: str) -> tuple[str | None, str]:
    """Map ``section.key`` or a bare key to (section, key); ``None`` section for top-level keys."""
    sections = ("domain", "algorithm")
    if "." in key:
        section, sub = key.split(".", 1)
        if section in sections and sub in config[section] and sub != "name":
            return section, sub
    elif key in ("seed",):
        return None, key
    else:
        hits = [s for s in sections if key in config[s] and key != "name"]
        if len(hits) == 1:
            return hits[0], key
        if len(hits) > 1:
            raise ValueError(
                f"ambiguous config key {key!r}; write {' or '.join(f'{s}.{key}' for s in hits)}"
            )
    valid = ["seed"] + [f"{s}.{k}" for s in sections for k in config[s] if k != "name"]
    raise ValueError(f"unknown config key {key!r}; valid keys: {', '.join(valid)}")


def apply_sets(config: dict, assignments: list[str]) -> dict:
    """Apply ``key=value`` overrides (``--set``) to a copy of ``config``; the result is validated.

    Each value is parsed by the type of its field (:func:`mopg.config.parse_text`).
    """
    out = copy.deepcopy(config)
    field_type = _field_types(config)
    for item in assignments:
        if "=" not in item:
            raise ValueError(f"malformed --set {item!r}: expected key=value")
        key, text = item.split("=", 1)
        key = key.strip()
        section, sub = _resolve_key(out, key)
        if section is None:
            out[sub] = parse_text(text, int, key)
            continue
        out[section][sub] = parse_text(text, field_type(section, sub), key)
    return validate(out) if assignments else out


def _check_seed(seed: Any) -> None:
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise ValueError(f"seed must be a non-negative integer, got {seed!r}")


def load_config_file(path: str | Path) -> dict[str, Any]:
    """Read a JSON or TOML config file (same nested layout as ``--show-config``)."""
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except OSError as exc:
        raise ValueError(f"cannot read config file {str(p)!r}: {exc.strerror}") from None
    try:
        if p.suffix.lower() == ".toml":
            try:
                import tomllib
            except ModuleNotFoundError:  # Python 3.10
                import tomli as tomllib
            data = tomllib.loads(text)
        else:
            data = json.loads(text)
    except Exception as exc:
        kind = "TOML" if p.suffix.lower() == ".toml" else "JSON"
        raise ValueError(f"config file {str(p)!r} is not valid {kind}: {exc}") from None
    if not isinstance(data, dict):
        raise ValueError(f"config file {str(p)!r} must hold a mapping at the top level")
    return data


def apply_file(config: dict, data: Mapping[str, Any]) -> dict:
    """Merge the mapping of a config file into ``config``, validating every key and type.

    ``setting`` in the file is read by the caller before the defaults are built; names must agree.
    """
    out = copy.deepcopy(config)
    field_type = _field_types(config)
    for key, value in data.items():
        if key in ("domain", "algorithm"):
            if not isinstance(value, dict):
                raise ValueError(f"config file section {key!r} must be a mapping")
            for sub, v in value.items():
                if sub == "name":
                    if v != out[key]["name"]:
                        raise ValueError(
                            f"config file names {key} {v!r} but the command line says "
                            f"{out[key]['name']!r}"
                        )
                    continue
                section, sub = _resolve_key(out, f"{key}.{sub}")
                tp = field_type(section, sub)
                out[section][sub] = v if tp is Any else coerce(v, tp, f"{key}.{sub}")
        elif key == "seed":
            _check_seed(value)
            out["seed"] = value
        elif key == "setting":
            if value not in SETTINGS:
                raise ValueError(
                    f"unknown setting {value!r}; valid settings: {', '.join(SETTINGS)}"
                )
        else:
            _resolve_key(out, key)  # raises with the valid keys
    return validate(out)
