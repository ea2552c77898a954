"""Checks that keep a run from failing late or silently: its sizes before it starts
(:func:`check_budget`: the weight and preference grids it generates, its episode batches, against
a cap on the grid points and the machine's memory), each estimate's size before its rollout and
its finiteness after it (:func:`guarded`: a diverging LQG policy stops with the unstable-gain
error of docs/methods.md §1), each with a one-line error."""

from __future__ import annotations

import math
import os
from pathlib import Path
from typing import Any

import numpy as np

from mopg.simulator import StabilityCheck


class BudgetError(ValueError):
    """A run or an evaluation that needs more memory than the machine has."""


class DivergenceError(ArithmeticError):
    """Estimates that became non-finite: the policy diverged."""


def memory_limit() -> int | None:
    """Bytes of memory this machine has (physical memory, or a smaller cgroup limit); ``None``
    when unknown."""
    total: int | None = None
    try:
        total = int(os.sysconf("SC_PAGE_SIZE")) * int(os.sysconf("SC_PHYS_PAGES"))
    except (ValueError, OSError, AttributeError):
        pass
    for name in ("/sys/fs/cgroup/memory.max", "/sys/fs/cgroup/memory/memory.limit_in_bytes"):
        try:
            text = Path(name).read_text().strip()
        except OSError:
            continue
        if text.isdigit() and (total is None or int(text) < total):
            total = int(text)
    return total


def rollout_bytes(
    policies: int,
    episodes: int,
    *,
    n_obj: int,
    dim: int,
    hessian: bool = False,
    contributions: bool = False,
) -> int:
    """A lower bound of the memory one batched rollout (``mopg.estimators.rollout``) holds at
    once: for each of the ``policies × episodes`` episodes, ``8·2·(q + d)`` bytes (returns and
    states, score sum and per-step score), ``8·2·d²`` more with the Hessian estimator (its sum
    and per-step term) and ``8·q·d`` with per-episode gradient terms."""
    per = (
        2 * (n_obj + dim)
        + (2 * dim * dim if hessian else 0)
        + (n_obj * dim if contributions else 0)
    )
    return 8 * int(policies) * int(episodes) * per


def _size(n: float) -> str:
    if n >= 1024**6:  # an integer of any size: no float needed
        return f"{_count(int(n) // 1024**5)} PiB"
    for unit in ("B", "KiB", "MiB", "GiB", "TiB", "PiB"):
        if n < 1024 or unit == "PiB":
            return f"{n:.1f} {unit}" if unit != "B" else f"{int(n)} B"
        n /= 1024
    raise AssertionError  # pragma: no cover


def _count(n: int) -> str:
    """A non-negative integer of any size as ``1.2e+27`` (through its logarithm when no float
    holds it)."""
    if n.bit_length() < 1000:
        return f"{float(n):.1e}"
    exponent = math.floor(math.log10(n))
    return f"{10 ** (math.log10(n) - exponent):.1f}e+{exponent}"


def check_memory(nbytes: int, what: str, *, hint: str = "use fewer episodes") -> None:
    """Raise :class:`BudgetError` when ``nbytes`` exceed :func:`memory_limit`; the error ends
    with ``hint``."""
    limit = memory_limit()
    if limit is not None and nbytes > limit:
        raise BudgetError(
            f"{what} needs at least {_size(nbytes)} of memory, more than this machine has "
            f"({_size(limit)}); {hint}"
        )


#: At most this many points in a weight or preference grid of one run (:func:`check_budget`):
#: ten million are minutes of work for the cheapest algorithm (the exact weighted sum of lqg2
#: takes 29 s for a million weights on the 2-core machine, 2026-12-20).
MAX_GRID_POINTS = 10**7
#: Episodes per block of the SDP's evaluation (``mopg.algorithms.sdp.EVAL_BLOCK``, not imported:
#: scipy.sparse).
_SDP_EVAL_BLOCK = 10_000


def grid_points(q: int, divisions: int) -> int:
    """Points of ``simplex_grid(q, divisions)``: ``C(divisions + q − 1, q − 1)``, an exact Python
    integer of any size."""
    return math.comb(int(divisions) + int(q) - 1, int(q) - 1)


