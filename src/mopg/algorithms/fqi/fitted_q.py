"""FQI and MOFQI: their options, the inputs of one run, the Q-iteration, and the configuration.

See :mod:`mopg.algorithms.fqi`.
"""

from __future__ import annotations

import time
from collections.abc import Mapping
from typing import TYPE_CHECKING, Any, Literal, TypedDict

import numpy as np

from mopg.algorithms._extra_trees import _map
from mopg.algorithms.fqi.data import collect
from mopg.algorithms.fqi.evaluation import evaluate_tables
from mopg.algorithms.fqi.forest import (
    Regressor,
    _CandidateRows,
    _fit,
    _Forest,
    _Groups,
    _predict,
    _q_iteration_compiled,
    _RunData,
    _TreeOptions,
)
from mopg.algorithms.fqi.grids import (
    _check_release_grid,
    make_storage_grid,
)
from mopg.algorithms.sdp import Normalisation, objective_scale
from mopg.domains.reservoir import Reservoir
from mopg.metrics import check_weights
from mopg.results import Result

if TYPE_CHECKING:
    from typing_extensions import Unpack

TupleWeights = Literal["random", "grid"]


class FittedQOptions(TypedDict, total=False):
    """The keyword options :func:`fqi` and :func:`mofqi` share (defaults: :data:`OPTION_DEFAULTS`).

    ``n_estimators``, ``min_samples_leaf`` and ``max_features`` configure the Extra-Trees
    regressor, ``gamma`` is the discount of the Q-iteration, ``horizon`` the length of the
    data-collection episodes, ``normalisation`` the reward scale (module docstring),
    ``storage_grid`` the storages the greedy releases are tabulated on (``None``:
    :func:`make_storage_grid`), ``eval_episodes`` the number of evaluation episodes and
    ``n_jobs`` the threads of every fit and prediction.
    """

    n_estimators: int
    min_samples_leaf: int
    max_features: float
    gamma: float
    horizon: int
    normalisation: Normalisation
    storage_grid: np.ndarray | None
    eval_episodes: int
    n_jobs: int
    regressor: Regressor
    regrow_period: int


#: Defaults of the :class:`FittedQOptions` of :func:`fqi` and :func:`mofqi`.
OPTION_DEFAULTS: FittedQOptions = {
    "n_estimators": 50,
    "min_samples_leaf": 50,
    "max_features": 1.0,
    "gamma": 0.99,
    "horizon": 10,
    "normalisation": "box",
    "storage_grid": None,
    "eval_episodes": 10_000,
    "n_jobs": 2,
    "regressor": "sklearn",
    "regrow_period": 1,
}


def _streams(rng: np.random.Generator) -> tuple[np.random.Generator, ...]:
    """Data, fitting and evaluation generators (independent, derived once from ``rng``).

    With the same seed, FQI and MOFQI see the same transitions and the same evaluation draws.
    """
    return tuple(np.random.default_rng(int(x)) for x in rng.integers(2**63 - 1, size=3))


def _prepare(
    domain: Reservoir,
    algorithm: str,
    *,
    weights: Any,
    n_samples: int,
    release_grid: np.ndarray,
    rng: np.random.Generator,
    options: Mapping[str, Any],
    **sizes: int,
) -> _RunData:
    """Validate the inputs of :func:`fqi` / :func:`mofqi` and collect their transitions."""
    unknown = sorted(set(options) - set(OPTION_DEFAULTS))
    if unknown:
        raise TypeError(f"{algorithm}() got unexpected keyword argument(s): {', '.join(unknown)}")
    o: dict[str, Any] = {**OPTION_DEFAULTS, **options}
    if not isinstance(domain, Reservoir):
        raise ValueError(f"FQI/MOFQI run on the reservoir (damQ) only, got {type(domain).__name__}")
    checked = {"n_samples": n_samples, **sizes}
    for k in (
        "horizon",
        "n_estimators",
        "min_samples_leaf",
        "eval_episodes",
        "n_jobs",
        "regrow_period",
    ):
        checked[k] = o[k]
    for k, v in checked.items():
        if int(v) < 1:
            raise ValueError(f"{k} must be >= 1, got {v}")
    if not 0.0 < float(o["max_features"]) <= 1.0:
        raise ValueError(f"max_features must be in (0, 1], got {o['max_features']}")
    if o["regressor"] not in ("sklearn", "compiled"):
        raise ValueError(f"unknown regressor {o['regressor']!r}; expected 'sklearn' or 'compiled'")
    if int(o["regrow_period"]) > 1 and o["regressor"] != "compiled":
        raise ValueError(
            "regrow_period > 1 needs regressor='compiled' (it keeps tree structures); "
            "with regressor=sklearn set regrow_period=1"
        )
    W = check_weights(weights, domain.q)
    grid = _check_release_grid(release_grid)
    scale = objective_scale(domain, o["normalisation"])
    sgrid = o["storage_grid"]
    sgrid = make_storage_grid() if sgrid is None else np.asarray(sgrid, float)
    data_rng, fit_rng, eval_rng = _streams(rng)
    data = collect(
        domain, n_samples=n_samples, horizon=o["horizon"], release_grid=grid, rng=data_rng
    )
    trees = _TreeOptions(
        int(o["n_estimators"]),
        int(o["min_samples_leaf"]),
        float(o["max_features"]),
        int(o["n_jobs"]),
        o["regressor"],
        int(o["regrow_period"]),
    )
    return _RunData(
        W, grid, sgrid, scale, data, trees, o["gamma"], int(o["eval_episodes"]), fit_rng, eval_rng
    )


