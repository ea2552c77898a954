"""The simulator protocol and every optional capability a domain may declare, in one place.

A domain is a batched, stateless simulator (docs/methods.md §4): :class:`Simulator`. Everything
else a domain *may* offer is a small protocol below; the code that uses a capability asks
``isinstance(domain, Capability)`` (all are ``runtime_checkable``) and nothing asks ``hasattr``.

* rollouts (:mod:`mopg.estimators`): :class:`Pooled` (a bound on the episodes run at once),
  :class:`FastReturns` and :class:`FastScores` (a domain's own simulation, the same numbers bit
  for bit), :class:`Transposed` (the component-major step of the LQG) and its fused policy step
  :class:`FusedPolicyStep`;
* runs (:mod:`mopg.experiments`): :class:`ExactOracle` (a registered domain's closed forms),
  :class:`StabilityCheck` (an unstable gain refused in one line),
  :class:`RunState` (what a run keeps to re-evaluate its policies), :class:`Diagnosed` (the
  ``cannot_move`` flags), :class:`Described` (``mopg describe``), :class:`Named` (objective names
  for plots), :class:`RefPoint` (the hypervolume reference point in raw units).
"""

from __future__ import annotations

from typing import Any, Protocol, runtime_checkable

import numpy as np


@runtime_checkable
class Simulator(Protocol):
    """The batched, stateless simulator (docs/methods.md §4): arrays in and out, batch axis first."""

    name: str

    @property
    def n_obj(self) -> int: ...
    @property
    def discount(self) -> float: ...
    @property
    def averaged(self) -> bool: ...
    @property
    def horizon(self) -> int: ...

    def reset(self, n: int, rng: np.random.Generator) -> np.ndarray: ...
    def step(
        self, s: np.ndarray, a: np.ndarray, rng: np.random.Generator
    ) -> tuple[np.ndarray, ...]:
        """``(s', r)``, or ``(s', r, done)`` for domains whose episodes can end early."""
        ...


# ------------------------------------------------------------------------------ rollouts
@runtime_checkable
class Pooled(Protocol):
    """Runs at most ``max_envs`` episodes at once (e.g. a pool of environments)."""

    max_envs: int


@runtime_checkable
class FastReturns(Protocol):
    """Simulates the returns ``R[P, N, q]`` alone (or the generic loop's whole
    :class:`~mopg.estimators.Batch`, with the steps of episodes that end early), the numbers of
    the generic loop bit for bit (``None``: let the loop run)."""

    def simulate_returns(
        self, policy: Any, theta: np.ndarray, *, episodes: int, horizon: int,
        rng: np.random.Generator,
    ) -> Any: ...  # fmt: skip


@runtime_checkable
class FastScores(Protocol):
    """Simulates returns and trajectory scores (and G(PO)MDP sums), the generic loop's
    :class:`~mopg.estimators.Batch` bit for bit (``None``: let the loop run)."""

    def simulate_with_scores(
        self, policy: Any, theta: np.ndarray, *, episodes: int, horizon: int,
        rng: np.random.Generator, **options: bool,
    ) -> Any: ...  # fmt: skip


@runtime_checkable
class Transposed(Protocol):
    """Steps a component-major batch ``s[P, state, N]`` (episodes never end early)."""

    def step_transposed(self, s: np.ndarray, a: np.ndarray) -> tuple[np.ndarray, np.ndarray]: ...


@runtime_checkable
class FusedPolicyStep(Protocol):
    """A compiled policy-and-simulator step of the component-major rollout (``None``: none for
    this policy)."""

    def policy_step_transposed(self, policy: Any, variance_terms: Any) -> Any: ...


# ------------------------------------------------------------------------------ runs
@runtime_checkable
class ExactOracle(Protocol):
    """Has closed forms behind an oracle: ``exact_oracle(structure)`` for the parameters named
    ``exact_structure`` (a registered domain's exact setting; the LQG's is built in)."""

    exact_structure: str

    def exact_oracle(self, structure: str) -> Any: ...


@runtime_checkable
class StabilityCheck(Protocol):
    """Maps policy parameters to gains and refuses unstable ones with a one-line error."""

    def gain(self, theta: np.ndarray, structure: Any) -> np.ndarray: ...
    def check_stable(self, K: np.ndarray) -> None: ...


@runtime_checkable
class RunState(Protocol):
    """Keeps state a run must save to re-evaluate its policies (gym observation statistics)."""

    def run_state(self) -> dict[str, Any]: ...
    def load_state(self, state: dict[str, Any]) -> None: ...


@runtime_checkable
class Diagnosed(Protocol):
    """Reports why learning could not move (``result.json``'s ``cannot_move``)."""

    def cannot_move(self) -> dict[str, Any]: ...


@runtime_checkable
class Described(Protocol):
    """Describes itself for ``mopg describe`` (spaces, features, theta layout)."""

    def describe(self) -> dict[str, Any]: ...


@runtime_checkable
class Named(Protocol):
    """Names its objectives (plot axes)."""

    objective_names: tuple[str, ...] | list[str] | None


@runtime_checkable
class RefPoint(Protocol):
    """A hypervolume reference point in raw units (``None``: none known)."""

    ref_point: tuple[float, ...] | None
