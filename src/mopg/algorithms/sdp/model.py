"""The discretised reservoir of the SDP reference front (docs/methods.md §10).

Grids, the inflow quadrature and the post-decision model (:class:`SDPModel`) built from the
simulator's own :meth:`Reservoir.transition`; see :mod:`mopg.algorithms.sdp` for the method.
"""

from __future__ import annotations

import dataclasses
from typing import Literal

import numpy as np
import scipy.sparse as sp
from scipy.special import ndtri

from mopg.domains.reservoir import NORMALISATION, Reservoir

__all__ = [
    "Normalisation",
    "Quadrature",
    "SDPModel",
    "build_model",
    "inflow_quadrature",
    "interp_weights",
    "kink_releases",
    "objective_scale",
    "post_release_grid",
    "storage_grid",
]

Normalisation = Literal["box", "reference", "none"]
Quadrature = Literal["equiprobable", "gauss-hermite"]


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


def interp_weights(grid: np.ndarray, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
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
    lo, frac = interp_weights(grid, s_next[..., 0])  # (K, E)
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
