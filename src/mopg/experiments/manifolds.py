"""PMGA's manifolds per domain family (paper VI-A, VI-B; docs/methods.md §9): the presets of the
paper's manifolds, the dispatch :func:`manifold` and, on gym domains, the search for the
single-objective policies the manifold is pinned at."""

from __future__ import annotations

import functools
from collections.abc import Callable
from typing import Any

import numpy as np

from mopg.domains.gym import GymDomain, GymOracle
from mopg.domains.lqg import LQG
from mopg.domains.reservoir import Reservoir
from mopg.manifolds import PolynomialManifold
from mopg.metrics import check_weights
from mopg.simulator import ExactOracle


# ------------------------------------------------------------------------------ presets
def _lqg_optima(q: int) -> np.ndarray:
    return LQG(q).weighted_sum_gains(np.eye(q))


def lqg2_paper() -> PolynomialManifold:
    """2-objective LQG, unpinned: ``k_i(t) = −1/(1 + exp(ρ_{2i−1} + ρ_{2i} t))`` (4 parameters,
    ``rho = [ρ1, ρ2, ρ3, ρ4]`` in the paper's order)."""
    return PolynomialManifold(b=1, degree=1, dim=2, squash="lqg_sigmoid")


def lqg2_pinned(vertex_theta: np.ndarray | None = None) -> PolynomialManifold:
    """2-objective LQG, pinned (docs/methods.md §9): ``k1 = −1/(1 + exp(x_1 − ρ1 t² + (x_2 − x_1 + ρ1) t))``,
    ``k2 = −1/(1 + exp(x_2 − ρ2 t² + (x_1 − x_2 + ρ2) t))`` with ``x_1 = logit(−0.89908) =
    −2.18708`` and ``x_2 = logit(−0.24025) = 1.15129`` (``x_2 − x_1 = 3.33837``); ``t = 0`` is the
    optimum of objective 1, ``t = 1`` that of objective 2. The vertex gains default to the exact
    single-objective optima of ``LQG(2)`` (they agree with the paper's rounded constants to 5e-6).
    """
    V = _lqg_optima(2) if vertex_theta is None else vertex_theta
    return PolynomialManifold(b=1, degree=2, dim=2, squash="lqg_sigmoid", vertex_theta=V)


def lqg3_pinned(vertex_theta: np.ndarray | None = None) -> PolynomialManifold:
    """3-objective LQG: a complete second-degree polynomial on the triangle inside the LQG
    sigmoid, pinned at the vertices to the single-objective optima (9 free parameters, 3 per
    gain: the coefficients of ``t_1 − t_1²``, ``−t_1 t_2``, ``t_2 − t_2²``). Vertex ``(0, 0)`` is
    the optimum of objective 1, ``(1, 0)`` of objective 2, ``(0, 1)`` of objective 3 (exact values
    of ``LQG(3)``: ``k = −0.89908`` on dimension ``i``, ``−0.24025`` elsewhere).

    (The reference toolbox pins ``(0, 0)`` to objective 3 and ``(0, 1)`` to objective 1; the
    family of manifolds is the same — complete polynomials are invariant under the affine
    relabelling of the vertices — only the meaning of each ``ρ`` differs.)
    """
    V = _lqg_optima(3) if vertex_theta is None else vertex_theta
    return PolynomialManifold(b=2, degree=2, dim=3, squash="lqg_sigmoid", vertex_theta=V)


def reservoir(
    q: int, vertex_theta: np.ndarray | None = None, *, degree: int | None = None, dim: int = 5
) -> PolynomialManifold:
    """Water-reservoir manifold (paper VI-B): one unsquashed polynomial per policy mean weight
    (``dim = 5``: bias and four radial features), ``b = q − 1``.

    ``vertex_theta[q, dim]`` (row ``i``: the policy optimising objective ``i + 1``, at vertex
    ``v_i``) pins the polynomials exactly at the vertices; ``None`` leaves them unpinned.

    Default degree: ``q = 3`` → 2 (pinned: 3 free coefficients per weight, as the paper states);
    ``q = 2`` unpinned → 1 (the paper's "complete first-degree polynomial"). ``q = 2`` *pinned*
    defaults to degree 2: a first-degree polynomial through two given points has no free
    coefficient left, while the paper counts "one ρ_i for each of the five φ_ρ^i" — which is
    exactly the pinned second-degree polynomial ``θ_j = V_0j + (V_1j − V_0j + ρ_j) t − ρ_j t²``
    (the form of the author's code). Pass ``degree=1`` for the fixed segment (``n_params = 0``).
    """
    if q not in (2, 3):
        raise ValueError(f"the reservoir manifold is defined for q = 2 or 3 objectives, got {q}")
    if degree is None:
        degree = 2 if (q == 3 or vertex_theta is not None) else 1
    if vertex_theta is not None:
        dim = np.asarray(vertex_theta).shape[-1]
    return PolynomialManifold(b=q - 1, degree=degree, dim=dim, vertex_theta=vertex_theta)


