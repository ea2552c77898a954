"""Stochastic dynamic programming (SDP) reference front of the water reservoir (SPEC §10).

For every weight ``w`` of a simplex grid the scalarised per-step reward ``Σ_i w_i r_i / c_i`` is
maximised by value iteration on a discretised model of :class:`~mopg.domains.reservoir.Reservoir`,
all weights at once (numpy over weights × grid; the Python loops run over sweeps and blocks only).
docs/sdp.md has the method, the measured convergence table and the reasons for each choice.

Model (post-decision form)
    * **state** — the storage ``s`` on ``storage_nodes`` uniform nodes on ``[0, storage_max]``
      (default 200: above 100 the release is forced to at least ``s − 100``, so ``s' ≤ 100 + ε``);
      the value function is interpolated *linearly* between nodes, constant beyond the last.
    * **decision** — the post-release storage ``y = s − ã``. The simulator's feasible releases
      ``ã ∈ [max(s − 100, 0), s]`` are exactly ``y ∈ [0, min(s, 100)]``; candidates are the
      ``release_nodes`` uniform nodes of ``[0, 100]`` below ``min(s, 100)``, the minimum release
      ``y = min(s, 100)``, and the releases where a reward bends in ``ã`` itself
      (:func:`kink_releases`: the irrigation demand 50, and 30 for the 4th objective), clipped to
      the feasible range. Every candidate is therefore applied unchanged by the simulator's clip.
    * **inflow** — ``ε ~ N(40, 10²)`` by ``inflow_nodes`` equiprobable cells represented by their
      conditional means (:func:`inflow_quadrature`; Gauss–Hermite is an option). The next
      storage ``s' = max(y + ε, 0)`` depends on ``y`` only, so ``E V(s')`` is computed once per
      post-release storage (a sparse ``(K, S)`` quadrature-interpolation matrix) and gathered.
    * expected rewards and next storages come from the simulator's own deterministic step
      :meth:`Reservoir.transition` on the whole grid, so the physics has a single source.

Criterion: discounted, ``γ = 0.99`` (``= 1 − 1/H`` for the 100-step evaluation), solved to a
span seminorm ``< 1e-9``. The average-reward criterion (relative value iteration,
``criterion="average"``) is kept as an option; it ignores transient costs — e.g. filling the lake
when flooding is not weighted — which the 100-step evaluation does pay, and it measured worse on
the 3-objective front (docs/sdp.md).

Normalisation (``normalisation="box"``, the default): objective ``i`` is divided by the width
``c_i = p_U,i − p_AU,i`` of the domain's utopia/antiutopia box (SPEC §2): 2 objectives
``c = (2, 2)`` (the same as raw units), 3 objectives ``c = (64.5, 3, 0.699)``.
``normalisation="reference"`` divides by the reference code's ``(20, 20, 2, 1)``; ``"none"`` uses
raw units. Weights are pulled towards the centroid by ``tie_break = 1e-3`` so that weights with
zero entries give Pareto-optimal rather than arbitrary weakly-optimal policies.

Evaluation: each weight's deterministic policy (its release table, interpolated linearly in the
storage) is simulated under the evaluation protocol of SPEC §2 (10,000 episodes × 100 steps,
``s0`` from the ten evaluation storages, raw per-step-average returns), all weights at once with
common random numbers, from an explicit seed.

Computed fronts are cached on disk (``KEY.npz`` plus ``KEY.json`` with the settings, ``KEY`` a
SHA-256 of every setting) in ``$MOPG_CACHE_DIR/sdp`` or else ``~/.cache/mopg/sdp``; see
:func:`sdp_front`. :func:`reference_front` is what the runner measures reservoir losses against.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
import tempfile
import time
import warnings
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any, BinaryIO, Literal

import numpy as np
import scipy.sparse as sp
from numpy.typing import ArrayLike
from scipy.special import ndtri

from mopg.domains.reservoir import EVALUATION_S0, NORMALISATION, Reservoir
from mopg.results import Result
from mopg.simplex import simplex_grid

__all__ = [
    "CACHE_VERSION",
    "EVAL_BLOCK",
    "SDPModel",
    "SDPPolicies",
    "bellman",
    "build_model",
    "cache_directory",
    "default_weights",
    "defaults",
    "evaluate_tables",
    "front_settings",
    "inflow_quadrature",
    "interpolate_release",
    "kink_releases",
    "loss_weights",
    "objective_scale",
    "post_release_grid",
    "reference_front",
    "scalarised_rewards",
    "sdp_front",
    "sdp_policies",
    "settings_key",
    "solve",
    "storage_grid",
]

#: Bump when the algorithm changes in a way that changes results: old cache entries are ignored.
CACHE_VERSION = 1

Criterion = Literal["average", "discounted"]
Normalisation = Literal["box", "reference", "none"]
Quadrature = Literal["equiprobable", "gauss-hermite"]

#: Episodes simulated per block in :func:`evaluate_tables` (fixed, so results do not depend on W).
EVAL_BLOCK = 10000

#: Default simplex divisions of the weight grid per number of objectives.
_DIVISIONS = {2: 10, 3: 6, 4: 4}

#: Default settings per number of objectives (see :func:`defaults`).
#: The grids: the smallest rung of the refinement ladder of docs/sdp.md whose loss against the
#: finest front (1281, 641, 161) is <= 0.0005 (a tenth of the acceptance bound 0.005) for 3
#: evaluation seeds, for both q = 2 and 3, and stays so on every finer rung. Spacings: storage
#: 2.5, post-release storage 2.5 (plus the kink releases), 21 equiprobable inflow cells.
_DEFAULTS: dict[int, dict[str, Any]] = {
    2: {"storage_nodes": 81, "release_nodes": 41, "inflow_nodes": 21},
    3: {"storage_nodes": 81, "release_nodes": 41, "inflow_nodes": 21},
    4: {"storage_nodes": 81, "release_nodes": 41, "inflow_nodes": 21},
}

_COMMON_DEFAULTS: dict[str, Any] = {
    "storage_max": 200.0,
    "quadrature": "equiprobable",
    "criterion": "discounted",
    "discount": 0.99,
    "normalisation": "box",
    "tie_break": 1e-3,
    "tolerance": 1e-9,
    "max_iterations": 20000,
    "eval_episodes": 10000,
    "eval_horizon": 100,
    "seed": 0,
}

#: Keys of :func:`defaults` besides ``divisions`` (the arguments of :func:`sdp_front`).
_SOLVER_KEYS = (
    "storage_nodes", "release_nodes", "inflow_nodes", "storage_max", "quadrature", "criterion",
    "discount", "normalisation", "tie_break", "tolerance", "max_iterations", "eval_episodes",
    "eval_horizon", "seed",
)  # fmt: skip
_EVAL_KEYS = ("eval_episodes", "eval_horizon", "seed")
_CACHED_ARRAYS = ("tables", "grid", "J", "J_se", "gain")

#: Dataclass fields of :class:`Reservoir` that do not change the SDP model or its evaluation.
_NON_PHYSICS_FIELDS = frozenset(
    {"name", "protocol", "penalty", "normalise", "horizon", "features", "s0_low", "s0_high"}
)


# --------------------------------------------------------------------------------------------
# settings
# --------------------------------------------------------------------------------------------
def defaults(q: int) -> dict[str, Any]:
    """The default settings of the ``q``-objective SDP front (every key :func:`sdp_front` takes).

    ``divisions`` is the weight grid ``simplex_grid(q, divisions)`` (2 objectives: 10, the grid
    ``0:0.1:1`` of SPEC §10; 3 objectives: 6, i.e. 28 weights; the paper's reference had 25).
    """
    if q not in _DEFAULTS:
        raise ValueError(f"the SDP front is defined for the reservoir with q in 2, 3, 4, got {q}")
    return {"divisions": _DIVISIONS[q], **_DEFAULTS[q], **_COMMON_DEFAULTS}


def default_weights(q: int, divisions: int | None = None) -> np.ndarray:
    """The weight grid ``simplex_grid(q, divisions)`` (default divisions from :func:`defaults`)."""
    return simplex_grid(q, int(divisions if divisions is not None else defaults(q)["divisions"]))


def objective_scale(domain: Reservoir, normalisation: Normalisation = "box") -> np.ndarray:
    """Divisors ``c[q]`` of the objectives before weighting (see the module docstring)."""
    if normalisation == "box":
        return np.asarray(domain.utopia, float) - np.asarray(domain.antiutopia, float)
    if normalisation == "reference":
        return NORMALISATION[: domain.q].astype(float)
    if normalisation == "none":
        return np.ones(domain.q)
    raise ValueError(
        f"unknown SDP normalisation {normalisation!r}; expected 'box', 'reference' or 'none'"
    )


def _physics(domain: Reservoir) -> dict[str, Any]:
    return {
        f.name: getattr(domain, f.name)
        for f in dataclasses.fields(domain)
        if f.name not in _NON_PHYSICS_FIELDS
    }


def _settings(domain: Reservoir, weights: np.ndarray, opts: Mapping[str, Any]) -> dict[str, Any]:
    """Every input that determines the front, JSON-ready (used for the cache key and file)."""
    return {
        "cache_version": CACHE_VERSION,
        "algorithm": "sdp",
        "physics": _physics(domain),
        "evaluation_s0": [float(x) for x in EVALUATION_S0],
        "weights": [[float(x) for x in row] for row in np.asarray(weights, float)],
        **{k: opts[k] for k in sorted(opts)},
    }


def settings_key(settings: Mapping[str, Any]) -> str:
    """SHA-256 (hex, first 24 digits) of the canonical JSON text of ``settings``."""
    text = json.dumps(settings, sort_keys=True, separators=(",", ":"), allow_nan=False)
    return hashlib.sha256(text.encode("utf-8")).hexdigest()[:24]


def cache_directory(cache_dir: str | os.PathLike[str] | None = None) -> Path:
    """``cache_dir``, else ``$MOPG_CACHE_DIR/sdp``, else ``~/.cache/mopg/sdp``."""
    if cache_dir is not None:
        return Path(cache_dir)
    root = os.environ.get("MOPG_CACHE_DIR")
    if root:
        return Path(root) / "sdp"
    return Path.home() / ".cache" / "mopg" / "sdp"


# --------------------------------------------------------------------------------------------
# the discretised model
# --------------------------------------------------------------------------------------------
def storage_grid(storage_nodes: int, storage_max: float) -> np.ndarray:
    """Uniform storage grid ``linspace(0, storage_max, storage_nodes)``."""
    if storage_nodes < 2:
        raise ValueError(f"storage_nodes must be >= 2, got {storage_nodes}")
    if not storage_max > 0:
        raise ValueError(f"storage_max must be > 0, got {storage_max}")
    return np.linspace(0.0, float(storage_max), int(storage_nodes))


def post_release_grid(domain: Reservoir, release_nodes: int) -> np.ndarray:
    """``release_nodes`` post-release storages ``y = s − ã`` uniform on ``[0, S_MIN_REL]``."""
    if release_nodes < 2:
        raise ValueError(f"release_nodes must be >= 2, got {release_nodes}")
    return np.linspace(0.0, float(domain.s_min_rel), int(release_nodes))


def inflow_quadrature(
    domain: Reservoir, inflow_nodes: int, rule: Quadrature = "equiprobable"
) -> tuple[np.ndarray, np.ndarray]:
    """Nodes and probabilities ``(E,), (E,)`` discretising the inflow ``N(μ, σ²)``.

    ``rule="equiprobable"`` (default): the real line is cut at the quantiles ``k/E`` into ``E``
    cells of probability ``1/E`` and each cell is represented by its conditional mean
    ``μ + σ (φ(z_k) − φ(z_{k+1})) · E``. The rule is exact for every function that is linear on
    each cell, so its error on the piecewise-linear functions of the SDP (hinge rewards, linearly
    interpolated values) falls like ``1/E²`` (max error on ``E max(ε − c, 0)``, ``c ∈ [20, 60]``:
    0.045 at ``E = 21``, 0.0093 at 41, 0.0016 at 81); the mean is exact and the variance is
    ``σ²`` minus the within-cell variance (98.4 at ``E = 21``).
    ``rule="gauss-hermite"``: ``E``-point Gauss–Hermite quadrature, exact for polynomials of degree
    ``2E − 1`` but slow on kinks (same errors: 0.156, 0.080, 0.041).
    """
    if inflow_nodes < 1:
        raise ValueError(f"inflow_nodes must be >= 1, got {inflow_nodes}")
    E = int(inflow_nodes)
    mu, sd = float(domain.inflow_mean), float(domain.inflow_std)
    if rule == "gauss-hermite":
        x, w = np.polynomial.hermite.hermgauss(E)
        prob = w / np.sqrt(np.pi)
        return mu + np.sqrt(2.0) * sd * x, prob / prob.sum()
    if rule == "equiprobable":
        z = ndtri(np.arange(1, E) / E)  # interior cut points; the end cells are unbounded
        pdf = np.concatenate([[0.0], np.exp(-0.5 * z**2) / np.sqrt(2.0 * np.pi), [0.0]])
        return mu + sd * (pdf[:-1] - pdf[1:]) * E, np.full(E, 1.0 / E)
    raise ValueError(
        f"unknown inflow quadrature {rule!r}; expected 'equiprobable' or 'gauss-hermite'"
    )


def _interp_weights(grid: np.ndarray, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Lower node index and upper weight of linear interpolation on a uniform ``grid``.

    ``x`` outside ``[grid[0], grid[-1]]`` is clamped (constant extrapolation).
    """
    ds = grid[1] - grid[0]
    pos = np.clip((x - grid[0]) / ds, 0.0, len(grid) - 1.0)
    lo = np.minimum(np.floor(pos).astype(np.intp), len(grid) - 2)
    return lo, pos - lo


def kink_releases(domain: Reservoir) -> tuple[float, ...]:
    """Releases where a reward has a kink *in the release itself* (not smoothed by the inflow).

    The irrigation deficit ``max(W_IRR − ã, 0)`` bends at ``ã = W_IRR`` and the downstream
    flooding ``max(ã − Q_FLO_D, 0)`` (4th objective) at ``ã = Q_FLO_D``; the flooding and
    hydropower kinks depend on ``s'`` and are smoothed by the expectation over the inflow.
    These releases are added to every storage's candidates (clipped to the feasible range),
    otherwise whether a grid can release exactly the demand depends on how its spacings align.
    """
    out = [float(domain.w_irr)]
    if domain.q >= 4:
        out.append(float(domain.q_flo_d))
    return tuple(out)


@dataclasses.dataclass(frozen=True)
class SDPModel:
    """The discretised reservoir in post-decision form.

    A decision at storage ``grid[j]`` is a post-release storage ``y = s − ã``; the feasible set
    ``ã ∈ [max(s − 100, 0), s]`` is exactly ``y ∈ [0, min(s, 100)]``, and the next storage
    ``s' = max(y + ε, 0)`` depends on ``y`` only. ``post[K]`` lists the post-release storages
    where the expected next value ``G(y) = E_ε V(max(y + ε, 0))`` is needed: the ``R`` nodes of
    :func:`post_release_grid`, then ``X`` blocks of ``S`` per-storage values — the endpoint
    ``min(grid[j], 100)`` (the minimum release) and ``grid[j] − a`` for each release ``a`` of
    :func:`kink_releases` (clipped to the feasible range). Storage ``j`` has ``C = R + X``
    candidate columns: the grid nodes ``y < min(s, 100)`` (``valid``), then its ``X`` extra
    ones; ``cand[S, C]`` indexes ``post``.

    ``releases[S, C]`` are the candidate releases, ``rewards[q, S, C]`` their expected per-step
    rewards (0 where not ``valid``) and ``expect[K, S]`` the sparse matrix with
    ``G = expect @ V`` (quadrature × linear interpolation of ``V`` on ``grid``).
    """

    grid: np.ndarray
    post: np.ndarray
    cand: np.ndarray
    valid: np.ndarray
    releases: np.ndarray
    rewards: np.ndarray
    expect: sp.csr_matrix

    @property
    def shape(self) -> tuple[int, int]:
        """``(S, C)``: storage nodes and candidate columns."""
        return self.cand.shape


def build_model(
    domain: Reservoir,
    *,
    storage_nodes: int,
    release_nodes: int,
    inflow_nodes: int,
    storage_max: float = 200.0,
    quadrature: Quadrature = "equiprobable",
    kinks: bool = True,
    max_block: int = 2**22,
) -> SDPModel:
    """Build the discretised model from :meth:`Reservoir.transition` on the whole grid.

    Expected rewards: the simulator's step at every ``(storage, candidate release, inflow node)``
    triple, averaged with the quadrature probabilities; blocks of storage nodes keep the
    ``(block, C, E)`` scratch arrays below ``max_block`` entries (no Python loop over individual
    grid points). Transitions: the simulator's step from each post-release storage ``y`` with no
    further release (``a_lo = 0`` there since ``y ≤ 100``) gives ``s' = max(y + ε, 0)``.
    ``kinks=False`` drops the :func:`kink_releases` candidates (only to measure their effect).
    """
    dom = domain.evaluation()
    grid = storage_grid(storage_nodes, storage_max)
    ygrid = post_release_grid(dom, release_nodes)
    eps, prob = inflow_quadrature(dom, inflow_nodes, quadrature)
    S, R, E = len(grid), len(ygrid), len(eps)
    cap = np.minimum(grid, dom.s_min_rel)  # (S,) largest feasible y: the minimum release
    # per-storage extra candidates: the minimum release, then the kinks of the rewards
    extra = [cap] + [np.clip(grid - a, 0.0, cap) for a in (kink_releases(dom) if kinks else ())]
    X = len(extra)
    post = np.concatenate([ygrid, *extra])  # (K,) with K = R + X·S
    valid = np.concatenate([ygrid[None, :] < cap[:, None], np.ones((S, X), bool)], axis=1)
    cand = np.concatenate(
        [np.broadcast_to(np.arange(R), (S, R))]
        + [(R + x * S + np.arange(S))[:, None] for x in range(X)],
        axis=1,
    )
    releases = np.where(valid, grid[:, None] - post[cand], 0.0)  # (S, C)
    C = R + X

    rewards = np.zeros((dom.q, S, C))
    block = max(1, max_block // (C * E))
    for start in range(0, S, block):
        stop = min(S, start + block)
        s = np.broadcast_to(grid[start:stop, None, None, None], (stop - start, C, E, 1))
        a = np.broadcast_to(releases[start:stop, :, None, None], s.shape)
        e = np.broadcast_to(eps[None, None, :, None], s.shape)
        _, r = dom.transition(s, a, e)  # (b, C, E, q)
        rewards[:, start:stop, :] = np.einsum("bcei,e->ibc", r, prob)
    rewards[:, ~valid] = 0.0

    y = np.broadcast_to(post[:, None, None], (len(post), E, 1))
    s_next, _ = dom.transition(y, np.zeros_like(y), np.broadcast_to(eps[None, :, None], y.shape))
    lo, frac = _interp_weights(grid, s_next[..., 0])  # (K, E)
    rows = np.broadcast_to(np.arange(len(post))[:, None], lo.shape)
    p = np.broadcast_to(prob, lo.shape)
    expect = sp.csr_matrix(
        (
            np.concatenate([(p * (1.0 - frac)).ravel(), (p * frac).ravel()]),
            (
                np.concatenate([rows.ravel(), rows.ravel()]),
                np.concatenate([lo.ravel(), (lo + 1).ravel()]),
            ),
        ),
        shape=(len(post), S),
    )
    expect.sum_duplicates()
    return SDPModel(
        grid=grid, post=post, cand=cand, valid=valid, releases=releases, rewards=rewards,
        expect=expect,
    )  # fmt: skip


# --------------------------------------------------------------------------------------------
# solving
# --------------------------------------------------------------------------------------------
@dataclasses.dataclass(frozen=True)
class SDPPolicies:
    """Release tables ``tables[W, S]`` on ``grid[S]`` and the SDP diagnostics per weight.

    ``gain[W]`` is the optimal long-run average of the normalised scalarised reward (criterion
    ``"average"``: the RVI gain; ``"discounted"``: ``(1 − γ)`` times the mean optimal value);
    ``iterations`` the number of sweeps (the largest over the weight blocks); ``converged``
    whether the span of the last update fell below the tolerance for every weight.
    """

    tables: np.ndarray
    grid: np.ndarray
    gain: np.ndarray
    iterations: int
    converged: bool
    residual: float


def scalarised_rewards(model: SDPModel, weights: np.ndarray, scale: np.ndarray) -> np.ndarray:
    """``(S, C, W)`` expected scalarised rewards ``Σ_i w_i R_i / c_i``; ``−inf`` where invalid."""
    w = np.asarray(weights, float) / np.asarray(scale, float)
    out = np.einsum("isc,wi->scw", model.rewards, w)
    out[~model.valid] = -np.inf
    return out


def bellman(model: SDPModel, rewards: np.ndarray, v: np.ndarray, beta: float) -> np.ndarray:
    """Q-values ``(S, C, W)``: ``rewards + β · G[cand]`` with ``G = expect @ v``, ``v[S, W]``."""
    g = model.expect @ v  # (K, W)
    return rewards + beta * g[model.cand]


def solve(
    model: SDPModel,
    rewards: np.ndarray,
    *,
    criterion: Criterion = "discounted",
    discount: float = 0.99,
    tolerance: float = 1e-9,
    max_iterations: int = 20000,
) -> tuple[np.ndarray, np.ndarray, int, bool, float]:
    """RVI (average reward) or value iteration (discounted), all weight columns at once.

    ``rewards`` is ``(S, C, W)``. Returns ``(choice[S, W], gain[W], iterations, converged,
    residual)``, ``choice`` indexing the candidate columns. Stops when the span seminorm of
    ``V_{n+1} − V_n`` is below ``tolerance`` for every weight (RVI: then the gain is known to
    within the span and the greedy policy is ``span``-optimal; discounted: the value is known up
    to a constant to within ``γ·span/(1 − γ)``, which does not change the greedy policy).
    """
    if criterion not in ("average", "discounted"):
        raise ValueError(f"unknown SDP criterion {criterion!r}; expected 'average' or 'discounted'")
    beta = 1.0 if criterion == "average" else float(discount)
    if not 0.0 < beta <= 1.0:
        raise ValueError(f"discount must be in (0, 1], got {discount}")
    S, _ = model.shape
    W = rewards.shape[2]
    ref = S // 2
    v = np.zeros((S, W))
    span = np.full(W, np.inf)
    diff = np.zeros((S, W))
    it = 0
    for it in range(1, max_iterations + 1):  # noqa: B007 - the count is used after the loop
        v_new = bellman(model, rewards, v, beta).max(axis=1)
        diff = v_new - v
        span = diff.max(axis=0) - diff.min(axis=0)
        v = v_new - v_new[ref] if criterion == "average" else v_new
        if np.all(span < tolerance):
            break
    converged = bool(np.all(span < tolerance))
    choice = bellman(model, rewards, v, beta).argmax(axis=1)
    step = (diff.max(axis=0) + diff.min(axis=0)) / 2.0  # V_{n+1} − V_n ≈ step · 1
    if criterion == "average":
        gain = step
    else:  # V* ≈ V_n + γ step / (1 − γ): the geometric tail of the remaining constant steps
        gain = (1.0 - beta) * v.mean(axis=0) + beta * step
    return choice, gain, it, converged, float(span.max())


def sdp_policies(
    domain: Reservoir,
    weights: np.ndarray,
    *,
    storage_nodes: int,
    release_nodes: int,
    inflow_nodes: int,
    storage_max: float = 200.0,
    quadrature: Quadrature = "equiprobable",
    criterion: Criterion = "discounted",
    discount: float = 0.99,
    normalisation: Normalisation = "box",
    tie_break: float = 1e-3,
    tolerance: float = 1e-9,
    max_iterations: int = 20000,
    kinks: bool = True,
    max_block: int = 2**22,
) -> SDPPolicies:
    """Weighted-sum SDP release tables ``(W, storage_nodes)``, one per row of ``weights[W, q]``.

    The scalarised reward of weight ``w`` is ``Σ_i w̃_i r_i / c_i`` with ``c`` from
    :func:`objective_scale` and ``w̃ = (1 − δ) w + δ/q`` (``δ = tie_break``): a small pull towards
    the centroid so that a weight with zero entries picks, among its (near-)optimal policies, a
    Pareto-optimal one instead of an arbitrary weakly-optimal one. Weights are solved in blocks
    so that the ``(S, C, block)`` Q-array stays below ``max_block`` entries. ``kinks=False``
    (not a setting of :func:`sdp_front`) drops the kink candidates, to measure their effect.
    """
    W = np.atleast_2d(np.asarray(weights, float))
    if W.shape[1] != domain.q:
        raise ValueError(f"weights must have q={domain.q} columns, got shape {W.shape}")
    if not np.all(np.isfinite(W)) or np.any(W < 0) or np.any(W.sum(axis=1) <= 0):
        raise ValueError("weights must be finite and non-negative with positive row sums")
    if not 0.0 <= tie_break < 1.0:
        raise ValueError(f"tie_break must be in [0, 1), got {tie_break}")
    model = build_model(
        domain, storage_nodes=storage_nodes, release_nodes=release_nodes,
        inflow_nodes=inflow_nodes, storage_max=storage_max, quadrature=quadrature, kinks=kinks,
    )  # fmt: skip
    W = W / W.sum(axis=1, keepdims=True)
    W = (1.0 - tie_break) * W + tie_break / domain.q
    scale = objective_scale(domain, normalisation)
    S, C = model.shape
    chunk = max(1, max_block // (S * C))
    choices, gains, its, conv, resid = [], [], [], [], []
    for start in range(0, len(W), chunk):
        rewards = scalarised_rewards(model, W[start : start + chunk], scale)
        choice, gain, it, converged, residual = solve(
            model, rewards, criterion=criterion, discount=discount, tolerance=tolerance,
            max_iterations=max_iterations,
        )  # fmt: skip
        choices.append(choice)
        gains.append(gain)
        its.append(it)
        conv.append(converged)
        resid.append(residual)
    choice = np.concatenate(choices, axis=1)  # (S, W)
    converged, residual = all(conv), max(resid)
    if not converged:
        warnings.warn(
            f"SDP did not converge in {max_iterations} sweeps (span residual {residual:.3g} >= "
            f"tolerance {tolerance:.3g})",
            RuntimeWarning,
            stacklevel=2,
        )
    tables = np.take_along_axis(model.releases, choice, axis=1).T  # (W, S)
    return SDPPolicies(
        tables=np.ascontiguousarray(tables), grid=model.grid, gain=np.concatenate(gains),
        iterations=max(its), converged=converged, residual=residual,
    )  # fmt: skip


# --------------------------------------------------------------------------------------------
# evaluation by simulation
# --------------------------------------------------------------------------------------------
def interpolate_release(tables: np.ndarray, grid: np.ndarray, s: np.ndarray) -> np.ndarray:
    """Releases ``(W, N)`` of the tables ``(W, S)`` at storages ``s[W, N]`` (linear, clamped)."""
    lo, frac = _interp_weights(grid, s)
    a_lo = np.take_along_axis(tables, lo, axis=1)
    a_hi = np.take_along_axis(tables, lo + 1, axis=1)
    return a_lo + frac * (a_hi - a_lo)


def evaluate_tables(
    domain: Reservoir,
    tables: np.ndarray,
    grid: np.ndarray,
    *,
    episodes: int = 10000,
    horizon: int = 100,
    rng: np.random.Generator,
) -> tuple[np.ndarray, np.ndarray]:
    """Per-step-average returns ``J[W, q]`` and their standard errors, SPEC §2 protocol.

    Each table ``tables[w]`` (releases at the storage nodes ``grid``) is the deterministic policy
    ``ã = interp(s)`` (linear, held constant beyond the grid; the simulator clips it to the
    feasible range). ``s0`` is drawn uniformly from the ten evaluation storages and the inflows
    fresh every step; all tables see the **same** initial storages and inflow sequences (common
    random numbers), and the draws do not depend on ``W``, so a weight's ``J`` does not depend on
    which other weights are evaluated with it. The Python loop runs over time steps (and blocks of
    :data:`EVAL_BLOCK` episodes) only.
    """
    dom = domain.evaluation()
    tables = np.atleast_2d(np.asarray(tables, float))
    W = tables.shape[0]
    if episodes < 1 or horizon < 1:
        raise ValueError(f"episodes and horizon must be >= 1, got {episodes} and {horizon}")
    total = np.zeros((W, dom.q))
    total_sq = np.zeros((W, dom.q))
    for start in range(0, episodes, EVAL_BLOCK):
        n = min(EVAL_BLOCK, episodes - start)
        s0 = dom.reset(n, rng)  # (n, 1)
        s = np.broadcast_to(s0[None], (W, n, 1)).copy()
        ret = np.zeros((W, n, dom.q))
        for _ in range(horizon):
            eps = rng.normal(dom.inflow_mean, dom.inflow_std, size=(n, 1))
            a = interpolate_release(tables, grid, s[..., 0])[..., None]
            s, r = dom.transition(s, a, np.broadcast_to(eps[None], s.shape))
            ret += r
        ret /= horizon
        total += ret.sum(axis=1)
        total_sq += (ret**2).sum(axis=1)
    mean = total / episodes
    var = np.maximum(total_sq / episodes - mean**2, 0.0) * episodes / max(episodes - 1, 1)
    return mean, np.sqrt(var / episodes)


# --------------------------------------------------------------------------------------------
# the front, with its disk cache
# --------------------------------------------------------------------------------------------
def _atomic_write_bytes(path: Path, write: Callable[[BinaryIO], object]) -> None:
    """Write ``path`` through a temporary file in the same directory and ``os.replace``."""
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as fh:
            write(fh)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def _load_cached(directory: Path, key: str, settings: Mapping[str, Any]) -> dict | None:
    """The cached arrays and info of ``key``, or ``None`` (absent, unreadable or mismatched)."""
    npz, meta = directory / f"{key}.npz", directory / f"{key}.json"
    if not (npz.is_file() and meta.is_file()):
        return None
    try:
        info = json.loads(meta.read_text(encoding="utf-8"))
        if info.get("settings") != json.loads(json.dumps(settings)):
            return None  # a hash collision or a foreign file: recompute
        with np.load(npz, allow_pickle=False) as data:
            arrays = {k: data[k] for k in data.files}
        if any(k not in arrays for k in _CACHED_ARRAYS):
            return None
    except (OSError, ValueError, KeyError, EOFError):
        return None
    return {"info": info, **arrays}


def _store(
    directory: Path, key: str, settings: Mapping[str, Any], arrays: dict, info: dict
) -> None:
    """Write ``key.npz`` (arrays) then ``key.json`` (settings and info), each atomically."""
    directory.mkdir(parents=True, exist_ok=True)
    _atomic_write_bytes(directory / f"{key}.npz", lambda fh: np.savez(fh, **arrays))
    text = json.dumps({"key": key, "settings": settings, **info}, indent=2, allow_nan=False)
    _atomic_write_bytes(directory / f"{key}.json", lambda fh: fh.write(text.encode("utf-8")))


def _resolve_options(domain: Reservoir, given: Mapping[str, Any]) -> dict[str, Any]:
    """Fill ``None`` settings from :func:`defaults` and validate / coerce them."""
    base = defaults(domain.q)
    opts = {k: (base[k] if given.get(k) is None else given[k]) for k in _SOLVER_KEYS}
    for k in ("storage_nodes", "release_nodes", "inflow_nodes", "max_iterations",
              "eval_episodes", "eval_horizon", "seed"):  # fmt: skip
        opts[k] = int(opts[k])
    for k in ("storage_max", "discount", "tie_break", "tolerance"):
        opts[k] = float(opts[k])
    if opts["storage_nodes"] < 2 or opts["release_nodes"] < 2 or opts["inflow_nodes"] < 1:
        raise ValueError(
            "storage_nodes and release_nodes must be >= 2 and inflow_nodes >= 1, got "
            f"{opts['storage_nodes']}, {opts['release_nodes']}, {opts['inflow_nodes']}"
        )
    if opts["eval_episodes"] < 1 or opts["eval_horizon"] < 1:
        raise ValueError("eval_episodes and eval_horizon must be >= 1")
    if opts["seed"] < 0:
        raise ValueError(f"seed must be a non-negative integer, got {opts['seed']}")
    if opts["storage_max"] < domain.s_min_rel:
        raise ValueError(
            f"storage_max must be >= S_MIN_REL = {domain.s_min_rel} (storages above it force a "
            f"release), got {opts['storage_max']}"
        )
    if opts["criterion"] not in ("average", "discounted"):
        raise ValueError(
            f"unknown SDP criterion {opts['criterion']!r}; expected 'average' or 'discounted'"
        )
    if not 0.0 < opts["discount"] < 1.0 and opts["criterion"] == "discounted":
        raise ValueError(f"discount must be in (0, 1), got {opts['discount']}")
    objective_scale(domain, opts["normalisation"])  # validates the name
    if opts["quadrature"] not in ("equiprobable", "gauss-hermite"):
        raise ValueError(
            f"unknown inflow quadrature {opts['quadrature']!r}; expected 'equiprobable' or "
            "'gauss-hermite'"
        )
    if not 0.0 <= opts["tie_break"] < 1.0:
        raise ValueError(f"tie_break must be in [0, 1), got {opts['tie_break']}")
    return opts


def _check_weights(q: int, weights: ArrayLike) -> np.ndarray:
    W = np.atleast_2d(np.asarray(weights, dtype=float))
    if W.ndim != 2 or W.shape[1] != q or W.shape[0] < 1:
        raise ValueError(f"weights must have shape (W, {q}), got {W.shape}")
    if not np.all(np.isfinite(W)) or np.any(W < 0) or np.any(W.sum(axis=1) <= 0):
        raise ValueError("weights must be finite and non-negative with positive row sums")
    return W / W.sum(axis=1, keepdims=True)


def loss_weights(weights: np.ndarray, scale: np.ndarray) -> np.ndarray:
    """The raw-unit weights ``(w ⊘ c) / Σ(w ⊘ c)`` equivalent to ``w`` on the objectives ``J ⊘ c``.

    The loss of SPEC §12 is invariant to the scale of each weight row, so
    ``loss(F̂, F*, loss_weights(W, c)) == loss(F̂ ⊘ c, F* ⊘ c, W)``: the loss measured in the
    same normalised objectives the SDP weighted. With ``c ∝ 1`` (both normalisations of the
    2-objective reservoir) these are exactly ``W``.
    """
    w = np.asarray(weights, float) / np.asarray(scale, float)
    return w / w.sum(axis=1, keepdims=True)


def front_settings(
    domain: Reservoir,
    *,
    weights: ArrayLike | None = None,
    divisions: int | None = None,
    **settings: Any,
) -> dict[str, Any]:
    """Every input that determines :func:`sdp_front`'s result, resolved and JSON-ready.

    ``settings`` are the keyword settings of :func:`sdp_front` (``None`` = default). The result
    holds ``cache_version``, ``algorithm``, ``physics`` (every physics field of the domain, ``q``
    included), ``evaluation_s0``, ``weights`` (rows summing to 1) and one entry per key of
    :func:`defaults` except ``divisions`` (which only generates ``weights``);
    ``settings_key(front_settings(...))`` is the cache key, computed without solving anything.
    """
    if not isinstance(domain, Reservoir):
        raise TypeError(f"the SDP front needs a Reservoir domain, got {type(domain).__name__}")
    unknown = sorted(set(settings) - set(_SOLVER_KEYS))
    if unknown:
        raise ValueError(
            f"unknown SDP setting(s) {', '.join(unknown)}; valid: {', '.join(_SOLVER_KEYS)}"
        )
    if weights is not None and divisions is not None:
        raise ValueError("give either weights or divisions, not both")
    opts = _resolve_options(domain, settings)
    W = _check_weights(
        domain.q, default_weights(domain.q, divisions) if weights is None else weights
    )
    return _settings(domain, W, opts)


def sdp_front(
    domain: Reservoir,
    *,
    weights: ArrayLike | None = None,
    divisions: int | None = None,
    storage_nodes: int | None = None,
    release_nodes: int | None = None,
    inflow_nodes: int | None = None,
    storage_max: float | None = None,
    quadrature: Quadrature | None = None,
    criterion: Criterion | None = None,
    discount: float | None = None,
    normalisation: Normalisation | None = None,
    tie_break: float | None = None,
    tolerance: float | None = None,
    max_iterations: int | None = None,
    eval_episodes: int = 10000,
    eval_horizon: int = 100,
    seed: int = 0,
    cache: bool = True,
    cache_dir: str | os.PathLike[str] | None = None,
) -> Result:
    """The SDP reference front: one SDP policy per weight, evaluated by simulation (SPEC §10).

    Settings left at ``None`` take their values from :func:`defaults` (so
    ``sdp_front(domain, **defaults(q))`` is the default front); ``weights`` (rows are rescaled to
    sum to 1) default to ``simplex_grid(q, divisions)``. Returns a :class:`Result` with
    ``algorithm="sdp"``, ``theta[W, storage_nodes]`` the release table of each weight (releases at
    the storage nodes, interpolated linearly in between), ``J[W, q]`` the evaluated raw
    per-step-average returns (one row per weight, in weight order, not filtered: two weights may
    give the same policy), ``iterations`` the number of SDP sweeps, ``samples = 0`` (the SDP uses
    the model, not samples), and ``extra``:

    ``weights`` (the grid), ``loss_weights`` (see :func:`loss_weights`), ``storage_grid``,
    ``J_se`` (standard errors of ``J``), ``gain``, ``objective_scale``, ``settings`` (everything
    the key is made of), ``cache_key``, ``cached`` (read from the cache), ``converged`` and
    ``compute_seconds`` (of the original computation).

    With ``cache=True`` the front is looked up in (and, when absent, written to)
    :func:`cache_directory` (``cache_dir`` overrides it) under the key :func:`settings_key` of
    every setting: the domain's physics constants (``q`` included), the evaluation storages, the
    weights, the grids, the solver and evaluation settings, the seed and :data:`CACHE_VERSION`.
    Files are written atomically (temporary file + ``os.replace``); a cache that cannot be
    written only warns.
    """
    t0 = time.perf_counter()
    settings = front_settings(
        domain, weights=weights, divisions=divisions, storage_nodes=storage_nodes,
        release_nodes=release_nodes, inflow_nodes=inflow_nodes, storage_max=storage_max,
        quadrature=quadrature, criterion=criterion, discount=discount,
        normalisation=normalisation, tie_break=tie_break, tolerance=tolerance, max_iterations=max_iterations, eval_episodes=eval_episodes,
        eval_horizon=eval_horizon, seed=seed,
    )  # fmt: skip
    opts = {k: settings[k] for k in _SOLVER_KEYS}
    W = np.asarray(settings["weights"], float)
    key = settings_key(settings)
    directory = cache_directory(cache_dir)

    hit = _load_cached(directory, key, settings) if cache else None
    if hit is not None:
        tables, grid, J, J_se, gain = (hit[k] for k in _CACHED_ARRAYS)
        info = hit["info"]
        iterations, converged = int(info["iterations"]), bool(info["converged"])
        compute_seconds = float(info["compute_seconds"])
    else:
        pol = sdp_policies(domain, W, **{k: opts[k] for k in _SOLVER_KEYS if k not in _EVAL_KEYS})
        J, J_se = evaluate_tables(
            domain, pol.tables, pol.grid, episodes=opts["eval_episodes"],
            horizon=opts["eval_horizon"], rng=np.random.default_rng(opts["seed"]),
        )  # fmt: skip
        tables, grid, gain = pol.tables, pol.grid, pol.gain
        iterations, converged = pol.iterations, pol.converged
        compute_seconds = time.perf_counter() - t0
        if cache:
            try:
                _store(
                    directory, key, settings,
                    dict(zip(_CACHED_ARRAYS, (tables, grid, J, J_se, gain), strict=True)),
                    {"iterations": iterations, "converged": converged,
                     "compute_seconds": compute_seconds},
                )  # fmt: skip
            except OSError as exc:
                warnings.warn(
                    f"could not write the SDP cache in {directory}: {exc}",
                    RuntimeWarning,
                    stacklevel=2,
                )
    scale = objective_scale(domain, opts["normalisation"])
    return Result(
        algorithm="sdp",
        theta=np.asarray(tables, float),
        J=np.asarray(J, float),
        iterations=iterations,
        samples=0,
        wall_seconds=time.perf_counter() - t0,
        extra={
            "weights": W,
            "loss_weights": loss_weights(W, scale),
            "storage_grid": np.asarray(grid, float),
            "J_se": np.asarray(J_se, float),
            "gain": np.asarray(gain, float),
            "objective_scale": scale,
            "settings": settings,
            "cache_key": key,
            "cached": hit is not None,
            "converged": converged,
            "compute_seconds": compute_seconds,
        },
    )


def reference_front(
    domain: Reservoir, *, cache_dir: str | os.PathLike[str] | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """``(loss_weights, J)`` of the default SDP front of ``domain`` (cached; computed if absent).

    The weights are :func:`loss_weights` of the grid — the grid itself for 2 objectives — so that
    :func:`mopg.metrics.loss` measures a front in the normalised objectives the SDP weighted.
    """
    res = sdp_front(domain.evaluation(), cache_dir=cache_dir)
    return res.extra["loss_weights"], res.J
