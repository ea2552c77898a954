"""Data collection of the fitted-Q baselines: transitions of the reservoir's learning physics.

See :mod:`mopg.algorithms.fqi` ("Data").
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mopg.algorithms.fqi.grids import _candidates, _check_release_grid
from mopg.domains.reservoir import Reservoir


@dataclass(frozen=True)
class Transitions:
    """A batch of ``n`` transitions: storages ``s[n]``, releases ``a[n]``, raw rewards
    ``r[n, q]``, next storages ``s_next[n]`` (the chosen release is admissible, so applied)."""

    s: np.ndarray
    a: np.ndarray
    r: np.ndarray
    s_next: np.ndarray

    def __len__(self) -> int:
        return self.s.shape[0]


def collect_from_draws(
    domain: Reservoir, s0: np.ndarray, u: np.ndarray, eps: np.ndarray, release_grid: np.ndarray
) -> Transitions:
    """Episodes side by side from given draws: ``s0[E]``, uniforms ``u[E, H]``, inflows ``eps[E, H]``.

    At step ``t`` of episode ``e`` the release is candidate number ``⌊u[e,t]·n⌋`` of the ``n``
    candidates ``A(s)`` (uniform over them, see :func:`_candidates`) and the step is
    ``domain.transition``. Rows are episode-major: row ``e·H + t``.
    """
    grid = _check_release_grid(release_grid)
    E, H = u.shape
    s = np.asarray(s0, dtype=float).reshape(E)
    S = np.empty((E, H))
    A = np.empty((E, H))
    R = np.empty((E, H, domain.q))
    S2 = np.empty((E, H))
    for t in range(H):
        values, n = _candidates(domain, s, grid)
        k = np.minimum(np.floor(u[:, t] * n).astype(np.int64), n - 1)
        a = values[np.arange(E), k]
        s_next, r = domain.transition(s[:, None], a[:, None], eps[:, t, None])
        S[:, t], A[:, t], R[:, t], S2[:, t] = s, a, r, s_next[:, 0]
        s = s_next[:, 0]
    return Transitions(S.reshape(-1), A.reshape(-1), R.reshape(E * H, -1), S2.reshape(-1))


def collect(
    domain: Reservoir,
    *,
    n_samples: int,
    horizon: int,
    release_grid: np.ndarray,
    rng: np.random.Generator,
) -> Transitions:
    """``n_samples`` transitions of the learning physics (``s0 ~ U(0, 160)``, no penalty, raw).

    Draws, in this order, ``s0[E]``, ``u[E, H]`` and ``eps[E, H]`` for ``E = ⌈n_samples/H⌉``
    episodes, runs :func:`collect_from_draws` and keeps the first ``n_samples`` rows.
    """
    if n_samples < 1 or horizon < 1:
        raise ValueError(f"n_samples and horizon must be >= 1, got {n_samples} and {horizon}")
    learn = domain.learning(penalty="none", normalise=False, horizon=int(horizon))
    E = -(-int(n_samples) // int(horizon))
    s0 = learn.reset(E, rng)[:, 0]
    u = rng.random((E, horizon))
    eps = rng.normal(learn.inflow_mean, learn.inflow_std, size=(E, horizon))
    data = collect_from_draws(learn, s0, u, eps, release_grid)
    n = int(n_samples)
    return Transitions(data.s[:n], data.a[:n], data.r[:n], data.s_next[:n])