def _q_iteration(
    domain: Reservoir,
    batch: _RunData,
    X: np.ndarray,
    r_w: np.ndarray,
    next_rows: _CandidateRows,
    seeds: list[int],
    *,
    threads: int,
    dedupe: bool,
) -> _Forest:
    """The last of ``len(seeds)`` forests ``Q_k`` fitted on ``r_w + γ max_a' Q_{k−1}(s', a')``.

    ``X`` are the regressor inputs of the tuples (float32), ``next_rows`` the candidate pairs of
    their next states (built once: they are the same at every iteration) and ``seeds[k]`` the
    ``random_state`` of fit ``k``; ``threads`` threads fit and predict.
    """
    forest = None
    for seed in seeds:
        y = r_w.copy()
        if forest is not None:
            q = _predict(forest, next_rows.X, batch.trees.n_jobs, dedupe=dedupe, threads=threads)
            q_next, _ = next_rows.best(q)
            y += batch.gamma * q_next
        forest = _fit(X, y, batch.trees, seed, threads)
    assert forest is not None
    return forest


def _draw_seeds(rng: np.random.Generator, n: int) -> list[int]:
    """``n`` fit seeds, drawn one at a time from ``rng`` (one draw per Q-iteration fit)."""
    return [int(rng.integers(2**31 - 1)) for _ in range(n)]


def _result(
    domain: Reservoir,
    algorithm: str,
    batch: _RunData,
    tables: np.ndarray,
    *,
    iterations: int,
    n_samples: int,
    t0: float,
    **extra: Any,
) -> Result:
    """Evaluate the release ``tables`` and wrap them in the :class:`Result` of a run."""
    J = evaluate_tables(
        domain, batch.storage_grid, tables, episodes=batch.eval_episodes, rng=batch.eval_rng
    )
    return Result(
        algorithm=algorithm,
        theta=tables,
        J=J,
        iterations=int(iterations),
        samples=int(n_samples),
        wall_seconds=time.perf_counter() - t0,
        extra={
            "weights": batch.weights,
            "storage_grid": batch.storage_grid,
            "release_grid": batch.release_grid,
            "gamma": float(batch.gamma),
            **extra,
            "theta": "greedy release at each storage of extra['storage_grid']",
        },
    )


