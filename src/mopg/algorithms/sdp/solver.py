"""SDP solution and evaluation of the reservoir's release tables (docs/methods.md §10).

Weighted-sum value iteration (or RVI) on an :class:`~mopg.algorithms.sdp.model.SDPModel`, all
weights at once, the greedy release tables (:func:`sdp_policies`), and their evaluation by
simulation under the evaluation protocol (:func:`evaluate_tables`).
"""

from __future__ import annotations

import dataclasses
import warnings
from collections.abc import Callable
from typing import Literal

import numpy as np

from mopg.algorithms.sdp.model import (
    Normalisation,
    Quadrature,
    SDPModel,
    build_model,
    interp_weights,
    objective_scale,
)
from mopg.domains.reservoir import Reservoir
from mopg.metrics import check_weights

__all__ = [
    "EVAL_BLOCK",
    "Criterion",
    "SDPPolicies",
    "bellman",
    "evaluate_tables",
    "interpolate_release",
    "loss_weights",
    "scalarised_rewards",
    "sdp_policies",
    "simulate_returns",
    "solve",
]

Criterion = Literal["average", "discounted"]

#: Episodes simulated per block in :func:`evaluate_tables` (fixed, so results do not depend on W).
EVAL_BLOCK = 10000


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
    W = check_weights(np.atleast_2d(np.asarray(weights, float)), domain.q, normalise=True)
    if not 0.0 <= tie_break < 1.0:
        raise ValueError(f"tie_break must be in [0, 1), got {tie_break}")
    model = build_model(
        domain, storage_nodes=storage_nodes, release_nodes=release_nodes,
        inflow_nodes=inflow_nodes, storage_max=storage_max, quadrature=quadrature, kinks=kinks,
    )  # fmt: skip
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
    lo, frac = interp_weights(grid, s)
    a_lo = np.take_along_axis(tables, lo, axis=1)
    a_hi = np.take_along_axis(tables, lo + 1, axis=1)
    return a_lo + frac * (a_hi - a_lo)


def simulate_returns(
    domain: Reservoir,
    release: Callable[[np.ndarray], np.ndarray],
    n_policies: int,
    *,
    episodes: int,
    horizon: int,
    rng: np.random.Generator,
) -> np.ndarray:
    """Raw rewards ``ret[P, n, q]`` summed over ``horizon`` steps of ``P`` deterministic policies.

    ``domain`` is simulated as given (pass its evaluation twin for the evaluation protocol of
    docs/methods.md §2): ``s0 = domain.reset(episodes, rng)``, then one inflow draw ``ε[n, 1]``
    per step. Every policy sees the same ``s0`` and inflows (common random numbers).
    ``release(s)`` maps the storages ``s[P, n]`` to releases ``a[P, n]`` (the simulator clips
    them to the feasible range). Shared by the SDP and the fitted-Q evaluations, which differ
    in the policy (interpolated or nearest-node table) and in how they average ``ret``.
    """
    s = np.broadcast_to(domain.reset(episodes, rng)[None], (n_policies, episodes, 1))
    ret = np.zeros((n_policies, episodes, domain.q))
    for _ in range(horizon):
        eps = rng.normal(domain.inflow_mean, domain.inflow_std, size=(episodes, 1))
        a = release(s[..., 0])[..., None]
        s, r = domain.transition(s, a, np.broadcast_to(eps[None], s.shape))
        ret += r
    return ret


def evaluate_tables(
    domain: Reservoir,
    tables: np.ndarray,
    grid: np.ndarray,
    *,
    episodes: int = 10000,
    horizon: int = 100,
    rng: np.random.Generator,
) -> tuple[np.ndarray, np.ndarray]:
    """Per-step-average returns ``J[W, q]`` and their standard errors (docs/methods.md §2 protocol).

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

    def release(s: np.ndarray) -> np.ndarray:
        return interpolate_release(tables, grid, s)

    total = np.zeros((W, dom.q))
    total_sq = np.zeros((W, dom.q))
    for start in range(0, episodes, EVAL_BLOCK):
        n = min(EVAL_BLOCK, episodes - start)
        ret = simulate_returns(dom, release, W, episodes=n, horizon=horizon, rng=rng)
        ret /= horizon
        total += ret.sum(axis=1)
        total_sq += (ret**2).sum(axis=1)
    mean = total / episodes
    var = np.maximum(total_sq / episodes - mean**2, 0.0) * episodes / max(episodes - 1, 1)
    return mean, np.sqrt(var / episodes)


def loss_weights(weights: np.ndarray, scale: np.ndarray) -> np.ndarray:
    """The raw-unit weights ``(w ⊘ c) / Σ(w ⊘ c)`` equivalent to ``w`` on the objectives ``J ⊘ c``.

    The loss of docs/methods.md §12 is invariant to the scale of each weight row, so
    ``loss(F̂, F*, loss_weights(W, c)) == loss(F̂ ⊘ c, F* ⊘ c, W)``: the loss measured in the
    same normalised objectives the SDP weighted. With ``c ∝ 1`` (both normalisations of the
    2-objective reservoir) these are exactly ``W``.
    """
    w = np.asarray(weights, float) / np.asarray(scale, float)
    return w / w.sum(axis=1, keepdims=True)
