"""Checks that keep a run from failing late or silently: its memory budget before it starts
(:func:`check_budget`), each estimate's size before its rollout and its finiteness after it
(:func:`guarded`: a diverging LQG policy stops with the unstable-gain error of docs/methods.md
§1), each with a one-line error."""

from __future__ import annotations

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
    for unit in ("B", "KiB", "MiB", "GiB", "TiB", "PiB"):
        if n < 1024 or unit == "PiB":
            return f"{n:.1f} {unit}" if unit != "B" else f"{int(n)} B"
        n /= 1024
    raise AssertionError  # pragma: no cover


def check_memory(nbytes: int, what: str) -> None:
    """Raise :class:`BudgetError` when ``nbytes`` exceed :func:`memory_limit`."""
    limit = memory_limit()
    if limit is not None and nbytes > limit:
        raise BudgetError(
            f"{what} needs at least {_size(nbytes)} of memory, more than this machine has "
            f"({_size(limit)}); use fewer episodes"
        )


def check_budget(domain: Any, cfg: Any) -> None:
    """Refuse, before it starts, a run whose sampling protocol cannot fit in memory: one policy's
    gradient estimate (``episodes``) or evaluation (``eval_episodes``)."""
    for key, what in (("episodes", "a gradient estimate"), ("eval_episodes", "an evaluation")):
        n = getattr(cfg, key, None)
        if isinstance(n, int) and not isinstance(n, bool):
            check_memory(rollout_bytes(1, n, n_obj=domain.n_obj, dim=1), f"{what} of {key}={n}")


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

    def __call__(
        self, theta: np.ndarray, *, order: int = 1, rng: np.random.Generator | None = None
    ) -> Any:
        episodes = getattr(self._oracle, "episodes", None)
        if not self._started:  # the start of a sampled LQG run: refuse an unstable gain
            self._started = True
            if isinstance(episodes, int) and isinstance(self._domain, StabilityCheck):
                self._domain.check_stable(self._domain.gain(np.atleast_2d(theta), self._structure))
        if isinstance(episodes, int):
            P = len(np.atleast_2d(theta))
            nbytes = rollout_bytes(
                P, episodes, n_obj=self._oracle.n_obj, dim=self._oracle.dim, hessian=order >= 2,
                contributions=order >= 1 and bool(getattr(self._oracle, "contributions", False)),
            )  # fmt: skip
            check_memory(nbytes, f"an estimate of {P} policies × {episodes} episodes")
        with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
            est = self._oracle(theta, order=order, rng=rng)
        check_estimate(self._domain, theta, self._structure, est)
        return est


def guarded(oracle: Any, domain: Any, structure: str) -> _GuardedOracle:
    """``oracle`` with every call checked: memory before a sampled rollout, finiteness after
    (:func:`check_estimate`); the numbers are those of the bare oracle."""
    return _GuardedOracle(oracle, domain, structure)