# ------------------------------------------------------------------------------ per family
@functools.singledispatch
def manifold(
    domain: Any, cfg: Any, vertex_oracle: Callable[[], Any] | None = None
) -> tuple[Any, str]:
    """PMGA's manifold for ``cfg`` on ``domain`` and the policy structure of its points; generic
    domains: a polynomial of ``cfg.degree`` pinned at ``cfg.vertex_theta``. ``vertex_oracle``
    builds the learning oracle of a vertex search where one runs (gym: the run's
    parameter-space oracle with ``exploration = parameter``; otherwise its own)."""
    del vertex_oracle
    if cfg.vertex_theta is None:
        raise ValueError(
            f"PMGA on {domain.name} needs vertex_theta: one policy per objective at the "
            "manifold's vertices (e.g. single-objective optima found first)"
        )
    V = np.asarray(cfg.vertex_theta, dtype=float)
    structure = domain.exact_structure if isinstance(domain, ExactOracle) else "policy"
    m = PolynomialManifold(b=domain.n_obj - 1, degree=cfg.degree, dim=V.shape[1], vertex_theta=V)
    return m, structure


@manifold.register
def _(domain: LQG, cfg: Any, vertex_oracle: Callable[[], Any] | None = None) -> tuple[Any, str]:
    """PMGA's pinned sigmoid manifolds of diagonal gains (paper VI-A-1, Fig. 7)."""
    if domain.q not in (2, 3):
        raise ValueError(f"PMGA manifolds exist for lqg2 and lqg3, not lqg{domain.q}")
    if cfg.degree != 2:
        raise ValueError(
            f"degree has no effect on {domain.name}: its manifolds are the paper's pinned "
            "sigmoid families (degree 2); leave degree = 2"
        )
    V = None if cfg.vertex_theta is None else np.asarray(cfg.vertex_theta, dtype=float)
    make = lqg2_pinned if domain.q == 2 else lqg3_pinned
    return make(V), "diagonal"


@manifold.register
def _(
    domain: Reservoir, cfg: Any, vertex_oracle: Callable[[], Any] | None = None
) -> tuple[Any, str]:
    """Polynomial manifolds of the mean weights pinned at ``vertex_theta`` (paper VI-B)."""
    V = None if cfg.vertex_theta is None else np.asarray(cfg.vertex_theta, dtype=float)
    degree = cfg.degree if V is not None else None
    return reservoir(domain.q, V, degree=degree), "policy"


@manifold.register
def _(
    domain: GymDomain, cfg: Any, vertex_oracle: Callable[[], Any] | None = None
) -> tuple[Any, str]:
    """A second-degree polynomial pinned at ``vertex_theta``, else at single-objective optima
    found first (paper VI-B, as on the reservoir; :func:`find_vertices`)."""
    V = np.asarray(cfg.vertex_theta, dtype=float) if cfg.vertex_theta is not None else None
    if V is None:
        V = find_vertices(domain, cfg, vertex_oracle)
    # with parameter exploration the manifold gives the controllers' mean weights (no variance)
    d = domain.policy(variance="fixed" if cfg.exploration == "parameter" else None).d
    if V.shape != (domain.n_obj, d):
        raise ValueError(
            f"vertex_theta must be {domain.n_obj} policies of {d} values, got shape {V.shape}"
        )
    domain.record_vertices(V)
    m = PolynomialManifold(b=domain.n_obj - 1, degree=cfg.degree, dim=d, vertex_theta=V)
    return m, "policy"


def find_vertices(
    domain: GymDomain, cfg: Any, vertex_oracle: Callable[[], Any] | None = None
) -> np.ndarray:
    """One single-objective policy-gradient ascent per objective: from θ0, ``vertex_iters`` unit
    steps of length ``vertex_alpha`` along each objective's estimated gradient, all objectives
    in one batch on the learning oracle; its environment steps count as the run's setup. With
    ``vertex_oracle`` (``exploration = parameter``) the ascent is over the deterministic
    controllers' mean weights by the run's parameter-space estimates (σ = ``param_sigma`` fixed:
    a unit step of length ``2σ`` is RA's KL step of 4, docs/methods.md §17). With
    ``vertex_weights`` vertex ``i`` ascends ``Σ_j W_ij J_j`` instead of ``J_i`` (a vertex that
    trades, e.g. where a hypervolume's reference box cuts off the single-objective optimum)."""
    if cfg.vertex_seed is None:
        raise ValueError("the vertex search needs vertex_seed (a PMGA run sets it to its seed)")
    q = domain.n_obj
    W = None
    if cfg.vertex_weights is not None:
        W = check_weights(cfg.vertex_weights, q)
        if W.shape[0] != q:
            raise ValueError(f"vertex_weights must have one row per vertex ({q}), got {W.shape[0]}")
    domain.start_learning()
    if vertex_oracle is not None:
        learner = vertex_oracle()
        theta0 = np.zeros(learner.policy.d)
    else:
        learner = GymOracle(
            domain.learning_domain(cfg.horizon), domain.policy(), episodes=cfg.episodes,
            horizon=cfg.horizon or domain.horizon, estimator=cfg.estimator, label=domain.name,
        )  # fmt: skip
        theta0 = domain.theta0()
    rng = np.random.default_rng([cfg.vertex_seed, 3])  # a stream of its own
    theta = np.tile(theta0, (q, 1))
    active = np.ones(q, dtype=bool)
    for _ in range(cfg.vertex_iters):
        idx = np.flatnonzero(active)
        if idx.size == 0:
            break
        est = learner(theta[idx], order=1, rng=rng)
        if W is None:
            g = est.DJ[np.arange(idx.size), idx]  # objective i's gradient at policy i
        else:  # the gradient of row i's weighted sum at policy i
            g = np.einsum("kj,kjd->kd", W[idx], est.DJ)
        norm = np.linalg.norm(g, axis=-1)
        moving = norm > 0
        theta[idx[moving]] += cfg.vertex_alpha * g[moving] / norm[moving, None]
        active[idx[~moving]] = False
    domain.add_setup_samples(learner.budget.used)
    return theta