def grid_bytes(q: int, points: int) -> int:
    """A lower bound of the memory ``simplex_grid`` holds for ``points`` points in ``R^q``: the
    grid's ``q`` floats per point and the integer compositions it is built from (a tuple of
    ``q`` integers and its list slot, at least ``q + 1`` machine words)."""
    return 8 * int(points) * (2 * int(q) + 1)


def _int(cfg: Any, key: str) -> int | None:
    n = getattr(cfg, key, None)
    return n if isinstance(n, int) and not isinstance(n, bool) else None


def _grids(domain: Any, cfg: Any, algorithm: str) -> list[tuple[str, int, int, str]]:
    """The grids a run generates, one per config field that sets the size of a
    ``simplex_grid(q, ·)``: ``(what, points, bytes per point besides the grid's own, hint)``,
    ``what`` the grid with the values it is made of (``divisions=100 makes a weight grid``)."""
    q = int(domain.n_obj)
    if algorithm in ("ws", "sdp", "fqi", "mofqi"):
        key = "weight_divisions" if algorithm in ("fqi", "mofqi") else "divisions"
        if algorithm == "ws":  # a diagonal gain and the exact J per weight
            extra = 8 * 2 * q
        elif algorithm == "sdp":  # the Q-values of a sweep over (storage, candidate
            # post-release storages), then one evaluation block's returns and storages
            episodes = min(cfg.eval_episodes, _SDP_EVAL_BLOCK)
            extra = 8 * cfg.storage_nodes * (cfg.release_nodes + 1) + 8 * episodes * (q + 1)
        else:  # a greedy release table on the storage grid, then every weight's policy
            # evaluated at once: the returns and storages of eval_episodes episodes
            table = int(cfg.storage_max / cfg.storage_step) + 1
            extra = 8 * table + 8 * cfg.eval_episodes * (q + 1)
        value = getattr(cfg, key)
        return [(f"{key}={value} makes a weight grid", grid_points(q, value), extra,
                 f"use a smaller {key}")]  # fmt: skip
    if algorithm == "ra":  # a chain per preference, all estimated in one batch
        episodes = _int(cfg, "episodes")
        extra = 0 if episodes is None else rollout_bytes(1, episodes, n_obj=q, dim=1)
        if getattr(cfg, "weights", None) is not None:  # explicit rows: no grid is built
            return []
        return [(f"directions={cfg.directions} makes a preference grid",
                 grid_points(q, cfg.directions), extra, "use fewer directions")]  # fmt: skip
    if algorithm == "pmga":  # the integration nodes: each a policy, its returns and gradients
        per = 8 * (int(domain.n_obj) + 1) * 16
        return [(f"n_points={cfg.n_points} makes the integration nodes", int(cfg.n_points),
                 per, "use a smaller n_points")]  # fmt: skip
    if algorithm == "pfa" and cfg.correction == "weighted":
        # the walk never builds the grid: it visits at most max_points of its weights, and
        # keeps each point's weight and returns
        what = f"divisions={cfg.divisions} with max_points={cfg.max_points} makes a weighted walk"
        points = min(grid_points(q, cfg.divisions), cfg.max_points)
        return [(what, points, 8 * q, "use a smaller divisions or max_points")]
    return []


def check_budget(domain: Any, cfg: Any, algorithm: str) -> None:
    """Refuse, before it starts, a run whose sizes cannot fit: a weight or preference grid
    (``divisions`` of ws, sdp and pfa's weighted correction, ``directions`` of ra,
    ``weight_divisions`` of fqi and mofqi) of more than :data:`MAX_GRID_POINTS` points or of more
    memory than the machine has (:func:`grid_bytes` plus what the algorithm holds per point),
    one policy's gradient estimate (``episodes``) or evaluation (``eval_episodes``) and a
    rollout's steps (``horizon``, ``domain.horizon``) that cannot fit in memory. Each refusal
    is a one-line :class:`BudgetError` naming the key; the grid sizes are exact integers
    (:func:`grid_points`), so no size can overflow."""
    for key, what in (("episodes", "a gradient estimate"), ("eval_episodes", "an evaluation")):
        n = _int(cfg, key)
        if n is not None:
            check_memory(rollout_bytes(1, n, n_obj=domain.n_obj, dim=1), f"{what} of {key}={n}")
    for key, n in (("horizon", _int(cfg, "horizon")), ("domain.horizon", _int(domain, "horizon"))):
        if n is not None:  # a rollout's per-step discounts and indices, 16 bytes a step
            check_memory(16 * n, f"a rollout of {key}={n}", hint="use a shorter horizon")
    for what, points, extra, hint in _grids(domain, cfg, algorithm):
        if points > MAX_GRID_POINTS:
            raise BudgetError(
                f"{what} of {_count(points)} points on {domain.name} "
                f"(at most {MAX_GRID_POINTS:.0e}); {hint}"
            )
        nbytes = grid_bytes(domain.n_obj, points) + points * extra
        check_memory(nbytes, f"{what} of {points} points on {domain.name}, which", hint=hint)


