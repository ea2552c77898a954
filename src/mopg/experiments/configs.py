"""Run configurations: typed algorithm configs, domain defaults, validated overrides.

A run's configuration is a nested mapping ``{"domain": {...}, "algorithm": {...}, "setting": ...,
"seed": ...}`` (what ``mopg run ... --show-config`` prints and ``--config FILE`` reads). The
``algorithm`` section holds the fields of a typed config (:mod:`mopg.params`): the algorithm's own
dataclass below, plus, where the domain has one, the dataclass of its sampling protocol
(:meth:`~mopg.domains.base.Domain.protocol_config`). Defaults come from the dataclasses and from
the domain (:meth:`~mopg.domains.base.Domain.algorithm_defaults`); every change is validated by
building the typed config again, so a run never sees an unchecked value.
"""

from __future__ import annotations

import dataclasses
import functools
import json
import typing
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

from mopg.domains import domain_class, make_domain
from mopg.experiments import defaults
from mopg.params import Config, coerce, combine, param, parse_text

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
class PMGAConfig(_Exploration):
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


def check_algorithm(name: str) -> str:
    """``name`` if it is an algorithm, else a one-line error listing them."""
    if name not in ALGORITHMS:
        raise ValueError(f"unknown algorithm {name!r}; valid algorithms: {', '.join(ALGORITHMS)}")
    return name


@functools.cache
def _combined(algorithm: type[Config], protocol: type[Config] | None) -> type[Config]:
    if protocol is None:
        return algorithm
    return combine(f"{algorithm.__name__.removesuffix('Config')}{protocol.__name__}", algorithm,
                   protocol)  # fmt: skip


def config_class(domain_cls: type, algorithm: str, setting: str) -> type[Config]:
    """The typed config of ``algorithm`` on domains of class ``domain_cls`` in ``setting``
    (the algorithm's config combined with the domain's sampling protocol)."""
    protocol = defaults.protocol_config(domain_cls, check_algorithm(algorithm), setting)
    return _combined(ALGORITHMS[algorithm][0], protocol)


def check_setting(domain_cls: type, name: str, algorithm: str, setting: str | None) -> str:
    """The setting of a run (``None``: the algorithm's default on the domain), validated."""
    allowed = defaults.settings(domain_cls, check_algorithm(algorithm))
    if not allowed:
        runs_on = "the domains that list it" if algorithm != "ws" else "lqgQ"
        raise ValueError(f"algorithm {algorithm!r} does not run on {name!r} ({runs_on})")
    if setting is None:
        return allowed[0]
    if setting not in SETTINGS:
        raise ValueError(f"unknown setting {setting!r}; valid settings: {', '.join(SETTINGS)}")
    if setting not in allowed:
        raise ValueError(
            f"algorithm {algorithm!r} supports --setting {' or '.join(allowed)} only on {name!r}"
        )
    return setting


def domain_option_types(domain_cls: type) -> dict[str, Any]:
    """The options of a domain class (its ``domain`` config section) and their types: its
    dataclass fields but ``name`` and the class's ``hidden_options``."""
    hidden = {"name", *getattr(domain_cls, "hidden_options", ())}  # a class attribute, optional
    if not dataclasses.is_dataclass(domain_cls):
        return {}
    hints = typing.get_type_hints(domain_cls)
    return {f.name: hints.get(f.name, Any) for f in dataclasses.fields(domain_cls)
            if f.name not in hidden}  # fmt: skip


# ------------------------------------------------------------------------------ the route
@dataclass(frozen=True)
class RunConfig:
    """One run, fully typed: the domain (built once), the algorithm and its validated config
    (``params``), the setting and the seed. :meth:`to_dict` is the nested mapping."""

    domain: Any
    algorithm: str
    setting: str
    seed: int
    params: Config

    def to_dict(self) -> dict[str, Any]:
        """The run's configuration as ``--show-config`` prints it and ``result.json`` keeps it."""
        return {
            "domain": {"name": self.domain.name, **self.domain.options()},
            "algorithm": {"name": self.algorithm, **self.params.to_dict()},
            "setting": self.setting,
            "seed": self.seed,
        }


def _sort_key(key: str, domain_keys: Mapping[str, Any], alg_keys: Mapping[str, Any]) -> tuple:
    """``(section, key)`` of an override key: ``section.key``, a bare key found in one section
    only, or ``seed``; a one-line error naming the valid keys otherwise."""
    sections = {"domain": domain_keys, "algorithm": alg_keys}
    if "." in key:
        section, sub = key.split(".", 1)
        if section in sections and sub in sections[section]:
            return section, sub
    elif key == "seed":
        return None, key
    else:
        hits = [s for s, keys in sections.items() if key in keys]
        if len(hits) == 1:
            return hits[0], key
        if len(hits) > 1:
            raise ValueError(
                f"ambiguous config key {key!r}; write {' or '.join(f'{s}.{key}' for s in hits)}"
            )
    valid = ["seed"] + [f"{s}.{k}" for s, keys in sections.items() for k in keys]
    raise ValueError(f"unknown config key {key!r}; valid keys: {', '.join(valid)}")


def _check_seed(seed: Any) -> int:
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise ValueError(f"seed must be a non-negative integer, got {seed!r}")
    return seed


