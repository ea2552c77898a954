"""Settings and disk cache of the SDP reference front (docs/methods.md §10).

:func:`defaults` are the settings of :func:`sdp_front`;
:func:`front_settings` resolves and validates them into the JSON-ready mapping whose
:func:`settings_key` names the cached front (``KEY.npz`` plus ``KEY.json``) in
:func:`cache_directory`.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from mopg.algorithms.sdp.model import objective_scale
from mopg.domains.reservoir import EVALUATION_S0, Reservoir
from mopg.io import write_bytes_atomically
from mopg.metrics import check_weights
from mopg.simplex import simplex_grid

__all__ = [
    "CACHED_ARRAYS",
    "CACHE_VERSION",
    "EVAL_KEYS",
    "SOLVER_KEYS",
    "WEIGHT_DIVISIONS",
    "cache_directory",
    "default_weights",
    "defaults",
    "front_settings",
    "load_cached",
    "settings_key",
    "store",
]

#: Bump when the algorithm changes in a way that changes results: old cache entries are ignored.
CACHE_VERSION = 1

#: Default simplex divisions of the weight grid per number of objectives.
WEIGHT_DIVISIONS = {2: 10, 3: 6, 4: 4}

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
    "eval_episodes": 200_000,
    "eval_horizon": 100,
    "seed": 0,
}

#: Keys of :func:`defaults` besides ``divisions`` (the arguments of :func:`sdp_front`).
SOLVER_KEYS = (
    "storage_nodes", "release_nodes", "inflow_nodes", "storage_max", "quadrature", "criterion",
    "discount", "normalisation", "tie_break", "tolerance", "max_iterations", "eval_episodes",
    "eval_horizon", "seed",
)  # fmt: skip
#: The settings that only change the evaluation, not the SDP policies.
EVAL_KEYS = ("eval_episodes", "eval_horizon", "seed")
#: The arrays of a cached front, in the order they are stored and read.
CACHED_ARRAYS = ("tables", "grid", "J", "J_se", "gain")

#: Dataclass fields of :class:`Reservoir` that do not change the SDP model or its evaluation.
_NON_PHYSICS_FIELDS = frozenset(
    {"name", "protocol", "penalty", "normalise", "horizon", "features", "s0_low", "s0_high"}
)


def defaults(q: int) -> dict[str, Any]:
    """The default settings of the ``q``-objective SDP front (every key :func:`sdp_front` takes).

    ``divisions`` is the weight grid ``simplex_grid(q, divisions)`` (2 objectives: 10, the grid
    ``0:0.1:1`` of docs/methods.md §10; 3 objectives: 6, i.e. 28 weights; the paper's reference
    had 25).
    """
    if q not in _DEFAULTS:
        raise ValueError(f"the SDP front is defined for the reservoir with q in 2, 3, 4, got {q}")
    return {"divisions": WEIGHT_DIVISIONS[q], **_DEFAULTS[q], **_COMMON_DEFAULTS}


def default_weights(q: int, divisions: int | None = None) -> np.ndarray:
    """The weight grid ``simplex_grid(q, divisions)`` (default divisions from :func:`defaults`)."""
    return simplex_grid(q, int(divisions if divisions is not None else defaults(q)["divisions"]))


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


def _resolve_options(domain: Reservoir, given: Mapping[str, Any]) -> dict[str, Any]:
    """Fill ``None`` settings from :func:`defaults` and validate / coerce them."""
    base = defaults(domain.q)
    opts = {k: (base[k] if given.get(k) is None else given[k]) for k in SOLVER_KEYS}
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
    unknown = sorted(set(settings) - set(SOLVER_KEYS))
    if unknown:
        raise ValueError(
            f"unknown SDP setting(s) {', '.join(unknown)}; valid: {', '.join(SOLVER_KEYS)}"
        )
    if weights is not None and divisions is not None:
        raise ValueError("give either weights or divisions, not both")
    opts = _resolve_options(domain, settings)
    W = check_weights(
        np.atleast_2d(default_weights(domain.q, divisions) if weights is None else weights),
        domain.q,
        normalise=True,
    )
    return _settings(domain, W, opts)


def load_cached(directory: Path, key: str, settings: Mapping[str, Any]) -> dict | None:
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
        if any(k not in arrays for k in CACHED_ARRAYS):
            return None
    except (OSError, ValueError, KeyError, EOFError):
        return None
    return {"info": info, **arrays}


def store(directory: Path, key: str, settings: Mapping[str, Any], arrays: dict, info: dict) -> None:
    """Write ``key.npz`` (arrays) then ``key.json`` (settings and info), each atomically."""
    write_bytes_atomically(directory / f"{key}.npz", lambda fh: np.savez(fh, **arrays))
    text = json.dumps({"key": key, "settings": settings, **info}, indent=2, allow_nan=False)
    write_bytes_atomically(directory / f"{key}.json", text.encode("utf-8"))