def check_estimate(domain: Any, theta: np.ndarray, structure: str, est: Any) -> None:
    """Raise a one-line error when an estimate holds nan or inf: the unstable-gain error when the
    domain can tell (the LQG's ``check_stable``, docs/methods.md §1), else :class:`DivergenceError`."""
    arrays = [
        a for a in (est.J, getattr(est, "DJ", None), getattr(est, "HJ", None)) if a is not None
    ]
    if all(np.isfinite(a).all() for a in arrays):
        return
    theta = np.atleast_2d(np.asarray(theta, dtype=float))
    if isinstance(domain, StabilityCheck) and structure in ("diagonal", "full"):
        domain.check_stable(domain.gain(theta, structure))
    bad = [p for p in range(len(theta)) if not all(np.isfinite(a[p]).all() for a in arrays)]
    row = ", ".join(f"{v:.6g}" for v in theta[bad[0] if bad else 0])
    raise DivergenceError(
        f"the estimates became non-finite (nan or inf) at theta = [{row}]: the policy diverged; "
        "lower alpha or start from another theta0"
    )


class _GuardedOracle:
    """An oracle whose every call is checked: memory before a sampled rollout, finiteness after."""

    def __init__(self, oracle: Any, domain: Any, structure: str) -> None:
        self._oracle, self._domain, self._structure = oracle, domain, structure
        self._started = False

    def __getattr__(self, name: str) -> Any:
        if name.startswith("_"):
            raise AttributeError(name)
        value = getattr(self._oracle, name)
        if name == "replace":  # a copy with other options is guarded too

            def replace(**changes: Any) -> _GuardedOracle:
                return _GuardedOracle(value(**changes), self._domain, self._structure)

            return replace
        return value

    def _controllers(self, theta: np.ndarray) -> np.ndarray:
        """The controllers' parameters of ``theta``: the hyper-policies' means with parameter
        exploration (:meth:`mopg.pgpe.PGPEOracle.controller`), else ``theta`` itself."""
        controller = getattr(self._oracle, "controller", None)  # the oracle's, not a domain hook
        return np.atleast_2d(theta) if controller is None else controller(theta)

    def __call__(
        self, theta: np.ndarray, *, order: int = 1, rng: np.random.Generator | None = None
    ) -> Any:
        episodes = getattr(self._oracle, "episodes", None)
        if not self._started:  # the start of a sampled LQG run: refuse an unstable gain
            self._started = True
            if isinstance(episodes, int) and isinstance(self._domain, StabilityCheck):
                gains = self._domain.gain(self._controllers(theta), self._structure)
                self._domain.check_stable(gains)
        if isinstance(episodes, int):
            P = len(np.atleast_2d(theta))
            nbytes = rollout_bytes(
                P, episodes, n_obj=self._oracle.n_obj, dim=self._oracle.dim, hessian=order >= 2,
                contributions=order >= 1 and bool(getattr(self._oracle, "contributions", False)),
            )  # fmt: skip
            check_memory(nbytes, f"an estimate of {P} policies × {episodes} episodes")
        with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
            est = self._oracle(theta, order=order, rng=rng)
        check_estimate(self._domain, self._controllers(theta), self._structure, est)
        return est


def guarded(oracle: Any, domain: Any, structure: str) -> _GuardedOracle:
    """``oracle`` with every call checked: memory before a sampled rollout, finiteness after
    (:func:`check_estimate`); the numbers are those of the bare oracle."""
    return _GuardedOracle(oracle, domain, structure)