def resolve(
    domain: str,
    algorithm: str,
    *,
    setting: str | None = None,
    seed: int | None = None,
    values: Mapping[str, Any] | None = None,
    sets: Sequence[str] = (),
) -> RunConfig:
    """The run ``algorithm`` on the domain named ``domain``: its defaults there, then ``values``
    (a mapping in the layout of ``--show-config``: typed values, e.g. a config file's), then
    ``seed``, then ``sets`` (``key=value`` texts, each parsed by the type of its field). The
    domain is built once, with its final options; every value is validated once."""
    cls = domain_class(domain)
    check_algorithm(algorithm)
    values = dict(values or {})
    setting = check_setting(cls, domain, algorithm, setting or values.get("setting"))
    domain_keys = domain_option_types(cls)
    alg_keys = config_class(cls, algorithm, setting).field_types()
    options: dict[str, Any] = {}
    params: dict[str, Any] = {}
    run_seed = 0 if seed is None else _check_seed(seed)
    for key, value in values.items():
        if key in ("domain", "algorithm"):
            if not isinstance(value, Mapping):
                raise ValueError(f"config section {key!r} must be a mapping")
            for sub, v in value.items():
                if sub == "name":
                    expected = domain if key == "domain" else algorithm
                    if v != expected:
                        raise ValueError(f"the config names {key} {v!r} but the command line "
                                         f"says {expected!r}")  # fmt: skip
                    continue
                section, sub = _sort_key(f"{key}.{sub}", domain_keys, alg_keys)
                tp = (domain_keys if section == "domain" else alg_keys)[sub]
                target = options if section == "domain" else params
                target[sub] = v if tp is Any else coerce(v, tp, f"{key}.{sub}")
        elif key == "seed":
            if seed is None:
                run_seed = _check_seed(value)
        elif key == "setting":
            if value not in SETTINGS:
                raise ValueError(
                    f"unknown setting {value!r}; valid settings: {', '.join(SETTINGS)}"
                )
        else:
            _sort_key(key, domain_keys, alg_keys)  # raises with the valid keys
            raise ValueError(f"config key {key!r} belongs in a section: write it as "
                             f"domain.{key} or algorithm.{key}")  # fmt: skip
    for item in sets:
        if "=" not in item:
            raise ValueError(f"malformed --set {item!r}: expected key=value")
        key, text = item.split("=", 1)
        section, sub = _sort_key(key.strip(), domain_keys, alg_keys)
        if section is None:
            run_seed = _check_seed(parse_text(text, int, sub))
        elif section == "domain":
            options[sub] = parse_text(text, domain_keys[sub], key.strip())
        else:
            params[sub] = parse_text(text, alg_keys[sub], key.strip())
    dom = make_domain(domain, **options)
    cfg = algorithm_config(dom, algorithm, setting, **params)
    return RunConfig(domain=dom, algorithm=algorithm, setting=setting, seed=run_seed, params=cfg)


def from_dict(config: Mapping[str, Any]) -> RunConfig:
    """The :class:`RunConfig` of a configuration mapping (``result.json``'s, a cache entry's):
    every value of it taken as given, the domain built once."""
    section = config.get("algorithm")
    if not isinstance(section, Mapping) or not isinstance(config.get("domain"), Mapping):
        raise ValueError("a run configuration needs 'domain' and 'algorithm' sections")
    return resolve(config["domain"]["name"], section["name"], setting=config.get("setting"),
                   seed=config.get("seed", 0), values=config)  # fmt: skip


def default_config(domain: str, algorithm: str, setting: str | None = None, seed: int = 0) -> dict:
    """The full default configuration of a run; ``setting=None`` picks the algorithm's first."""
    rc = resolve(domain, algorithm, setting=setting, seed=seed)
    rc.domain.close()
    return rc.to_dict()


def algorithm_config(
    domain: Any, algorithm: str, setting: str | None = None, **overrides: Any
) -> Any:
    """The typed config of ``algorithm`` on the built ``domain``: its defaults there, then
    ``overrides`` (Python values), validated."""
    setting = check_setting(type(domain), domain.name, algorithm, setting)
    cls = config_class(type(domain), algorithm, setting)
    values = defaults.algorithm_defaults(domain, algorithm, setting)
    if overrides.get("exploration", values.get("exploration")) == "parameter":
        values.update(defaults.parameter_defaults(domain, algorithm, setting))
    return cls.from_mapping({**values, **overrides}, where="algorithm")


def apply_sets(config: Mapping[str, Any], assignments: Sequence[str]) -> dict:
    """``config`` with ``key=value`` overrides (``--set``) applied, validated."""
    rc = resolve(config["domain"]["name"], config["algorithm"]["name"],
                 setting=config["setting"], values=config, sets=assignments)  # fmt: skip
    rc.domain.close()
    return rc.to_dict()


def apply_file(config: Mapping[str, Any], data: Mapping[str, Any]) -> dict:
    """Merge the mapping of a config file into ``config``, validating every key and type."""
    merged = _merge(config, data)
    return validate(merged)


def _merge(config: Mapping[str, Any], data: Mapping[str, Any]) -> dict[str, Any]:
    out = {k: (dict(v) if isinstance(v, Mapping) else v) for k, v in config.items()}
    for key, value in data.items():
        if key in ("domain", "algorithm") and isinstance(value, Mapping):
            out[key] = {**out[key], **value}
        elif key != "setting":
            out[key] = value
    return out


def validate(config: Mapping[str, Any]) -> dict[str, Any]:
    """``config`` with every value checked (and normalised) by its typed config."""
    rc = from_dict(config)
    rc.domain.close()
    return rc.to_dict()


def build_domain(config: Mapping[str, Any]) -> Any:
    """The domain a configuration names, built with its options."""
    options = {k: v for k, v in config["domain"].items() if k != "name"}
    return make_domain(config["domain"]["name"], **options)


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
