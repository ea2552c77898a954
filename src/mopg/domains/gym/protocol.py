"""Learning protocol, budget and diagnostics of gym domains (docs/methods.md §15).

The ``algorithm`` keys a run on a ``gym:ENV_ID`` domain adds to its algorithm's config (the
gradient estimator, episodes per estimate, the learning horizon, the budget ``max_steps`` in
environment steps, the evaluation episodes and whether evaluation takes the mean action) are
:class:`~mopg.experiments.protocols.GymProtocol` and ``GymPMGAProtocol``; this module holds:

* :class:`Budget` and :class:`Diagnostics`: the environment steps one run's learning has spent
  and what it did, shared by the copies of its oracle.
* :class:`GymOracle`: the sampled oracle of docs/methods.md §4 with that budget (once it is spent
  every further gradient is zero, so RA, PFA and PMGA stop at their next convergence test; an
  order-0 call, an algorithm's final ``J``, uses :data:`FINAL_EPISODES` episodes, since the run
  measures the learned policies with the domain's evaluation) and
  with the diagnostics behind the ``cannot_move`` flags of a run (zero gradients, gradient
  estimates whose signal-to-noise ratio is below 1), and a progress line on stderr every
  :data:`PROGRESS_SECONDS` of learning.
* :class:`GymPGPEOracle`: the parameter-exploring oracle (:mod:`mopg.pgpe`) with the same budget,
  diagnostics (from the per-pair gradient terms) and progress line.
* :class:`MeanActionPolicy`: a policy that always takes its mean action (deterministic evaluation).
"""

from __future__ import annotations

import sys
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from mopg.oracles import Estimate, SampledOracle
from mopg.pgpe import PGPEOracle
from mopg.policies import MeanActionPolicy

__all__ = ["Budget", "Diagnostics", "GymOracle", "GymPGPEOracle", "MeanActionPolicy",
           "gradient_snr"]  # fmt: skip

#: Seconds between two progress lines of a learning run on stderr.
PROGRESS_SECONDS = 15.0
#: Episodes of an order-0 call of the learning oracle (RA's last J, PMGA's discretised front):
#: the run measures learned policies with the domain's evaluation instead (docs/methods.md §8).
FINAL_EPISODES = 2
#: A run is flagged ``low_snr`` when at least this share of its gradient estimates has a
#: signal-to-noise ratio (median over the policies, smallest over the objectives) below 1.
LOW_SNR_SHARE = 0.75


@dataclass
class Diagnostics:
    """What learning did, for the ``cannot_move`` flags (docs/methods.md §15)."""

    calls: int = 0
    steps: int = 0
    zero_counts: list[int] = field(default_factory=list)  # per objective: estimates exactly 0
    low_snr_calls: int = 0
    first_snr: list[float] = field(default_factory=list)  # per objective, call 1 (median over θ)
    snr_median: list[float] = field(default_factory=list)  # per call
    exhausted: bool = False

    def flags(self) -> dict[str, Any]:
        """``{flag: detail}`` of the reasons a run could not move (empty when it could)."""
        out: dict[str, Any] = {}
        never = [i for i, n in enumerate(self.zero_counts) if self.calls and n == self.calls]
        if never:
            out["zero_gradients"] = (
                "every gradient estimate was exactly zero for objective(s) "
                + ", ".join(str(i + 1) for i in never)
            )
        share = self.low_snr_calls / self.calls if self.calls else 0.0
        if share >= LOW_SNR_SHARE:
            snr = ", ".join(f"{x:.2g}" for x in self.first_snr)
            out["low_snr"] = (
                f"the gradient estimates are noise-dominated: {share:.0%} of them have a "
                f"signal-to-noise ratio below 1 (at the start, per objective: {snr})"
            )
        return out


@dataclass
class Budget:
    """Environment steps spent by one run's learning oracle (shared by its copies)."""

    max_steps: int | None = None
    used: int = 0
    last_J: np.ndarray | None = None
    started: float = field(default_factory=time.perf_counter)
    last_print: float = field(default_factory=time.perf_counter)

    def affords(self, steps: int) -> bool:
        """Whether an estimate of at most ``steps`` env steps keeps the run within
        ``max_steps``: the budget is a hard cap, so the estimate that would pass it is not run.
        A budget below the first estimate is refused (nothing could be learned)."""
        if self.max_steps is not None and self.used == 0 and steps > self.max_steps:
            raise ValueError(f"max_steps={self.max_steps:,} is below one estimate of up to "
                             f"{steps:,} env steps (policies × episodes × horizon); raise it "
                             "or lower episodes / the horizon")  # fmt: skip
        return self.max_steps is None or self.used + steps <= self.max_steps


def gradient_snr(episodes: np.ndarray) -> np.ndarray:
    """Signal-to-noise ratio ``‖ĝ_i‖ / se(ĝ_i)`` per policy and objective, ``[P, q]``, from the
    per-episode gradient terms ``x[P, N, q, d]`` (their mean is ``ĝ``; ``se² = Σ_k var_k / N``)."""
    N = episodes.shape[1]
    mean = episodes.mean(1)
    se = np.sqrt(episodes.var(1, ddof=1).sum(-1) / N)
    norm = np.linalg.norm(mean, axis=-1)
    return np.divide(norm, se, out=np.zeros_like(norm), where=se > 0)


