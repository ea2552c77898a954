"""Pareto-optimality indicators ``I(J)`` for PMGA (docs/methods.md §9, paper V-B), all **maximised**.

Every indicator has ``value_and_grad(J[N, q]) -> (I[N], dI/dJ[N, q])`` (except
:class:`ParetoNorm`, which also needs ``DJ``), and all share
``value_and_grad_theta(J, DJ, HJ) -> (I[N], dI/dθ[N, d])`` so PMGA can use any of them alike.

Distances are taken **component-wise relative to the reference point**:

    ``D_p(J) = ‖J ⊘ p − 1‖² = Σ_i (J_i/p_i − 1)²``,   ``∂D_p/∂J_i = 2 (J_i/p_i − 1)/p_i``.

(Equation (3) of the paper writes ``‖J − p‖²``; the author's code divides by ``p``, which makes
the indicators scale-free across objectives, and this is what is implemented.) Because
``J ⊘ p`` is unchanged when both ``J`` and ``p`` change sign, every indicator here takes the same
value in the reward form (``J``, ``p`` ≤ 0, as in this project) and in the cost form of the
paper's tables (the gradient changes sign with ``J``). Reference points must be non-zero.

* :class:`Utopia` ``I_U = −D_{p_U}`` (accuracy, collapses the front onto one point);
* :class:`Antiutopia` ``I_AU = D_{p_AU}`` (extent, ignores dominance);
* :class:`Mixed` ``Ī = β1 D_{p_AU}/D_{p_U} − β2`` (the paper's mixed indicator; infinite at
  ``J = p_U``, which a reachable front never hits when ``p_U`` is a true utopia point);
* :class:`AntiutopiaUtopia` ``I_AU (1 − β D_{p_U})`` (reference code ``mix3``);
* :class:`ParetoNorm` ``I_AU (1 − β I_P)`` with ``I_P`` the norm of the min-norm Pareto-ascent
  direction (reference code ``mix1``);
* :class:`Hypervolume` — not a pointwise indicator but a *set* indicator (``set_valued``): the
  hypervolume of the images ``J(φ_ρ(t_n))`` of the integration nodes, which PMGA then maximises
  in place of the integral ``∫ I Vol dt`` (docs/methods.md §9);
* :class:`WeightedSum` — a node indicator (``uses_nodes``, beyond the paper): each node ``t``
  scores the weighted sum of its box-normalised objectives with the preference ``λ(t)`` of its
  barycentric coordinates, so the vertex ``v_i`` holds objective ``i + 1``'s optimum and the
  manifold is the curve of weighted-sum optima, integrated over ``t`` (docs/methods.md §9).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import asdict, dataclass, field
from typing import Any, ClassVar, Protocol

import numpy as np

from mopg.directions import min_norm_weights
from mopg.metrics import unit_box_hypervolume
from mopg.simplex import barycentric

__all__ = [
    "Antiutopia",
    "AntiutopiaUtopia",
    "Hypervolume",
    "Indicator",
    "Mixed",
    "ParetoNorm",
    "Utopia",
    "WeightedSum",
    "distance",
]


class Indicator(Protocol):
    """Common interface (see the module docstring)."""

    uses_jacobian: ClassVar[bool]

    def value_and_grad_theta(
        self, J: np.ndarray, DJ: np.ndarray, HJ: np.ndarray | None = None
    ) -> tuple[np.ndarray, np.ndarray]: ...


def _point(p: object, name: str) -> tuple[float, ...]:
    arr = np.asarray(p, dtype=float)
    if arr.ndim != 1 or arr.size < 1:
        raise ValueError(f"{name} must be a 1-D point (q,), got shape {arr.shape}")
    if not np.all(np.isfinite(arr)) or np.any(arr == 0.0):
        raise ValueError(f"{name} must be finite and non-zero component-wise, got {arr.tolist()}")
    return tuple(float(v) for v in arr)


def _set_points(indicator: object) -> None:
    """Validate and freeze the reference-point fields (``p_U``, ``p_AU``) of an indicator."""
    names = [n for n in ("p_U", "p_AU") if hasattr(indicator, n)]
    for n in names:
        object.__setattr__(indicator, n, _point(getattr(indicator, n), n))
    if len({len(getattr(indicator, n)) for n in names}) > 1:
        raise ValueError("p_U and p_AU must have the same length")


def _set_box(indicator: object, kind: str) -> None:
    """Validate and freeze the box ``[p_AU, p_U]`` of a box-normalised indicator (unlike the
    distance indicators' ``J ⊘ p``, a zero coordinate is fine there)."""
    for name in ("p_U", "p_AU"):
        arr = np.asarray(getattr(indicator, name), dtype=float)
        if arr.ndim != 1 or arr.size < 1 or not np.all(np.isfinite(arr)):
            raise ValueError(f"{name} must be a finite 1-D point (q,), got {arr.tolist()}")
        object.__setattr__(indicator, name, tuple(float(v) for v in arr))
    p_U, p_AU = indicator.p_U, indicator.p_AU  # type: ignore[attr-defined]
    if len(p_U) != len(p_AU):
        raise ValueError("p_U and p_AU must have the same length")
    if not all(u > a for u, a in zip(p_U, p_AU, strict=True)):
        raise ValueError(f"the {kind} indicator needs p_U > p_AU in every objective")


def _check_J(J: np.ndarray, q: int) -> np.ndarray:
    J = np.asarray(J, dtype=float)
    if J.ndim != 2 or J.shape[1] != q:
        raise ValueError(f"J must have shape (N, q={q}), got {J.shape}")
    return J


def distance(J: np.ndarray, p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``D_p(J) = ‖J ⊘ p − 1‖²`` ``[N]`` and its gradient ``2 (J ⊘ p − 1) ⊘ p`` ``[N, q]``."""
    p = np.asarray(p, dtype=float)
    r = J / p - 1.0
    return np.einsum("nq,nq->n", r, r), 2.0 * r / p


class _OfJ:
    """Indicators that depend on ``J`` only: ``dI/dθ = dI/dJ · DJ``."""

    uses_jacobian: ClassVar[bool] = False

    def __post_init__(self) -> None:
        _set_points(self)

    def value_and_grad(self, J: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        raise NotImplementedError

    def value_and_grad_theta(
        self, J: np.ndarray, DJ: np.ndarray, HJ: np.ndarray | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """``(I[N], dI/dθ[N, d])`` with ``dI/dθ = dI/dJ · DJ`` (``HJ`` unused)."""
        del HJ
        I, g = self.value_and_grad(J)
        return I, np.einsum("nq,nqd->nd", g, np.asarray(DJ, dtype=float))


@dataclass(frozen=True)
class Utopia(_OfJ):
    """``I_U = −‖J ⊘ p_U − 1‖²``: maximal (zero) at the utopia point."""

    p_U: tuple[float, ...]

    def value_and_grad(self, J: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        D, dD = distance(_check_J(J, len(self.p_U)), self.p_U)
        return -D, -dD


@dataclass(frozen=True)
class Antiutopia(_OfJ):
    """``I_AU = ‖J ⊘ p_AU − 1‖²``: grows away from the antiutopia point."""

    p_AU: tuple[float, ...]

    def value_and_grad(self, J: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return distance(_check_J(J, len(self.p_AU)), self.p_AU)


@dataclass(frozen=True)
class Mixed(_OfJ):
    """The paper's mixed indicator ``Ī = β1 · D_AU / D_U − β2`` (``D_AU = ‖J ⊘ p_AU − 1‖²``,
    ``D_U = ‖J ⊘ p_U − 1‖²``): large when far from the antiutopia *and* close to the utopia.

    ``∂Ī/∂J = β1 (D_AU' D_U − D_AU D_U') / D_U²``. β1 = β2 = 1 in the paper.
    """

    p_U: tuple[float, ...]
    p_AU: tuple[float, ...]
    beta1: float = 1.0
    beta2: float = 1.0

    def value_and_grad(self, J: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        J = _check_J(J, len(self.p_U))
        A, dA = distance(J, self.p_AU)
        U, dU = distance(J, self.p_U)
        I = self.beta1 * A / U - self.beta2
        g = self.beta1 * (dA * U[:, None] - A[:, None] * dU) / (U**2)[:, None]
        return I, g


@dataclass(frozen=True)
class AntiutopiaUtopia(_OfJ):
    """``I = D_AU (1 − β D_U)`` with ``D_AU = ‖J ⊘ p_AU − 1‖²`` and ``D_U = ‖J ⊘ p_U − 1‖²``.

    Sign convention: inside the bracket is the *positive distance* ``D_U`` to the utopia (as in
    the reference code, where ``I_u = norm(J./utopia − 1)^2``), i.e. ``−I_U`` in terms of the
    maximised :class:`Utopia` indicator — so ``I = I_AU (1 + β I_U)``. With ``β > 0`` the value
    grows with the distance from the antiutopia and shrinks with the distance from the utopia,
    which is what a good (accurate and wide) front maximises. (Using the maximised ``I_U``
    inside, ``I_AU (1 − β I_U) = I_AU (1 + β D_U)``, would reward moving *away* from the utopia.)
    Choose ``β`` so that ``β D_U < 1`` on the region of interest, otherwise the factor turns
    negative and larger ``D_AU`` is penalised. ``∂I/∂J = D_AU' (1 − β D_U) − β D_AU D_U'``.
    """

    p_U: tuple[float, ...]
    p_AU: tuple[float, ...]
    beta: float = 1.0

    def value_and_grad(self, J: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        J = _check_J(J, len(self.p_U))
        A, dA = distance(J, self.p_AU)
        U, dU = distance(J, self.p_U)
        f = 1.0 - self.beta * U
        return A * f, dA * f[:, None] - self.beta * A[:, None] * dU


def _min_norm_weights_q2(G: np.ndarray) -> np.ndarray:
    """Exact min-norm weights ``λ[N, 2]`` of the segment ``[g1, g2]`` (docs/methods.md §5):
    ``λ1 = clip((g2 − g1)ᵀ g2 / ‖g1 − g2‖², 0, 1)``; ``λ1 = ½`` when ``g1 = g2``."""
    g1, g2 = G[:, 0], G[:, 1]
    diff = g2 - g1
    den = np.einsum("nd,nd->n", diff, diff)
    num = np.einsum("nd,nd->n", diff, g2)
    safe = den > 0.0
    lam1 = np.full(G.shape[0], 0.5)
    lam1[safe] = np.clip(num[safe] / den[safe], 0.0, 1.0)
    return np.column_stack([lam1, 1.0 - lam1])


@dataclass(frozen=True)
class ParetoNorm:
    """``I = D_AU (1 − β I_P)`` with ``D_AU = ‖J ⊘ p_AU − 1‖²`` and ``I_P`` the norm of the
    min-norm Pareto-ascent direction ``v = Σ_i λ*_i ĝ_i``, ``λ* = argmin_{λ ∈ simplex} ‖Σ λ_i ĝ_i‖``,
    of the objective gradients ``g_i = DJ[i]`` (reference code ``mix1``).

    * ``normalize=True`` (reference): ``ĝ_i = g_i/‖g_i‖`` (Désidéri's MGDA), so ``I_P ∈ [0, 1]``
      is scale-free; ``False``: ``ĝ_i = g_i``.
    * ``squared=False`` (reference): ``I_P = ‖v‖``, which has a kink where ``v = 0`` (at Pareto-
      stationary points; the gradient returned there is the zero subgradient);
      ``squared=True``: ``I_P = ‖v‖²``, smooth.
    * ``min_norm_weights``: a function ``G[N, q, d] -> λ*[N, q]`` solving the min-norm problem
      exactly (e.g. from :mod:`mopg.directions`); ``None`` uses the closed form for ``q = 2``.

    ``I_P`` depends on ``θ`` through ``DJ``, so the gradient is w.r.t. ``θ`` and needs ``HJ``.
    By Danskin's theorem (``‖v‖² = min_λ ‖Ĝλ‖²`` with a unique minimiser ``v``),
    ``∂‖v‖²/∂ĝ_i = 2 λ*_i v``, whatever face of the simplex ``λ*`` lies on; then
    ``∂ĝ_i/∂g_i = (I − ĝ_i ĝ_iᵀ)/‖g_i‖`` and ``∂g_{i,l}/∂θ_m = HJ[i, l, m]``.
    """

    uses_jacobian: ClassVar[bool] = True

    p_AU: tuple[float, ...]
    beta: float = 1.0
    normalize: bool = True
    squared: bool = False
    min_norm_weights: Callable[[np.ndarray], np.ndarray] | None = field(default=None, compare=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "p_AU", _point(self.p_AU, "p_AU"))
        if self.min_norm_weights is None and len(self.p_AU) != 2:
            raise ValueError(
                "ParetoNorm has a built-in exact solver for q = 2 only; pass "
                "min_norm_weights (e.g. the solver of mopg.directions) for q = "
                f"{len(self.p_AU)}"
            )

    def pareto_norm(self, DJ: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``I_P[N]`` and ``∂I_P/∂DJ[N, q, d]``."""
        G = np.asarray(DJ, dtype=float)
        if G.ndim != 3 or G.shape[1] != len(self.p_AU):
            raise ValueError(f"DJ must have shape (N, q={len(self.p_AU)}, d), got {G.shape}")
        if self.normalize:
            norms = np.linalg.norm(G, axis=2, keepdims=True)
            # a vanishing gradient makes θ Pareto-stationary: ĝ_i = 0, hence v = 0 and I_P = 0
            Gh = np.divide(G, norms, out=np.zeros_like(G), where=norms > 0.0)
        else:
            Gh = G
        solve = _min_norm_weights_q2 if self.min_norm_weights is None else self.min_norm_weights
        lam = np.asarray(solve(Gh), dtype=float)
        v = np.einsum("nq,nqd->nd", lam, Gh)
        sq = np.einsum("nd,nd->n", v, v)
        dsq = 2.0 * lam[:, :, None] * v[:, None, :]  # ∂‖v‖²/∂ĝ_i (Danskin)
        if self.squared:
            P, dP = sq, dsq
        else:
            P = np.sqrt(sq)
            with np.errstate(divide="ignore", invalid="ignore"):
                dP = np.where(P[:, None, None] > 0.0, dsq / (2.0 * P[:, None, None]), 0.0)
        if self.normalize:
            # (I − ĝĝᵀ)/‖g‖ applied to dP (symmetric projector)
            dP = dP - np.einsum("nqd,nq->nqd", Gh, np.einsum("nqd,nqd->nq", Gh, dP))
            dP = np.divide(dP, norms, out=np.zeros_like(dP), where=norms > 0.0)
        return P, dP

    def value_and_partials(
        self, J: np.ndarray, DJ: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(I[N], ∂I/∂J[N, q], ∂I/∂DJ[N, q, d])``."""
        J = _check_J(J, len(self.p_AU))
        A, dA = distance(J, self.p_AU)
        P, dP = self.pareto_norm(DJ)
        f = 1.0 - self.beta * P
        return A * f, dA * f[:, None], -self.beta * A[:, None, None] * dP

    def value_and_grad(
        self, J: np.ndarray, DJ: np.ndarray, HJ: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """Same as :meth:`value_and_grad_theta`: ``(I[N], dI/dθ[N, d])``."""
        return self.value_and_grad_theta(J, DJ, HJ)

    def value_and_grad_theta(
        self, J: np.ndarray, DJ: np.ndarray, HJ: np.ndarray | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """``(I[N], dI/dθ[N, d])``, ``dI/dθ_m = ∂I/∂J · DJ[:, m] + Σ_{i,l} ∂I/∂DJ[i,l] HJ[i,l,m]``."""
        if HJ is None:
            raise ValueError("ParetoNorm depends on θ through DJ: its θ-gradient needs HJ")
        DJ = np.asarray(DJ, dtype=float)
        I, gJ, gDJ = self.value_and_partials(J, DJ)
        HJ = np.asarray(HJ, dtype=float)
        if HJ.shape != (*DJ.shape, DJ.shape[2]):
            raise ValueError(f"HJ must have shape {(*DJ.shape, DJ.shape[2])}, got {HJ.shape}")
        g = np.einsum("nq,nqd->nd", gJ, DJ) + np.einsum("nql,nqlm->nm", gDJ, HJ)
        return I, g


# --------------------------------------------------------------------------------- descriptions
@dataclass(frozen=True)
class Hypervolume:
    """The hypervolume of a finite set of points ``J[N, q]`` in the box ``[p_ref, p_U]``,
    normalised to ``[0, 1]^q`` (the kernel of :func:`mopg.metrics.hypervolume`): a *set*
    indicator, ``value_and_grad(J) -> (HV, ∂HV/∂J[N, q])``.

    Why (docs/methods.md §9): PMGA's integral ``∫ I(J) Vol(T) dt`` of a pointwise indicator
    grows with the length of the image curve, so it rewards a manifold that folds or oscillates
    (on the reservoir its maximiser is a wiggly, partly dominated front); the hypervolume of the
    manifold's points does not grow with dominated or repeated points and is maximal on the
    Pareto front, spread out. Its gradient needs ``DJ`` only, no Hessian.

    The reference point lies ``margin`` box widths beyond the antiutopia,
    ``p_AU − margin·(p_U − p_AU)`` (the usual choice of a reference point a little worse than
    the nadir): a point near the antiutopia, such as an extreme of the front, then still
    contributes and still has a gradient — on the box's edge the value is flat and an estimate
    of ``J`` that crosses it sees no gradient at all.

    ``∂HV/∂J`` is exact: in one coordinate of one point the hypervolume is piecewise linear,
    with kinks only where that coordinate crosses another point's, so a central difference of
    step ``h`` (normalised units) inside a linear piece is the derivative up to rounding
    (``~1e-16 / h``). Dominated points, and coordinates clipped to the box, get zero.
    """

    p_U: tuple[float, ...]
    p_AU: tuple[float, ...]
    margin: float = 0.1
    h: float = 1e-7

    set_valued: ClassVar[bool] = True
    uses_jacobian: ClassVar[bool] = False

    def __post_init__(self) -> None:
        _set_box(self, "hypervolume")
        if not 0.0 < self.h < 1e-3:
            raise ValueError(f"h must be in (0, 1e-3), got {self.h}")
        if not self.margin >= 0.0:
            raise ValueError(f"margin must be >= 0, got {self.margin}")

    def _normalised(self, J: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        hi = np.asarray(self.p_U, dtype=float)
        lo = np.asarray(self.p_AU, dtype=float) - self.margin * (hi - np.asarray(self.p_AU))
        return (_check_J(J, len(self.p_U)) - lo) / (hi - lo), hi - lo

    @staticmethod
    def _hv(z: np.ndarray) -> float:

        return unit_box_hypervolume(z)

    def value(self, J: np.ndarray) -> float:
        """The hypervolume of the points ``J[N, q]``."""
        return self._hv(self._normalised(J)[0])

    def value_and_grad(self, J: np.ndarray) -> tuple[float, np.ndarray]:
        """``(HV, ∂HV/∂J[N, q])`` (class docstring)."""
        z, width = self._normalised(J)
        hv = self._hv(z)
        grad = np.zeros_like(z)
        inside = (z > 0.0) & (z < 1.0)
        h = self.h
        for n, i in zip(*np.nonzero(inside), strict=True):
            up, down = z.copy(), z.copy()
            up[n, i] += h
            down[n, i] -= h
            grad[n, i] = (self._hv(up) - self._hv(down)) / (2.0 * h)
        return hv, grad / width

    def contributions(self, J: np.ndarray) -> np.ndarray:
        """Each point's exclusive contribution ``HV(J) − HV(J without it)`` [N]."""
        z = self._normalised(J)[0]
        total = self._hv(z)
        return np.array([total - self._hv(np.delete(z, n, axis=0)) for n in range(len(z))])


@dataclass(frozen=True)
class WeightedSum:
    """``L(ρ) = Σ_n w_n λ(t_n)ᵀ z_n / Σ_n w_n`` with ``z_n = (J_n − p_AU) ⊘ (p_U − p_AU)`` and
    ``λ(t) = (1 − Σ_l t_l, t_1, …, t_b)`` the barycentric coordinates of the node ``t`` in the
    generative simplex (``v_0 = 0`` ↔ objective 1, ``v_l = e_l`` ↔ objective ``l + 1``).

    Why (docs/methods.md §9): with parameter-space exploration PGPE estimates ``DJ`` without
    bias but ``J`` of each node with its own episode noise. The hypervolume's gradient is a
    non-linear function of the nodes' noisy ``J`` (which node dominates which, which slice each
    owns), so its estimate is biased and its sign unreliable; this indicator's gradient
    ``w_n λ(t_n) ⊘ (p_U − p_AU) · DJ_n`` does not depend on ``J`` at all. Its maximiser over
    every map ``t ↦ θ`` puts the node ``t`` at the ``λ(t)``-weighted-sum optimum, so within a
    manifold family it is the front that is best on average over the preferences — the
    quantity the loss of docs/methods.md §12 measures. Unlike the integral of a pointwise
    indicator it has no volume factor, which would reward a long, folded image.

    A node indicator (``uses_nodes``): PMGA passes the nodes ``t[N, b]`` and their weights
    ``w[N]`` with ``J`` — ``value_and_grad(J, t, w) -> (L, ∂L/∂J[N, q])``.
    """

    p_U: tuple[float, ...]
    p_AU: tuple[float, ...]

    set_valued: ClassVar[bool] = True
    uses_nodes: ClassVar[bool] = True
    uses_jacobian: ClassVar[bool] = False

    def __post_init__(self) -> None:
        _set_box(self, "weighted-sum")

    def preferences(self, t: np.ndarray) -> np.ndarray:
        """``λ(t)[N, q]``: the barycentric coordinates of the nodes ``t[N, q − 1]``."""
        t = np.asarray(t, dtype=float).reshape(len(t), -1)
        if t.shape[1] != len(self.p_U) - 1:
            raise ValueError(f"nodes must have {len(self.p_U) - 1} coordinates, got {t.shape[1]}")
        return barycentric(t)

    def value_and_grad(
        self, J: np.ndarray, t: np.ndarray, weights: np.ndarray
    ) -> tuple[float, np.ndarray]:
        """``(L, ∂L/∂J[N, q])`` at the nodes ``t[N, b]`` with integration weights ``w[N]``."""
        J = _check_J(J, len(self.p_U))
        w = np.asarray(weights, dtype=float)
        if w.shape != (J.shape[0],) or not w.sum() > 0:
            raise ValueError(f"weights must be {J.shape[0]} values with a positive sum")
        lo, hi = np.asarray(self.p_AU), np.asarray(self.p_U)
        grad = (w / w.sum())[:, None] * self.preferences(t) / (hi - lo)
        return float(np.sum(grad * (J - lo))), grad

    def contributions(self, J: np.ndarray, t: np.ndarray) -> np.ndarray:
        """Each node's own term ``λ(t_n)ᵀ z_n`` [N] (unweighted)."""
        lo, hi = np.asarray(self.p_AU), np.asarray(self.p_U)
        return np.sum(self.preferences(t) * (_check_J(J, len(hi)) - lo) / (hi - lo), axis=1)


_INDICATORS = {
    "Utopia": Utopia,
    "Antiutopia": Antiutopia,
    "Mixed": Mixed,
    "AntiutopiaUtopia": AntiutopiaUtopia,
    "Hypervolume": Hypervolume,
    "ParetoNorm": ParetoNorm,
    "WeightedSum": WeightedSum,
}


def describe_indicator(indicator: Any) -> dict[str, Any]:
    """JSON-able ``{"class": name, "args": fields}`` of an indicator of :mod:`mopg.indicators`."""
    name = type(indicator).__name__
    try:
        args = asdict(indicator)
    except TypeError:
        return {"class": name, "args": None}
    args.pop("min_norm_weights", None)  # a function: rebuilt from mopg.directions
    return {
        "class": name,
        "args": {k: (list(v) if isinstance(v, tuple) else v) for k, v in args.items()},
    }


def indicator_from_description(desc: Mapping[str, Any]) -> Any:
    """Rebuild the indicator described by :func:`describe_indicator`."""
    cls = _INDICATORS.get(str(desc.get("class")))
    if cls is None or desc.get("args") is None:
        raise ValueError(f"cannot rebuild indicator {desc.get('class')!r}")
    args = dict(desc["args"])
    if cls is ParetoNorm and len(args["p_AU"]) != 2:
        args["min_norm_weights"] = min_norm_solver
    return cls(**args)


def min_norm_solver(G: np.ndarray) -> np.ndarray:
    """The min-norm weights of :func:`mopg.directions.min_norm_weights` (q > 2 Pareto norm)."""

    return min_norm_weights(G)
