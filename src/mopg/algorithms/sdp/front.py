"""The SDP reference front of the reservoir: solved, evaluated and cached (docs/methods.md §10)."""

from __future__ import annotations

import os
import time
import warnings

import numpy as np
from numpy.typing import ArrayLike

from mopg.algorithms.sdp.cache import (
    CACHED_ARRAYS,
    EVAL_KEYS,
    SOLVER_KEYS,
    cache_directory,
    front_settings,
    load_cached,
    settings_key,
    store,
)
from mopg.algorithms.sdp.model import Normalisation, Quadrature, objective_scale
from mopg.algorithms.sdp.solver import Criterion, evaluate_tables, loss_weights, sdp_policies
from mopg.domains.reservoir import Reservoir
from mopg.results import Result

__all__ = ["reference_front", "sdp_front"]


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
    eval_episodes: int = 200_000,
    eval_horizon: int = 100,
    seed: int = 0,
    cache: bool = True,
    cache_dir: str | os.PathLike[str] | None = None,
) -> Result:
    """The SDP reference front (docs/methods.md §10): one policy per weight, then simulated.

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
    opts = {k: settings[k] for k in SOLVER_KEYS}
    W = np.asarray(settings["weights"], float)
    key = settings_key(settings)
    directory = cache_directory(cache_dir)

    hit = load_cached(directory, key, settings) if cache else None
    if hit is not None:
        tables, grid, J, J_se, gain = (hit[k] for k in CACHED_ARRAYS)
        info = hit["info"]
        iterations, converged = int(info["iterations"]), bool(info["converged"])
        compute_seconds = float(info["compute_seconds"])
    else:
        pol = sdp_policies(domain, W, **{k: opts[k] for k in SOLVER_KEYS if k not in EVAL_KEYS})
        J, J_se = evaluate_tables(
            domain, pol.tables, pol.grid, episodes=opts["eval_episodes"],
            horizon=opts["eval_horizon"], rng=np.random.default_rng(opts["seed"]),
        )  # fmt: skip
        tables, grid, gain = pol.tables, pol.grid, pol.gain
        iterations, converged = pol.iterations, pol.converged
        compute_seconds = time.perf_counter() - t0
        if cache:
            try:
                store(
                    directory, key, settings,
                    dict(zip(CACHED_ARRAYS, (tables, grid, J, J_se, gain), strict=True)),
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