@dataclass(frozen=True)
class GymOracle(SampledOracle):
    """:class:`~mopg.oracles.SampledOracle` with a step budget and learning diagnostics."""

    budget: Budget = field(default_factory=Budget)
    diagnostics: Diagnostics = field(default_factory=Diagnostics)
    label: str = ""

    def __call__(
        self, theta: np.ndarray, *, order: int = 1, rng: np.random.Generator | None = None
    ) -> Estimate:
        if order == 0:  # an algorithm's final J, which the run replaces by its evaluation
            quick = SampledOracle.replace(self, episodes=min(self.episodes, FINAL_EPISODES))
            with self.domain.statistics_frozen():
                return SampledOracle.__call__(quick, theta, order=0, rng=rng)
        theta = self.policy.check_theta(np.atleast_2d(theta))
        P, q, d = theta.shape[0], self.n_obj, self.policy.d
        budget, diag = self.budget, self.diagnostics
        if not budget.affords(P * self.episodes * self.horizon):  # zero gradients stop every
            # algorithm once the next estimate would pass the budget; the Fisher matrix is then
            # the identity (the policy's needs the states of episodes; any positive-definite
            # metric turns the zero gradients into the same zero steps, where zeros made the
            # natural gradient's Cholesky factorisation fail)
            F = np.tile(np.eye(d), (P, 1, 1)) if self.fisher else None
            return _spent(P, q, d, self.episodes, budget, diag, F, self.contributions, order)
        inner = SampledOracle.replace(self, contributions=True)
        est = SampledOracle.__call__(inner, theta, order=order, rng=rng)
        _record(budget, diag, est, self.label)
        if not self.contributions:
            est = Estimate(J=est.J, DJ=est.DJ, HJ=est.HJ, samples=est.samples, J_se=est.J_se,
                           F=est.F)  # fmt: skip
        return est


def _spent(P: int, q: int, dim: int, pairs: int, budget: Budget, diag: Diagnostics,
           F: np.ndarray | None, contributions: bool, order: int) -> Estimate:  # fmt: skip
    """The estimate once the budget is spent: zero gradients stop every algorithm."""
    diag.exhausted = True
    J = np.zeros((P, q)) if budget.last_J is None else np.tile(budget.last_J, (P, 1))
    return Estimate(
        J=J, DJ=np.zeros((P, q, dim)), HJ=np.zeros((P, q, dim, dim)) if order >= 2 else None,
        samples=0, J_se=np.zeros((P, q)), F=F,
        DJ_episodes=np.zeros((P, pairs, q, dim)) if contributions else None,
        R_pairs=np.zeros((P, pairs, 2, q)) if contributions else None,
    )  # fmt: skip


def _record(budget: Budget, diag: Diagnostics, est: Estimate, label: str) -> None:
    """Charge ``est``'s steps to the budget; record its zero gradients and signal-to-noise
    ratio (from its per-episode or per-pair terms, when it has them); print progress."""
    budget.used += est.samples
    budget.last_J = est.J.mean(0)
    diag.calls += 1
    diag.steps += est.samples
    q = est.J.shape[1]
    if not diag.zero_counts:
        diag.zero_counts = [0] * q
    zero = np.all(est.DJ == 0.0, axis=-1)  # (P, q)
    for i in np.flatnonzero(zero.all(0)):
        diag.zero_counts[i] += 1
    if est.DJ_episodes is not None:
        med = np.median(gradient_snr(est.DJ_episodes), axis=0)
        diag.snr_median.append(float(np.median(med)))
        if np.min(med) < 1.0:
            diag.low_snr_calls += 1
        if diag.calls == 1:
            diag.first_snr = [float(x) for x in med]
    _progress(budget, diag, label)


def _progress(budget: Budget, diag: Diagnostics, label: str) -> None:
    """A progress line on stderr every :data:`PROGRESS_SECONDS` of learning."""
    now = time.perf_counter()
    if now - budget.last_print < PROGRESS_SECONDS:
        return
    budget.last_print = now
    cap = "" if budget.max_steps is None else f" of {budget.max_steps:,}"
    print(
        f"mopg: {label} learning: {diag.calls} estimates, "
        f"{budget.used:,}{cap} env steps, {now - budget.started:.0f} s",
        file=sys.stderr,
        flush=True,
    )


@dataclass(frozen=True)
class GymPGPEOracle(PGPEOracle):
    """:class:`~mopg.pgpe.PGPEOracle` with a step budget and learning diagnostics (as
    :class:`GymOracle`); its controllers are the policy's mean actions."""

    budget: Budget = field(default_factory=Budget)
    diagnostics: Diagnostics = field(default_factory=Diagnostics)
    label: str = ""

    def __call__(
        self, theta: np.ndarray, *, order: int = 1, rng: np.random.Generator | None = None
    ) -> Estimate:
        theta = np.atleast_2d(np.asarray(theta, dtype=float))
        planned = theta.shape[0] * 2 * self.pairs * self.horizon  # at most; episodes may end early
        if order >= 1 and not self.budget.affords(planned):
            F = self.hyper.fisher(theta) if self.fisher else None  # natural steps stay defined
            return _spent(theta.shape[0], self.n_obj, self.dim, self.pairs, self.budget,
                          self.diagnostics, F, self.contributions, order)  # fmt: skip
        if order == 0:  # an algorithm's final J, which the run replaces by its evaluation
            quick = PGPEOracle.replace(self, pairs=FINAL_EPISODES, reuse_iterations=1)
            with self.domain.statistics_frozen():
                return PGPEOracle.__call__(quick, theta, order=0, rng=rng)
        # the per-pair terms for the diagnostics (a copy has no reuse memory: only without reuse)
        inner = self if self.reuse_iterations > 1 else PGPEOracle.replace(self, contributions=True)
        est = PGPEOracle.__call__(inner, theta, order=order, rng=rng)
        _record(self.budget, self.diagnostics, est, self.label)
        if not self.contributions and est.DJ_episodes is not None:
            est = Estimate(J=est.J, DJ=est.DJ, samples=est.samples, J_se=est.J_se, F=est.F)
        return est
