"""Policy manifolds ``θ = φ_ρ(t)`` for PMGA (docs/methods.md §9, paper V) and integration nodes on ``T``.

Shapes (batch axis first): ``t[N, b]`` points of the generative space, ``rho[k]`` manifold
parameters, ``theta[N, d]`` policy parameters. Every manifold exposes

* ``phi(rho, t) -> theta[N, d]``;
* ``D_t(rho, t) -> [N, d, b]``, ``D_t[n, j, l] = ∂θ_j/∂t_l``;
* ``D_rho(rho, t) -> [N, d, k]``, ``D_rho[n, j, i] = ∂θ_j/∂ρ_i``;
* ``D_rho_D_t(rho, t) -> [N, d, b, k]``, ``D_rho_D_t[n, j, l, i] = ∂²θ_j/∂t_l∂ρ_i``;

and the sizes ``n_params`` (``k``), ``dim`` (``d``) and ``b``. All derivatives are exact.

Generative space
----------------
``T`` is the standard ``b``-simplex in the *free* coordinates ``t = (t_1, …, t_b)``:
``t_l ≥ 0``, ``Σ_l t_l ≤ 1``. Its ``b + 1`` vertices are ``v_0 = 0`` and ``v_l = e_l``
(``b = 1``: ``[0, 1]`` with vertices ``t = 0`` and ``t = 1``; ``b = 2``: the triangle with
vertices ``(0, 0), (1, 0), (0, 1)`` and area ½). Vertex ``v_i`` is paired with row ``i`` of
``vertex_theta``; the presets put the single-objective optimum of objective ``i + 1`` there
(``t = 0`` ↔ objective 1, ``t = e_1`` ↔ objective 2, ``t = e_2`` ↔ objective 3).

Polynomial manifold
-------------------
``θ_j = s(p_j(t))`` with ``p_j`` a complete polynomial of total degree ``degree`` in ``t``:
the monomials ``t^α = Π_l t_l^{α_l}``, ``|α| ≤ degree``, in graded order (degree 0, 1, 2, …;
within a degree lexicographically by decreasing power of ``t_1``: for ``b = 2``,
``1, t_1, t_2, t_1², t_1t_2, t_2², …``). The squash ``s`` is the identity or the LQG sigmoid
``s(x) = −1/(1 + eˣ)`` (maps ℝ onto ``(−1, 0)``; ``s' = u(1 − u)``, ``s'' = −u(1 − u)(1 − 2u)``
with ``u = 1/(1 + eˣ)``).

* Unpinned: ``p_j(t) = Σ_α ρ_{j,α} t^α``, ``k = d · C(degree + b, b)``.
* Pinned at vertex values ``θ(v_i) = V[i]`` (exactly; in the pre-squash space, i.e. at the
  logits ``x_i = s⁻¹(V[i]) = log(1 + V[i]) − log(−V[i])`` when squashed):

  ``p_j(t) = a_j(t) + Σ_{|α| ≥ 2} ρ_{j,α} ψ_α(t)``,  ``a_j(t) = x_{0j}(1 − Σ_l t_l) + Σ_l x_{lj} t_l``,

  where ``a_j`` is the affine interpolant of the vertex values and ``ψ_α = L[t^α] − t^α``
  (``L`` the affine interpolant through the vertices) vanishes at every vertex:
  ``ψ_α = t_l − t_l^m`` for a pure power ``α = m e_l`` and ``ψ_α = −t^α`` for a mixed one.
  The ``ψ_α`` span all polynomials of degree ≤ ``degree`` vanishing at the vertices, so this is
  the general pinned polynomial, with ``k = d · (C(degree + b, b) − b − 1)`` free parameters.
  For ``b = 1``, degree 2 it is ``p_j = x_{0j} + (x_{1j} − x_{0j} + ρ_j) t − ρ_j t²``, the
  docs/methods.md §9 pinned LQG form.

``rho`` is coordinate-major: ``rho[j · F + f]`` is the ``f``-th free coefficient of
coordinate ``j`` (``F = k / d``), in the monomial order above.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, Literal, NamedTuple, Protocol

import numpy as np

from mopg.simplex import barycentric

Squash = Literal["none", "lqg_sigmoid"]

__all__ = [
    "Manifold",
    "ManifoldJet",
    "PolynomialManifold",
    "simplex_points",
    "simplex_sample",
    "simplex_vertices",
]


class Manifold(Protocol):
    """What PMGA needs from a policy manifold ``θ = φ_ρ(t)`` (see the module docstring)."""

    @property
    def n_params(self) -> int: ...

    @property
    def dim(self) -> int: ...

    @property
    def b(self) -> int: ...

    def phi(self, rho: np.ndarray, t: np.ndarray) -> np.ndarray: ...

    def D_t(self, rho: np.ndarray, t: np.ndarray) -> np.ndarray: ...

    def D_rho(self, rho: np.ndarray, t: np.ndarray) -> np.ndarray: ...

    def D_rho_D_t(self, rho: np.ndarray, t: np.ndarray) -> np.ndarray: ...


class ManifoldJet(NamedTuple):
    """``φ`` and its derivatives at one ``(rho, t[N, b])``, computed together."""

    theta: np.ndarray  # [N, d]
    D_t: np.ndarray  # [N, d, b]
    D_rho: np.ndarray  # [N, d, k]
    D_rho_D_t: np.ndarray  # [N, d, b, k]


def simplex_vertices(b: int) -> np.ndarray:
    """Vertices ``(b + 1, b)`` of the generative simplex: ``v_0 = 0``, ``v_l = e_l``."""
    return np.vstack([np.zeros((1, b)), np.eye(b)])


def _exponents(b: int, degree: int) -> np.ndarray:
    """Exponents ``α`` of all monomials of total degree ≤ ``degree`` in ``b`` variables,
    graded, and within a degree in decreasing lexicographic order: ``(n_mono, b)``."""

    def parts(m: int, n: int) -> list[tuple[int, ...]]:
        if n == 1:
            return [(m,)]
        return [(first, *rest) for first in range(m, -1, -1) for rest in parts(m - first, n - 1)]

    rows = [alpha for m in range(degree + 1) for alpha in parts(m, b)]
    return np.asarray(rows, dtype=int).reshape(-1, b)


def _logit_lqg(theta: np.ndarray) -> np.ndarray:
    """Inverse of ``s(x) = −1/(1 + eˣ)`` on ``(−1, 0)``: ``x = log(1 + θ) − log(−θ)``."""
    return np.log1p(theta) - np.log(-theta)


@dataclass(frozen=True, kw_only=True)
class PolynomialManifold:
    """``θ_j = s(p_j(t))``, ``p_j`` a complete polynomial of total degree ``degree`` on the
    ``b``-simplex, optionally squashed by the LQG sigmoid and pinned at the vertex values
    ``vertex_theta[b + 1, dim]`` (row ``i`` at vertex ``v_i``; any array-like, stored as a tuple of
    tuples so that the manifold stays hashable). See the module docstring.
    """

    b: int
    degree: int
    dim: int
    squash: Squash = "none"
    vertex_theta: tuple[tuple[float, ...], ...] | np.ndarray | None = None
    _alpha: np.ndarray = field(init=False, repr=False, compare=False)
    _A: np.ndarray = field(init=False, repr=False, compare=False)
    _X: np.ndarray = field(init=False, repr=False, compare=False)
    _C: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        if int(self.b) != self.b or self.b < 1:
            raise ValueError(f"simplex dimension b must be an integer >= 1, got {self.b}")
        if int(self.degree) != self.degree or self.degree < 0:
            raise ValueError(f"polynomial degree must be an integer >= 0, got {self.degree}")
        if int(self.dim) != self.dim or self.dim < 1:
            raise ValueError(f"manifold dimension d must be an integer >= 1, got {self.dim}")
        if self.squash not in ("none", "lqg_sigmoid"):
            raise ValueError(f"unknown squash {self.squash!r}; expected 'none' or 'lqg_sigmoid'")
        alpha = _exponents(self.b, self.degree)
        n_mono = alpha.shape[0]
        if self.vertex_theta is None:
            A = np.zeros((n_mono, self.dim))
            C = np.eye(n_mono)
            X = np.zeros((self.b + 1, self.dim))
        else:
            V = np.array(self.vertex_theta, dtype=float)
            if V.shape != (self.b + 1, self.dim):
                raise ValueError(
                    f"vertex_theta must have shape (b + 1, dim) = {(self.b + 1, self.dim)}, "
                    f"got {V.shape}"
                )
            if not np.all(np.isfinite(V)):
                raise ValueError("vertex_theta must be finite")
            if self.degree < 1:
                raise ValueError("a pinned polynomial needs degree >= 1 (b + 1 vertex values)")
            if self.squash == "lqg_sigmoid":
                if np.any(V <= -1.0) or np.any(V >= 0.0):
                    raise ValueError(
                        "with the LQG sigmoid the vertex values must lie in (-1, 0), got "
                        f"{V.tolist()}"
                    )
                X = _logit_lqg(V)
            else:
                X = V
            # fixed part: the affine interpolant x_0 (1 − Σ t) + Σ x_l t_l
            A = np.zeros((n_mono, self.dim))
            A[0] = X[0]
            A[1 : self.b + 1] = X[1:] - X[0]
            # free part: ψ_α = L[t^α] − t^α for |α| >= 2
            free = np.flatnonzero(alpha.sum(axis=1) >= 2)
            C = np.zeros((n_mono, free.size))
            C[free, np.arange(free.size)] = -1.0
            for f, a in enumerate(free):
                nz = np.flatnonzero(alpha[a])
                if nz.size == 1:  # pure power t_l^m: its value at e_l is 1
                    C[1 + nz[0], f] += 1.0
            object.__setattr__(self, "vertex_theta", tuple(tuple(map(float, r)) for r in V))
        object.__setattr__(self, "_alpha", alpha)
        object.__setattr__(self, "_A", A)
        object.__setattr__(self, "_X", X)
        object.__setattr__(self, "_C", C)

    # ----------------------------------------------------------------------------- metadata
    @property
    def pinned(self) -> bool:
        return self.vertex_theta is not None

    @property
    def n_free(self) -> int:
        """Free coefficients per output coordinate (``k / d``)."""
        return self._C.shape[1]

    @property
    def n_params(self) -> int:
        return self.dim * self.n_free

    @property
    def exponents(self) -> np.ndarray:
        """Monomial exponents ``α`` ``(n_mono, b)`` in the order used by :meth:`coefficients`."""
        return self._alpha.copy()

    @property
    def free_exponents(self) -> np.ndarray:
        """Exponents labelling the free coefficients of one coordinate ``(F, b)``."""
        if not self.pinned:
            return self.exponents
        return self._alpha[self._alpha.sum(axis=1) >= 2].copy()

    @property
    def vertices(self) -> np.ndarray:
        return simplex_vertices(self.b)

    def coefficients(self, rho: np.ndarray) -> np.ndarray:
        """Monomial coefficients ``(n_mono, d)`` of the pre-squash polynomials ``p_j``."""
        rho = self._check_rho(rho)
        return self._A + self._C @ rho.reshape(self.dim, self.n_free).T

    def unpinned(self, rho: np.ndarray) -> tuple[PolynomialManifold, np.ndarray]:
        """The unpinned manifold of the same degree and squash, and its ``ρ`` at which it is
        this manifold at ``rho`` (the same polynomials): PMGA started there moves the vertices
        as well (``pin_vertices = false``, docs/methods.md §9)."""
        free = PolynomialManifold(b=self.b, degree=self.degree, dim=self.dim, squash=self.squash)
        return free, self.coefficients(rho).T.reshape(-1).copy()

    # ----------------------------------------------------------------------------- maps
    def phi(self, rho: np.ndarray, t: np.ndarray) -> np.ndarray:
        return self._jet(rho, t, order=0).theta

    def D_t(self, rho: np.ndarray, t: np.ndarray) -> np.ndarray:
        return self._jet(rho, t, order=1).D_t

    def D_rho(self, rho: np.ndarray, t: np.ndarray) -> np.ndarray:
        return self._jet(rho, t, order=1).D_rho

    def D_rho_D_t(self, rho: np.ndarray, t: np.ndarray) -> np.ndarray:
        return self._jet(rho, t, order=2).D_rho_D_t

    def jet(self, rho: np.ndarray, t: np.ndarray) -> ManifoldJet:
        """``φ``, ``D_t φ``, ``D_ρ φ`` and ``D_ρ D_t φ`` at once (shared work)."""
        return self._jet(rho, t, order=2)

    # ----------------------------------------------------------------------------- internals
    def _check_rho(self, rho: np.ndarray) -> np.ndarray:
        rho = np.asarray(rho, dtype=float)
        if rho.shape != (self.n_params,):
            raise ValueError(f"rho must have shape ({self.n_params},), got {rho.shape}")
        return rho

    def _check_t(self, t: np.ndarray) -> np.ndarray:
        t = np.asarray(t, dtype=float)
        if t.ndim != 2 or t.shape[1] != self.b:
            raise ValueError(f"t must have shape (N, b={self.b}), got {t.shape}")
        return t

    def _monomials(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``M[N, n_mono] = t^α`` and ``dM[N, n_mono, b] = ∂t^α/∂t_l``."""
        alpha = self._alpha
        powers = t[:, :, None] ** np.arange(self.degree + 1)  # (N, b, degree + 1)
        cols = np.arange(self.b)[None, :]
        G = powers[:, cols, alpha]  # (N, n_mono, b): t_l^{α_l}
        Gd = alpha * powers[:, cols, np.maximum(alpha - 1, 0)]  # α_l t_l^{α_l − 1}
        M = G.prod(axis=-1)
        dM = np.empty_like(G)
        for l in range(self.b):
            dM[..., l] = Gd[..., l] * np.delete(G, l, axis=-1).prod(axis=-1)
        return M, dM

    def _squash(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``s(x)``, ``s'(x)``, ``s''(x)``."""
        if self.squash == "none":
            return x, np.ones_like(x), np.zeros_like(x)
        from scipy.special import expit  # deferred: scipy.special, for the LQG's sigmoid only

        u = expit(-x)  # 1 / (1 + eˣ)
        ds = u * (1.0 - u)
        return -u, ds, -ds * (1.0 - 2.0 * u)

    def _jet(self, rho: np.ndarray, t: np.ndarray, *, order: int) -> ManifoldJet:
        # p = a(t) + ψ(t) Rᵀ, with a evaluated in barycentric form so that the pinned vertex
        # values are reproduced exactly in floating point (ψ is exactly 0 at the vertices).
        R = self._check_rho(rho).reshape(self.dim, self.n_free)
        t = self._check_t(t)
        M, dM = self._monomials(t)
        bary = barycentric(t)  # (N, b + 1)
        psi = M @ self._C  # (N, F)
        p = bary @ self._X + psi @ R.T  # (N, d)
        s, ds, d2s = self._squash(p)
        if order == 0:
            return ManifoldJet(s, None, None, None)  # type: ignore[arg-type]
        eye = np.eye(self.dim)
        n = t.shape[0]
        dpsi = np.einsum("nmb,mf->nfb", dM, self._C)  # (N, F, b)
        da = (self._X[1:] - self._X[0]).T  # (d, b), constant in t
        dp = da[None] + np.einsum("nfb,jf->njb", dpsi, R)  # (N, d, b)
        D_t = ds[..., None] * dp
        E = ds[:, :, None] * psi[:, None, :]  # ∂θ_j/∂ρ_{j,f}
        D_rho = np.einsum("njf,jk->njkf", E, eye).reshape(n, self.dim, self.n_params)
        if order == 1:
            return ManifoldJet(s, D_t, D_rho, None)  # type: ignore[arg-type]
        E2 = (d2s[:, :, None, None] * dp[:, :, :, None]) * psi[:, None, None, :] + ds[
            :, :, None, None
        ] * dpsi.transpose(0, 2, 1)[:, None]  # (N, d, b, F)
        D_rho_D_t = np.einsum("njlf,jk->njlkf", E2, eye).reshape(n, self.dim, self.b, self.n_params)
        return ManifoldJet(s, D_t, D_rho, D_rho_D_t)


# --------------------------------------------------------------------------------- integration
_KINDS = {1: ("trapezoid", "gauss", "sobol"), 2: ("grid", "gauss", "sobol")}


def simplex_points(b: int, n: int, kind: str | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Deterministic integration nodes ``t[N, b]`` and weights ``w[N]`` on the ``b``-simplex,
    ``Σ w = vol(T) = 1/b!``, so that ``∫_T f(t) dt ≈ Σ_n w_n f(t_n)``.

    ``n`` is the number of nodes. Kinds (default first):

    * ``b = 1``: ``"trapezoid"`` (``n ≥ 2`` equispaced nodes on ``[0, 1]``, end weights halved;
      exact for degree 1, error ``O(n⁻²)``; the reference code used 512); ``"gauss"``
      (Gauss–Legendre, exact for degree ``2n − 1``); ``"sobol"``.
    * ``b = 2``: ``"grid"`` (the regular triangular grid ``(i/m, j/m)``, ``i + j ≤ m``, so
      ``n = (m + 1)(m + 2)/2`` must be a triangular number; weights = integral of the piecewise
      linear interpolant: exact for degree 1, error ``O(m⁻²)``); ``"gauss"`` (collapsed
      Gauss–Legendre ``t = (x, (1 − x) y)`` with ``√n`` nodes per axis, ``n`` a perfect square;
      exact for degree ``2√n − 2``); ``"sobol"``.
    * ``"sobol"`` (any ``b``): the unscrambled Sobol' sequence, mapped onto the simplex by
      ``t = (√u₁ (1 − u₂), √u₁ u₂)`` for ``b = 2`` and by sorted spacings otherwise; equal
      weights. A power of two ``n`` gives a balanced net.
    """
    if int(b) != b or b < 1:
        raise ValueError(f"simplex dimension b must be an integer >= 1, got {b}")
    if int(n) != n or n < 1:
        raise ValueError(f"number of nodes n must be an integer >= 1, got {n}")
    valid = _KINDS.get(b, ("sobol",))
    kind = valid[0] if kind is None else kind
    if kind not in valid:
        raise ValueError(f"unknown kind {kind!r} for b = {b}; expected one of {valid}")
    vol = 1.0 / math.factorial(b)
    if kind == "sobol":
        with warnings.catch_warnings():
            warnings.filterwarnings("ignore", message=".*balance properties.*")
            from scipy.stats import qmc  # deferred: scipy.stats takes ~1 s to import

            u = qmc.Sobol(d=max(b, 1), scramble=False).random(n)
        if b == 1:
            t = u
        elif b == 2:
            r = np.sqrt(u[:, 0])
            t = np.column_stack([r * (1.0 - u[:, 1]), r * u[:, 1]])
        else:
            s = np.sort(u, axis=1)
            t = np.diff(np.column_stack([np.zeros(n), s]), axis=1)
        return t, np.full(n, vol / n)
    if kind == "trapezoid":
        if n < 2:
            raise ValueError(f"the trapezoid rule needs n >= 2 nodes, got {n}")
        t = np.linspace(0.0, 1.0, n)[:, None]
        w = np.full(n, 1.0 / (n - 1))
        w[[0, -1]] *= 0.5
        return t, w
    if kind == "gauss" and b == 1:
        x, w = _gauss01(n)
        return x[:, None], w
    if kind == "gauss":
        m = math.isqrt(n)
        if m * m != n:
            raise ValueError(f"kind 'gauss' on the triangle needs a perfect square n, got {n}")
        x, w = _gauss01(m)
        X, Y = np.meshgrid(x, x, indexing="ij")
        W = np.outer(w, w) * (1.0 - X)
        t = np.column_stack([X.ravel(), ((1.0 - X) * Y).ravel()])
        return t, W.ravel()
    # kind == "grid", b == 2
    m = (math.isqrt(8 * n + 1) - 3) // 2
    if (m + 1) * (m + 2) // 2 != n or m < 1:
        lo = max(m, 1)
        raise ValueError(
            "kind 'grid' needs a triangular number n = (m + 1)(m + 2)/2 with m >= 1, got "
            f"{n}; nearest: {(lo + 1) * (lo + 2) // 2} or {(lo + 2) * (lo + 3) // 2}"
        )
    return _triangle_grid(m)


def _gauss01(n: int) -> tuple[np.ndarray, np.ndarray]:
    x, w = np.polynomial.legendre.leggauss(n)
    return 0.5 * (x + 1.0), 0.5 * w


def _triangle_grid(m: int) -> tuple[np.ndarray, np.ndarray]:
    """Nodes ``(i/m, j/m)``, ``i + j ≤ m`` (``i`` major), with piecewise-linear cubature weights."""
    ij = np.array([(i, j) for i in range(m + 1) for j in range(m + 1 - i)])
    index = -np.ones((m + 1, m + 1), dtype=int)
    index[ij[:, 0], ij[:, 1]] = np.arange(ij.shape[0])
    tris = []
    for i in range(m):
        for j in range(m - i):
            tris.append((index[i, j], index[i + 1, j], index[i, j + 1]))
            if i + j <= m - 2:
                tris.append((index[i + 1, j], index[i, j + 1], index[i + 1, j + 1]))
    w = np.zeros(ij.shape[0])
    np.add.at(w, np.asarray(tris).ravel(), 1.0 / (6.0 * m * m))  # (area 1/(2m²)) / 3
    return ij / m, w


def simplex_sample(b: int, n: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """``n`` points uniform on the ``b``-simplex and the Monte-Carlo weights ``vol(T)/n``
    (the sampled setting draws a few random ``t`` per iteration, docs/methods.md §9)."""
    if int(b) != b or b < 1:
        raise ValueError(f"simplex dimension b must be an integer >= 1, got {b}")
    t = rng.dirichlet(np.ones(b + 1), size=n)[:, :b]
    return t, np.full(n, 1.0 / (math.factorial(b) * n))


# --------------------------------------------------------------------------------- descriptions
def describe_manifold(manifold: Any) -> dict[str, Any]:
    """JSON-able ``{"class": name, "args": constructor keywords}`` of a :class:`PolynomialManifold`."""
    if not isinstance(manifold, PolynomialManifold):
        return {"class": type(manifold).__name__, "args": None}
    V = manifold.vertex_theta
    return {
        "class": "PolynomialManifold",
        "args": {
            "b": int(manifold.b),
            "degree": int(manifold.degree),
            "dim": int(manifold.dim),
            "squash": str(manifold.squash),
            "vertex_theta": None if V is None else [list(map(float, r)) for r in V],
        },
    }


def manifold_from_description(desc: Mapping[str, Any]) -> PolynomialManifold:
    """Rebuild the manifold described by :func:`describe_manifold`."""
    if desc.get("class") != "PolynomialManifold" or desc.get("args") is None:
        raise ValueError(f"cannot rebuild manifold {desc.get('class')!r}")
    return PolynomialManifold(**desc["args"])
