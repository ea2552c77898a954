"""Evaluation of the fitted-Q baselines: greedy releases and the simulated returns of release tables.

See :mod:`mopg.algorithms.fqi` ("Policies and evaluation").
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from mopg.algorithms.fqi.forest import _CandidateRows
from mopg.algorithms.sdp import simulate_returns
from mopg.domains.reservoir import Reservoir


def greedy(
    domain: Reservoir,
    q_fn: Callable[[np.ndarray], np.ndarray],
    s: np.ndarray,
    release_grid: np.ndarray,
    extra: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """``(max_a Q(s, a), argmax_a Q(s, a))`` over the candidate releases ``A(s)`` of each ``s[m]``.

    ``q_fn`` maps regressor inputs ``X[k, 2 + e]`` (storage, release, then the ``extra[m, e]``
    columns of the state's row, e.g. MOFQI's weights) to values ``Q[k]``; only the candidate pairs
    are predicted. Ties go to the smallest release. Returns values ``[m]`` and releases ``[m]``.
    """
    rows = _CandidateRows.build(domain, s, release_grid, extra, dtype=np.float64)
    return rows.best(q_fn(rows.X))


def evaluate_tables(
    domain: Reservoir,
    storage_grid: np.ndarray,
    releases: np.ndarray,
    *,
    episodes: int,
    rng: np.random.Generator,
) -> np.ndarray:
    """Per-step average raw returns ``J[P, q]`` of ``P`` tabulated policies ``releases[P, G]``.

    The evaluation twin of ``domain`` (docs/methods.md §2) runs ``episodes`` episodes of its 100
    steps for every policy at once, with common random numbers (the same ``s0[N]`` and inflows
    ``ε[N]`` per step for all ``P`` policies; the simulation is
    :func:`mopg.algorithms.sdp.simulate_returns`, shared with the SDP evaluation). The release at
    storage ``s`` is the table's value at the nearest grid storage.
    """
    ev = domain.evaluation()
    releases = np.asarray(releases, dtype=float)
    P, G = releases.shape
    step = float(storage_grid[1] - storage_grid[0])
    pidx = np.arange(P)[:, None]

    def release(s: np.ndarray) -> np.ndarray:
        return releases[pidx, np.clip(np.rint(s / step).astype(np.int64), 0, G - 1)]

    R = simulate_returns(ev, release, P, episodes=int(episodes), horizon=ev.horizon, rng=rng)
    return R.mean(axis=1) / ev.horizon