def fqi(
    domain: Reservoir,
    *,
    weights: np.ndarray,
    n_samples: int,
    n_iterations: int,
    release_grid: np.ndarray,
    rng: np.random.Generator,
    **options: Unpack[FittedQOptions],
) -> Result:
    """Tree-based FQI, one independent run per weight row of ``weights[P, q]`` (module docstring).

    ``options`` are the :class:`FittedQOptions` (defaults :data:`OPTION_DEFAULTS`). Returns a
    :class:`Result` with ``theta[P, G]`` the greedy release on ``storage_grid[G]``, ``J[P, q]``
    the evaluated returns, ``samples = n_samples`` and ``iterations`` the number of Extra-Trees
    fits (``P · n_iterations``); ``extra`` holds the weights and the grids.
    """
    t0 = time.perf_counter()
    b = _prepare(
        domain, "fqi", weights=weights, n_samples=n_samples, release_grid=release_grid, rng=rng,
        options=options, n_iterations=n_iterations,
    )  # fmt: skip
    X = np.column_stack([b.data.s, b.data.a]).astype(np.float32)
    r_norm = b.data.r / b.scale
    P = b.weights.shape[0]
    seeds = _draw_seeds(b.fit_rng, P * int(n_iterations))  # weight by weight, as run in turn
    workers = max(1, min(b.trees.n_jobs, P))
    threads = max(1, b.trees.n_jobs // workers)
    compiled = b.trees.regressor == "compiled"
    if compiled:
        next_groups = _Groups.build(domain, b.data.s_next, b.release_grid)
        grid_groups = _Groups.build(domain, b.storage_grid, b.release_grid)
    else:
        next_rows = _CandidateRows.build(domain, b.data.s_next, b.release_grid)
        grid_rows = _CandidateRows.build(domain, b.storage_grid, b.release_grid)

    def table(p: int) -> np.ndarray:
        """Weight ``p``'s Q-iteration (its own, independent fits) and greedy release table."""
        its = seeds[p * int(n_iterations) : (p + 1) * int(n_iterations)]
        if compiled:
            f = _q_iteration_compiled(
                b, X, r_norm @ b.weights[p], next_groups, its, threads=threads
            )
            return grid_groups.greedy(f, threads)
        forest = _q_iteration(
            domain, b, X, r_norm @ b.weights[p], next_rows, its, threads=threads, dedupe=True
        )
        q = _predict(forest, grid_rows.X, b.trees.n_jobs, dedupe=True, threads=threads)
        return grid_rows.best(q)[1]

    tables = np.stack(_map(table, list(range(P)), workers))  # weights side by side
    return _result(
        domain, "fqi", b, tables, iterations=P * n_iterations, n_samples=n_samples, t0=t0,
    )  # fmt: skip


def mofqi(
    domain: Reservoir,
    *,
    weights: np.ndarray,
    n_samples: int,
    n_tuples: int,
    n_iterations: int,
    release_grid: np.ndarray,
    tuple_weights: TupleWeights = "random",
    rng: np.random.Generator,
    **options: Unpack[FittedQOptions],
) -> Result:
    """MOFQI: one Extra-Trees ``Q(s, a, w)`` fitted on ``n_tuples`` (sample, weight) pairs.

    The greedy policy of each evaluation weight ``weights[p]`` is read from the same regressor.
    ``iterations`` = ``n_iterations`` (one fit each); ``options`` and the other fields as
    :func:`fqi`.
    """
    t0 = time.perf_counter()
    if tuple_weights not in ("random", "grid"):
        raise ValueError(f"unknown tuple_weights {tuple_weights!r}; expected 'random' or 'grid'")
    b = _prepare(
        domain, "mofqi", weights=weights, n_samples=n_samples, release_grid=release_grid, rng=rng,
        options=options, n_tuples=n_tuples, n_iterations=n_iterations,
    )  # fmt: skip
    W, sgrid = b.weights, b.storage_grid
    i = np.arange(int(n_tuples)) % len(b.data)
    if tuple_weights == "random":
        Wt = b.fit_rng.dirichlet(np.ones(domain.q), size=int(n_tuples))
    else:
        Wt = W[np.arange(int(n_tuples)) % W.shape[0]]
    X = np.column_stack([b.data.s[i], b.data.a[i], Wt]).astype(np.float32)
    r_w = np.einsum("nq,nq->n", b.data.r[i] / b.scale, Wt)
    seeds = _draw_seeds(b.fit_rng, int(n_iterations))
    threads = b.trees.n_jobs
    S = np.tile(sgrid, W.shape[0])
    Wrep = np.repeat(W, sgrid.size, axis=0)
    if b.trees.regressor == "compiled":
        groups = _Groups.build(domain, b.data.s_next[i], b.release_grid, Wt, sort=True)
        cforest = _q_iteration_compiled(b, X, r_w, groups, seeds, threads=threads)
        del groups
        grid_groups = _Groups.build(domain, S, b.release_grid, Wrep)
        tables = grid_groups.greedy(cforest, threads).reshape(W.shape[0], sgrid.size)
    else:
        next_rows = _CandidateRows.build(domain, b.data.s_next[i], b.release_grid, Wt, sort=True)
        forest = _q_iteration(domain, b, X, r_w, next_rows, seeds, threads=threads, dedupe=False)
        del next_rows
        grid_rows = _CandidateRows.build(domain, S, b.release_grid, Wrep)
        q = _predict(forest, grid_rows.X, b.trees.n_jobs, threads=threads)
        tables = grid_rows.best(q)[1].reshape(W.shape[0], sgrid.size)
    return _result(
        domain, "mofqi", b, tables, iterations=n_iterations, n_samples=n_samples, t0=t0,
        n_tuples=int(n_tuples),
    )  # fmt: skip


# --------------------------------------------------------------------------------------------
# configuration (docs/methods.md §11; every size is a key, so `--set` changes it)
# --------------------------------------------------------------------------------------------
