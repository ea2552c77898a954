"""How each algorithm is called from a run's typed config: :data:`RUNNERS`, one function each.

Each ``run_*`` takes ``(domain, cfg, *, setting, seed)`` and calls the algorithm with the typed
fields of ``cfg``; the oracle, the evaluation and PMGA's manifold of the domain come from
:mod:`mopg.experiments.bindings` and :mod:`mopg.experiments.manifolds`, and every oracle a run
learns with is guarded (:func:`mopg.experiments.guards.guarded`). Every value is visible with
``mopg run ... --show-config`` and can be changed with ``--set``. The algorithm modules are
imported when their runner is called, so that a run imports only its own algorithm's
dependencies (the fitted-Q baselines import scikit-learn and numba, the SDP scipy.sparse).
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from dataclasses import replace
from typing import Any

import numpy as np

from mopg import indicators as ind
from mopg import metrics
from mopg.algorithms.pareto_following import Geometry, pareto_following
from mopg.algorithms.pmga import ImportanceOracle, front_nodes, pmga
from mopg.algorithms.radial import radial
from mopg.algorithms.weighted_sum import weighted_sum
from mopg.experiments import bindings
from mopg.experiments.guards import guarded
from mopg.experiments.manifolds import manifold as pmga_manifold
from mopg.experiments.references import reference_front
from mopg.pgpe import HyperPolicy, RawCoordinates
from mopg.results import Result
from mopg.simplex import simplex_grid, warm_start_tree
from mopg.steps import step_rule


def _hyper(oracle: Any) -> HyperPolicy | None:
    """The hyper-policy of a parameter-exploring oracle (:class:`~mopg.pgpe.PGPEOracle`, maybe
    guarded), ``None`` for the action-space oracles."""
    hyper = getattr(oracle, "hyper", None)  # an oracle's own attribute, not a domain hook
    return hyper if isinstance(hyper, HyperPolicy) else None


def _theta0(cfg: Any, oracle: Any) -> np.ndarray:
    """The start of the oracle's parameters: ``cfg.theta0`` (``None``: zeros); with parameter
    exploration the hyper-policy ``ξ0 = (μ0, log param_sigma)``, ``μ0`` the controller part of
    ``theta0`` (its mean parameters when ``theta0`` also holds a variance)."""
    hyper = _hyper(oracle)
    if hyper is not None:
        d = hyper.d
        mu0 = np.zeros(d) if cfg.theta0 is None else np.asarray(cfg.theta0, dtype=float)[:d]
        if mu0.shape != (d,):
            raise ValueError(f"theta0 must have at least {d} values, got {mu0.size}")
        return hyper.xi0(mu0)
    dim = oracle.dim
    if cfg.theta0 is None:
        return np.zeros(dim)
    theta0 = np.asarray(cfg.theta0, dtype=float)
    if theta0.shape != (dim,):
        raise ValueError(f"theta0 must have {dim} values, got {theta0.size}")
    return theta0


def _controllers(res: Result, oracle: Any) -> Result:
    """With parameter exploration, the run's policies are the hyper-policies' means (the
    deterministic controllers that are evaluated); their ``σ`` is kept in ``extra``."""
    hyper = _hyper(oracle)
    if hyper is None:
        return res
    mu, sigma = hyper.split(res.theta)
    extra = {**res.extra, "exploration": "parameter", "hyper_sigma": sigma.tolist()}
    return replace(res, theta=hyper.theta(mu), extra=extra)


def run_ws(domain: Any, cfg: Any, *, setting: str, seed: int) -> Result:
    """Exact weighted-sum front (docs/methods.md §10)."""
    del setting, seed
    return weighted_sum(domain, divisions=cfg.divisions)


def run_sdp(domain: Any, cfg: Any, *, setting: str, seed: int) -> Result:
    """SDP front of the reservoir (docs/methods.md §10)."""
    from mopg.algorithms.sdp import sdp_front  # deferred: scipy.sparse

    del setting
    return sdp_front(domain, **cfg.to_dict(), seed=seed)


def run_limit(domain: Any, cfg: Any, *, setting: str, seed: int) -> Result:
    """Policy-class limit of the reservoir (docs/methods.md §10)."""
    from mopg.algorithms.policy_limit import policy_class_front  # deferred: the SDP reference

    del setting
    return policy_class_front(domain, **cfg.to_dict(), seed=seed)


def _fitted_q_options(domain: Any, cfg: Any, seed: int) -> dict[str, Any]:
    """The keyword arguments of :func:`~mopg.algorithms.fqi.fqi` / ``mofqi`` from the typed
    config (docs/methods.md §11)."""
    from mopg.algorithms import fqi  # deferred: scikit-learn and numba

    return dict(
        weights=fqi.weight_grid(domain.q, cfg.weight_divisions), n_samples=cfg.n_samples,
        n_iterations=cfg.n_iterations,
        release_grid=fqi.make_release_grid(cfg.release_step, cfg.release_max),
        n_estimators=cfg.n_estimators, min_samples_leaf=cfg.min_samples_leaf,
        max_features=cfg.max_features, gamma=cfg.gamma, horizon=cfg.horizon,
        normalisation=cfg.normalisation,
        storage_grid=fqi.make_storage_grid(cfg.storage_step, cfg.storage_max),
        eval_episodes=cfg.eval_episodes, n_jobs=cfg.n_jobs, regressor=cfg.regressor,
        regrow_period=cfg.regrow_period, rng=np.random.default_rng(seed),
    )  # fmt: skip


def run_fqi(domain: Any, cfg: Any, *, setting: str, seed: int) -> Result:
    """FQI, one Extra-Trees fitted-Q run per weight (docs/methods.md §11)."""
    from mopg.algorithms import fqi  # deferred: scikit-learn and numba

    del setting
    return fqi.fqi(domain, **_fitted_q_options(domain, cfg, seed))


def run_mofqi(domain: Any, cfg: Any, *, setting: str, seed: int) -> Result:
    """MOFQI, one regressor with the weight as input (docs/methods.md §11)."""
    from mopg.algorithms import fqi  # deferred: scikit-learn and numba

    del setting
    return fqi.mofqi(domain, n_tuples=cfg.n_tuples, tuple_weights=cfg.tuple_weights,
                     **_fitted_q_options(domain, cfg, seed))  # fmt: skip


def learning_oracle(domain: Any, cfg: Any, setting: str) -> tuple[Any, str]:
    """The domain's oracle, asked for the Fisher information (natural gradients) and the
    per-episode gradient terms (statistical stopping, RA's ``top_pairs``) when ``cfg`` needs
    them."""
    oracle, structure = bindings.oracle(domain, cfg, setting)
    oracle = guarded(oracle, domain, structure)
    changes: dict[str, bool] = {}
    if cfg.gradient == "natural":
        changes["fisher"] = True
    if (cfg.stop_z > 0 or getattr(cfg, "top_pairs", 0)) and setting == "sampled":
        changes["contributions"] = True  # the stopping test's terms, or RA's pair ranking
    hint = "use gradient=vanilla and stop_z=0 there"
    return oracle_with(oracle, domain, setting, changes, hint), structure


def oracle_with(oracle: Any, domain: Any, setting: str, changes: dict[str, bool], hint: str) -> Any:
    """``oracle.replace(**changes)`` (e.g. ``fisher=True``), or a one-line error naming what the
    oracle cannot give and ``hint``; ``oracle`` itself when nothing is asked."""
    if not changes:
        return oracle
    what = ", ".join(changes)
    try:
        return oracle.replace(**changes)
    except (TypeError, AttributeError):  # no such option, or an oracle that takes none
        raise ValueError(
            f"the {setting} oracle of {domain.name} cannot give {what}; {hint}"
        ) from None


def preferences(
    domain: Any, oracle: Any, divisions: int, kind: str, weights: Any = None
) -> np.ndarray:
    """RA's preference vectors (docs/methods.md §6): ``simplex_grid(q, divisions)``, or the
    explicit rows ``weights`` (see :func:`weight_rows`), on the objectives the oracle learns
    (``"uniform"``) or on the box-normalised objectives (``"box"``, see
    :func:`learning_weights`)."""
    q = domain.n_obj
    lam = simplex_grid(q, divisions) if weights is None else weight_rows(weights, q)
    return learning_weights(domain, oracle, kind)(lam)


def weight_rows(weights: Any, q: int) -> np.ndarray:
    """The explicit preference rows ``weights[n][q]`` checked and normalised to sum 1: each row
    has ``q`` finite non-negative entries, not all zero."""
    try:
        lam = np.array(weights, dtype=float)
    except (TypeError, ValueError):  # ragged rows
        lam = np.empty(0)
    if lam.ndim != 2 or lam.shape[0] == 0 or lam.shape[1] != q:
        raise ValueError(f"weights must be a list of rows of {q} weights (one row per chain), "
                         f"e.g. {[[1.0] + [0.0] * (q - 1)]}; got {weights!r}")  # fmt: skip
    if not np.isfinite(lam).all() or (lam < 0).any() or (lam.sum(axis=1) <= 0).any():
        raise ValueError(f"weights: every row must hold finite non-negative weights, not all "
                         f"zero; got {weights!r}")  # fmt: skip
    return lam / lam.sum(axis=1, keepdims=True)


def learning_weights(domain: Any, oracle: Any, kind: str) -> Any:
    """The map from weights ``λ[n, q]`` to the weights of the objectives the oracle learns:
    the identity (``"uniform"``), or for weights on the box-normalised objectives
    ``J_j / (U_j − AU_j)`` (``"box"``, the normalisation of the SDP reference fronts) the weights
    of the learning objectives ``J_j / s_j`` (``s`` the learning reward scale):
    ``λ'_j ∝ λ_j s_j / c_j``, so that ``λ'`` is stationary where ``Σ_j λ_j ∇J_j / c_j = 0``."""
    if kind == "uniform":
        return lambda lam: np.asarray(lam, dtype=float)
    box = np.asarray(domain.utopia, dtype=float) - np.asarray(domain.antiutopia, dtype=float)
    learn_scale = getattr(getattr(oracle, "domain", None), "scale", np.ones(domain.n_obj))
    factor = np.asarray(learn_scale, dtype=float) / box

    def to_learning(lam: np.ndarray) -> np.ndarray:
        out = np.asarray(lam, dtype=float) * factor
        return out / out.sum(axis=1, keepdims=True)

    return to_learning


def run_ra(domain: Any, cfg: Any, *, setting: str, seed: int) -> Result:
    """RA along the preferences ``simplex_grid(q, directions)`` or the rows ``weights``
    (docs/methods.md §6)."""
    oracle, structure = learning_oracle(domain, cfg, setting)
    if cfg.top_pairs:
        if not bindings.exploring_parameters(cfg):
            raise ValueError("top_pairs ranks antithetic pairs of parameter-space exploration; "
                             "set exploration=parameter (or top_pairs=0)")  # fmt: skip
        if cfg.learn_param_sigma:
            raise ValueError("top_pairs ranks the pairs by their returns, which depend on the "
                             "perturbations' size and bias the σ gradient; set "
                             "learn_param_sigma=false (or top_pairs=0)")  # fmt: skip
        if cfg.top_pairs > cfg.episodes // 2:
            raise ValueError(f"top_pairs must be at most the {cfg.episodes // 2} antithetic pairs "
                             f"of episodes={cfg.episodes}, got {cfg.top_pairs}")  # fmt: skip
    if cfg.weights is not None and cfg.warm_start == "neighbour":
        raise ValueError("warm_start=neighbour walks the grid of `directions`; it cannot be used "
                         "with explicit weights (set weights=null or warm_start=none)")  # fmt: skip
    lam = preferences(domain, oracle, cfg.directions, cfg.preferences, cfg.weights)
    parents = None
    if cfg.warm_start == "neighbour":  # a root beyond the objectives is refused by the tree
        parents = warm_start_tree(domain.n_obj, cfg.directions, cfg.root - 1)
    elif cfg.warm_start == "first":  # a star: every chain from the first one's end
        parents = np.r_[-1, np.zeros(len(lam) - 1, dtype=int)]
    res = radial(
        oracle, _theta0(cfg, oracle), lam, alpha=cfg.alpha, tol=cfg.tol,
        step_tol=cfg.step_tol, max_iter=cfg.max_iter, unit_gradients=cfg.unit_gradients,
        natural=cfg.gradient == "natural", fisher_reg=cfg.fisher_reg, step=step_rule(cfg.step),
        stop_z=cfg.stop_z, stop_on=cfg.stop_on,
        stop_patience=cfg.stop_patience, average=cfg.average,
        max_samples=cfg.max_samples, parents=parents, warm_iter=cfg.warm_iter,
        top_pairs=cfg.top_pairs, archive_every=cfg.archive_every,
        archive_coordinates=bindings.archive_coordinates(domain), rng=np.random.default_rng(seed),
        project=_variance_floor(oracle, cfg.sigma_min) if cfg.sigma_min > 0 else None,
    )  # fmt: skip
    res.extra["structure"] = structure
    return _controllers(res, oracle)


def run_pfa(domain: Any, cfg: Any, *, setting: str, seed: int) -> Result:
    """PFA from ``theta0`` (docs/methods.md §7)."""
    if cfg.widen_every and not cfg.widen_variance:
        raise ValueError("widen_every has no effect without widen_variance=true")
    if cfg.first > domain.n_obj:
        raise ValueError(f"first must be an objective of {domain.name}, 1 to {domain.n_obj}; "
                         f"got {cfg.first}")  # fmt: skip
    oracle, structure = learning_oracle(domain, cfg, setting)
    theta0 = _theta0(cfg, oracle)
    geometry = Geometry(
        natural=cfg.gradient == "natural", fisher_reg=cfg.fisher_reg, rule=step_rule(cfg.step),
        stop_z=cfg.stop_z, improve_z=cfg.improve_z, stop_patience=cfg.stop_patience,
        project=_variance_floor(oracle, cfg.sigma_min) if cfg.sigma_min > 0 else None,
        average=cfg.average,
    )  # fmt: skip
    res = pareto_following(
        oracle, theta0, alpha_opt=cfg.alpha_opt, alpha=cfg.alpha,
        alpha_corr=cfg.alpha_corr, tol_opt=cfg.tol_opt, tol_corr=cfg.tol_corr,
        max_opt_iter=cfg.max_opt_iter, max_corr_iter=cfg.max_corr_iter,
        max_points=cfg.max_points, unit_gradients=cfg.unit_gradients, unit_step=cfg.unit_step,
        require_improvement=cfg.require_improvement, geometry=geometry,
        widen=_widen(oracle, theta0) if cfg.widen_variance else None,
        divisions=cfg.divisions if cfg.correction == "weighted" else 0,
        weights=learning_weights(domain, oracle, cfg.preferences), first=cfg.first - 1,
        widen_every=cfg.widen_every, archive_coordinates=bindings.archive_coordinates(domain),
        rng=np.random.default_rng(seed),
    )  # fmt: skip
    res.extra["structure"] = structure
    return _controllers(res, oracle)


def _variance_floor(oracle: Any, sigma_min: float) -> Any:
    """Keep a logistic variance ``v = τ/(1 + e^{−w})`` at ``v ≥ sigma_min²``: ``w ≥
    log(v_min / (τ − v_min))``; with parameter exploration the hyper-policy's ``σ = exp(ω)`` at
    ``ω ≥ log sigma_min``. A single-objective optimum is deterministic, so without a floor
    ``w`` drifts to −∞ under KL-bounded steps (whose length in ``w`` does not shrink) until the
    scores ``∝ 1/v`` overflow."""
    hyper = _hyper(oracle)
    if hyper is not None:
        if not hyper.learn_sigma:
            raise ValueError("sigma_min needs a learned sigma (learn_param_sigma=true)")
        var, low = slice(hyper.d, hyper.dim), float(np.log(sigma_min))
    else:
        policy = getattr(oracle, "policy", None)
        if policy is None or policy.variance != "logistic":
            raise ValueError(
                "sigma_min needs a policy with a logistic variance (e.g. the reservoir's)"
            )
        v_min = sigma_min**2
        if not v_min < policy.tau:
            raise ValueError(f"sigma_min must be below the maximum sigma sqrt(tau) = "
                             f"{np.sqrt(policy.tau):g}, got {sigma_min:g}")  # fmt: skip
        var, low = slice(policy.d_mean, policy.d), float(np.log(v_min / (policy.tau - v_min)))

    def floor(theta: np.ndarray) -> np.ndarray:
        out = np.array(theta, dtype=float, copy=True)
        out[:, var] = np.maximum(out[:, var], low)
        return out

    return floor


def _widen(oracle: Any, theta0: np.ndarray) -> Any:
    """PFA's variance widening (paper IV-B): the variance parameters of the policy reset to
    their values in ``theta0`` after the single-objective phase."""
    hyper = _hyper(oracle)
    if hyper is not None:  # the hyper-policy's log sigma
        if not hyper.learn_sigma:
            raise ValueError("widen_variance needs a learned sigma (learn_param_sigma=true)")
        var = slice(hyper.d, hyper.dim)
    else:
        policy = getattr(oracle, "policy", None)
        if policy is None or policy.d_var == 0:
            raise ValueError("widen_variance needs a policy with variance parameters (e.g. the "
                             "reservoir's logistic variance)")  # fmt: skip
        var = slice(policy.d_mean, policy.d)

    def widen(theta: np.ndarray) -> np.ndarray:
        out = theta.copy()
        out[:, var] = theta0[var]
        return out

    return widen


def make_indicator(cfg: Any, q: int) -> Any:
    """The indicator ``cfg.indicator`` with the points and weights of ``cfg`` (docs/methods.md §9)."""

    def point(key: str) -> list[float]:
        value = getattr(cfg, key)
        if value is None:
            raise ValueError(
                f"the {cfg.indicator} indicator needs {key} (this domain defines no default); "
                f"set it with --set {key}=v1,v2,..."
            )
        return list(value)

    if cfg.indicator == "mixed":
        return ind.Mixed(point("p_U"), point("p_AU"), beta1=cfg.beta1, beta2=cfg.beta2)
    if cfg.indicator == "utopia":
        return ind.Utopia(point("p_U"))
    if cfg.indicator == "antiutopia":
        return ind.Antiutopia(point("p_AU"))
    if cfg.indicator == "antiutopia_utopia":
        return ind.AntiutopiaUtopia(point("p_U"), point("p_AU"), beta=cfg.beta)
    if cfg.indicator == "hypervolume":
        return ind.Hypervolume(point("p_U"), point("p_AU"))
    if cfg.indicator == "weighted_sum":
        return ind.WeightedSum(point("p_U"), point("p_AU"))
    return ind.ParetoNorm(
        point("p_AU"), beta=cfg.beta, min_norm_weights=None if q == 2 else ind.min_norm_solver
    )


def loss_monitor(domain: Any, manifold: Any, cfg: Any, structure: str, *, seed: int) -> Any:
    """``ρ ↦`` the loss (docs/methods.md §12) of the front PMGA would write at ``ρ`` (the
    manifold at :func:`~mopg.algorithms.pmga.front_nodes`, measured by
    :func:`~mopg.experiments.bindings.evaluate`, its non-dominated points) against the domain's
    reference front; ``None`` without a reference."""
    ref = reference_front(domain)
    if ref is None:
        return None
    weights, Jref = ref
    t = front_nodes(manifold.b)

    def monitor(rho: np.ndarray) -> float:
        theta = manifold.phi(rho, t)
        J = np.asarray(bindings.evaluate(domain, theta, cfg, seed=seed, structure=structure))
        return float(metrics.loss(metrics.nondominated(J), Jref, weights))

    return monitor


def run_pmga(domain: Any, cfg: Any, *, setting: str, seed: int) -> Result:
    """PMGA on the domain's manifold (docs/methods.md §9); ``target_loss > 0`` stops it once the
    loss of its front against the domain's reference front is below (paper §VI-C)."""
    if bindings.exploring_parameters(cfg):
        if cfg.learn_param_sigma:
            raise ValueError("PMGA's manifold gives the hyper-policy's mean: use "
                             "learn_param_sigma=false with exploration=parameter")  # fmt: skip
    points = getattr(cfg, "front_points", 0)  # gym runs: each front point costs episodes
    front_t = front_nodes(domain.n_obj - 1, points) if points else None
    searches = hasattr(cfg, "vertex_seed")  # gym: a vertex search, from the run's seed
    if searches and cfg.vertex_seed is None:
        cfg = replace(cfg, vertex_seed=seed)
    vertices = None  # a gym vertex search by the run's parameter-space estimates
    if bindings.exploring_parameters(cfg):
        vertices = functools.partial(bindings.gym_pgpe_oracle, domain, cfg)
    manifold, structure = pmga_manifold(domain, cfg, vertices)
    oracle, _ = bindings.oracle(domain, cfg, setting, structure)
    if bindings.exploring_parameters(cfg) and cfg.param_basis == "whitened":
        oracle = RawCoordinates(oracle)  # the manifold stays over θ, the noise whitened
    oracle = guarded(oracle, domain, structure)
    natural = cfg.gradient == "natural"
    if cfg.step == "kl" and not natural:
        raise ValueError("step=kl measures the step in the Fisher metric: use gradient=natural")
    oracle = oracle_with(oracle, domain, setting, {"fisher": True} if natural else {},
                         "use gradient=vanilla")  # fmt: skip
    if cfg.reuse == "importance":
        if setting != "sampled":
            raise ValueError("reuse=importance applies to the sampled setting only")
        if bindings.exploring_parameters(cfg):  # over the hyper-policies (docs/methods.md §17)
            oracle = oracle.replace(reuse_iterations=cfg.reuse_iterations)
        else:
            oracle = ImportanceOracle(oracle, memory=cfg.reuse_iterations)
    indicator = make_indicator(cfg, domain.n_obj)
    rho0 = np.zeros(manifold.n_params) if cfg.rho0 is None else np.asarray(cfg.rho0, float)
    if rho0.shape != (manifold.n_params,):
        raise ValueError(f"rho0 must have {manifold.n_params} values, got {rho0.size}")
    if not cfg.pin_vertices:
        if not getattr(manifold, "pinned", False):
            raise ValueError("pin_vertices=false frees the vertices of a pinned manifold: this "
                             "one has none (set vertex_theta, or leave pin_vertices=true)")  # fmt: skip
        manifold, rho0 = manifold.unpinned(rho0)  # the same polynomials, vertices free
    monitor = None
    if cfg.target_loss > 0:
        monitor = loss_monitor(domain, manifold, cfg, structure, seed=seed)
        if monitor is None:
            raise ValueError(f"target_loss needs a reference front, and {domain.name} has none")
    res = pmga(
        oracle, manifold, rho0, indicator, alpha=cfg.alpha, iterations=cfg.iterations,
        integration=cfg.integration, n_points=cfg.n_points, quadrature=cfg.quadrature or None,
        step=step_rule(cfg.step), tuning=cfg.tuning, tol=cfg.tol, min_alpha=cfg.min_alpha,
        rel_tol=cfg.rel_tol, alpha_decay=cfg.alpha_decay, monitor=monitor, target_loss=cfg.target_loss,
        natural=natural, fisher_reg=cfg.fisher_reg, average=cfg.average,
        node_weights=cfg.node_weights, rng=np.random.default_rng(seed), front_t=front_t,
    )  # fmt: skip
    res.extra["structure"] = structure
    if searches and cfg.vertex_theta is None:  # the stream the vertices were searched with
        res.extra["vertex_seed"] = cfg.vertex_seed
    if _hyper(oracle) is not None and cfg.reuse == "importance":
        res.extra["effective_sample_size"] = oracle.ess  # per call, per node
    return _controllers(res, oracle)


#: Every algorithm's runner (the configs and descriptions: :data:`mopg.experiments.configs.
#: ALGORITHMS`).
RUNNERS: dict[str, Callable[..., Result]] = {
    "ws": run_ws, "sdp": run_sdp, "limit": run_limit, "ra": run_ra, "pfa": run_pfa,
    "fqi": run_fqi, "mofqi": run_mofqi, "pmga": run_pmga,
}  # fmt: skip
#: The algorithms whose learned policies are then measured by the domain's evaluation
#: (:func:`mopg.experiments.bindings.evaluate`) rather than by the algorithm itself.
EVALUATED = frozenset({"ra", "pfa", "pmga"})
