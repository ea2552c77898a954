"""Step rules shared by RA, PFA and PMGA: small objects with ``init`` / ``update`` (optax-style).

A rule turns an ascent direction ``g`` into the parameter change ``Δ`` for a step size ``α``::

    state = rule.init(params)
    delta, new_state = rule.update(g, state, alpha)
    params = params + delta          # the caller decides whether to keep new_state

The step size is an argument, not part of the rule, so an algorithm can change it during learning
(PMGA's revert-and-halve tuning) and a rejected trial simply drops ``new_state``. Rules act on the
last axis, so a batch of chains (``g[P, d]``) takes one call. See docs/methods.md §6, §7, §9.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

from mopg.directions import unit_gradients

STEP_RULES = ("fixed", "unit", "kl", "adam")


class StepRule(Protocol):
    """``init(params) -> state``; ``update(g, state, alpha) -> (delta, state)``."""

    def init(self, params: np.ndarray) -> Any: ...

    def update(
        self, g: np.ndarray, state: Any, alpha: float, *, norm2: np.ndarray | None = None
    ) -> tuple[np.ndarray, Any]: ...


@dataclass(frozen=True)
class Fixed:
    """``Δ = α g``: the plain gradient step (paper IV-A, IV-B)."""

    def init(self, params: np.ndarray) -> None:
        del params

    def update(
        self, g: np.ndarray, state: Any, alpha: float, *, norm2: np.ndarray | None = None
    ) -> tuple[np.ndarray, Any]:
        return alpha * g, state


@dataclass(frozen=True)
class Unit:
    """``Δ = α g/‖g‖``: a step of length ``α`` along each direction (a zero direction stays 0).

    A single direction (``g[d]``, PMGA's ``ρ``) is scaled as ``(α g)/‖g‖``, a batch (``g[P, d]``)
    as ``α (g/‖g‖)`` row by row: the two orders of the original code, kept so results repeat bit
    for bit.
    """

    def init(self, params: np.ndarray) -> None:
        del params

    def update(
        self, g: np.ndarray, state: Any, alpha: float, *, norm2: np.ndarray | None = None
    ) -> tuple[np.ndarray, Any]:
        if np.ndim(g) == 1:
            n = float(np.linalg.norm(g))
            return (alpha * g / n if n > 0 else np.zeros_like(g)), state
        return alpha * unit_gradients(g), state


@dataclass(frozen=True)
class Adam:
    """Adam (Kingma & Ba 2015, Algorithm 1) on the ascent direction, bias-corrected.

    State ``(m, v, k)``: first and second moment estimates and the number of kept updates.
    """

    beta1: float = 0.9
    beta2: float = 0.999
    eps: float = 1e-8

    def init(self, params: np.ndarray) -> tuple[np.ndarray, np.ndarray, int]:
        p = np.asarray(params, dtype=float)
        return np.zeros_like(p), np.zeros_like(p), 0

    def update(
        self,
        g: np.ndarray,
        state: tuple[np.ndarray, np.ndarray, int],
        alpha: float,
        *,
        norm2: np.ndarray | None = None,
    ) -> tuple[np.ndarray, tuple[np.ndarray, np.ndarray, int]]:
        m, v, k = state
        m_new = self.beta1 * m + (1.0 - self.beta1) * g
        v_new = self.beta2 * v + (1.0 - self.beta2) * g * g
        m_hat = m_new / (1.0 - self.beta1 ** (k + 1))
        v_hat = v_new / (1.0 - self.beta2 ** (k + 1))
        return alpha * m_hat / (np.sqrt(v_hat) + self.eps), (m_new, v_new, k + 1)


@dataclass(frozen=True)
class KL:
    """``Δ = √(ε / gᵀF⁻¹g) F⁻¹g`` with ``ε = alpha``: a step whose second-order KL divergence
    ``½ ΔᵀFΔ`` is ``ε/2`` (Peters & Schaal 2008). ``g`` is the direction ``F⁻¹∇J`` (natural) or
    ``∇J`` (vanilla, ``F = I``) and ``norm2`` its squared norm in the metric, ``∇JᵀF⁻¹∇J``
    (default ``‖g‖²``). A zero direction gives a zero step."""

    def init(self, params: np.ndarray) -> None:
        del params

    def update(
        self, g: np.ndarray, state: Any, alpha: float, *, norm2: np.ndarray | None = None
    ) -> tuple[np.ndarray, Any]:
        n2 = np.sum(g * g, axis=-1, keepdims=True) if norm2 is None else np.asarray(norm2)
        n2 = n2.reshape(*np.shape(g)[:-1], 1)
        scale = np.sqrt(np.divide(alpha, n2, out=np.zeros_like(n2, dtype=float), where=n2 > 0))
        return scale * g, state


@dataclass(frozen=True)
class IterateAverage:
    """Bias-corrected exponential averages ``θ̄ ← β θ̄ + (1 − β) θ`` of the iterates of a batch
    of rows (RA's chains, PFA's corrections; docs/methods.md §6, §7), and each row's step count.
    With ``β = 0`` it only counts: :meth:`result` is then the last iterate."""

    beta: float
    ema: np.ndarray  # Σ_t (1 − β) β^(n−t) θ_t over each row's iterates
    steps: np.ndarray  # the steps each row took

    @staticmethod
    def check(beta: float) -> None:
        if not 0.0 <= beta < 1.0:
            raise ValueError(f"average must be in [0, 1), got {beta}")

    @classmethod
    def start(cls, beta: float, theta: np.ndarray) -> IterateAverage:
        """No iterate yet for any row of ``theta[n, d]``."""
        cls.check(beta)
        return cls(beta, np.zeros_like(theta), np.zeros(len(theta), dtype=int))

    def update(self, rows: np.ndarray, theta: np.ndarray) -> None:
        """``rows`` (indices) stepped to ``theta[rows]``."""
        self.steps[rows] += 1
        if self.beta > 0 and len(rows):
            self.ema[rows] = self.beta * self.ema[rows] + (1.0 - self.beta) * theta[rows]

    def result(self, theta: np.ndarray) -> np.ndarray:
        """``theta`` with every row that moved replaced by its average (in place)."""
        if self.beta > 0:
            moved = self.steps > 0
            theta[moved] = self.ema[moved] / (1.0 - self.beta ** self.steps[moved, None])
        return theta


def step_rule(name: str, **options: Any) -> StepRule:
    """The step rule called ``name`` (``fixed``, ``unit``, ``kl`` or ``adam``; ``options`` for
    Adam)."""
    if name == "fixed":
        return Fixed()
    if name == "unit":
        return Unit()
    if name == "kl":
        return KL()
    if name == "adam":
        return Adam(**options)
    raise ValueError(f"unknown step rule {name!r}; expected one of {', '.join(STEP_RULES)}")
