"""Min-norm Pareto direction (docs/methods.md §5) against a general QP solver and a brute-force twin."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from qpsolvers import solve_qp

from mopg.directions import min_norm_weights, pareto_direction


def qp_reference(DJ: np.ndarray) -> np.ndarray:
    """min ‖Σ λ_i g_i‖² on the simplex with quadprog (a different solver than mopg's DAQP)."""
    out = []
    for g in DJ:
        G = g @ g.T
        s = max(np.abs(np.diag(G)).max(), 1e-300)
        lam = solve_qp(
            2 * G / s + 1e-10 * np.eye(len(G)),
            np.zeros(len(G)),
            G=-np.eye(len(G)),
            h=np.zeros(len(G)),
            A=np.ones((1, len(G))),
            b=np.ones(1),
            solver="quadprog",
        )
        out.append(lam)
    return np.array(out)


def sq_norm(lam: np.ndarray, DJ: np.ndarray) -> np.ndarray:
    return (np.einsum("pi,pid->pd", lam, DJ) ** 2).sum(-1)


def gradients(q: int, d: int, kind: str, seed: int, n: int = 40) -> np.ndarray:
    """Random gradients; 'vertex' shares a dominant common component (one gradient in the hull
    is the answer), 'edge' makes two gradients nearly opposite with the rest far out."""
    rng = np.random.default_rng(seed)
    DJ = rng.standard_normal((n, q, d))
    if kind == "vertex":
        DJ += 4.0 * rng.standard_normal((n, 1, d))
    elif kind == "edge":
        DJ[:, 1] = -DJ[:, 0] * rng.uniform(0.5, 2.0, size=(n, 1)) + 0.1 * rng.standard_normal(
            (n, d)
        )
        DJ[:, 2:] += 5.0 * DJ[:, :1]
    return DJ


@pytest.mark.parametrize("q", [2, 3, 4])
@pytest.mark.parametrize("kind", ["random", "vertex", "edge"])
@pytest.mark.parametrize("d", [2, 5])
def test_matches_general_qp_solver(q: int, kind: str, d: int) -> None:
    if kind == "edge" and q == 2:
        kind = "random"
    DJ = gradients(q, d, kind, seed=q * 100 + d)
    lam = min_norm_weights(DJ)
    ref = qp_reference(DJ)
    assert np.allclose(lam.sum(1), 1.0) and (lam >= 0).all()
    # same optimal value (the minimiser can be non-unique when gradients are dependent)
    np.testing.assert_allclose(sq_norm(lam, DJ), sq_norm(ref, DJ), rtol=1e-6, atol=1e-9)
    if kind == "vertex":
        assert (lam.max(1) > 1 - 1e-9).any(), "vertex solutions expected in this family"
    if kind == "edge":
        assert ((lam > 1e-9).sum(1) == 2).any(), "edge solutions expected in this family"


@given(
    q=st.integers(2, 4),
    d=st.integers(1, 6),
    seed=st.integers(0, 2**31 - 1),
)
@settings(max_examples=60, derandomize=True, deadline=None)
def test_optimality_conditions(q: int, d: int, seed: int) -> None:
    """KKT: every gradient has inner product with the direction ≥ ‖direction‖² (up to rounding),
    with equality on the support — so the direction improves every objective."""
    DJ = np.random.default_rng(seed).standard_normal((3, q, d)) * 10.0 ** np.random.default_rng(
        seed + 1
    ).uniform(-3, 3)
    for solver in ("closed", "enumerate", "qp") if q == 2 else ("enumerate", "qp"):
        direction, lam = pareto_direction(DJ, solver=solver)
        nrm2 = (direction**2).sum(-1)
        inner = np.einsum("pid,pd->pi", DJ, direction)
        scale = (DJ**2).sum(-1).max(-1)
        assert np.all(inner >= nrm2[:, None] - 1e-6 * scale[:, None]), (seed, solver)
        support = lam > 1e-6
        gap = np.abs(inner - nrm2[:, None])[support]
        assert np.all(gap <= 1e-6 * np.repeat(scale, q).reshape(-1, q)[support]), (seed, solver)


def test_closed_form_equals_enumeration_q2() -> None:
    DJ = gradients(2, 3, "random", seed=5, n=200)
    a = min_norm_weights(DJ, solver="closed")
    b = min_norm_weights(DJ, solver="enumerate")
    np.testing.assert_allclose(sq_norm(a, DJ), sq_norm(b, DJ), rtol=1e-10, atol=1e-12)


def test_constrained_not_unconstrained_q3() -> None:
    """docs/methods.md §14: the foot of the perpendicular outside the triangle must not be returned."""
    g = np.array([[[1.0, 0.0], [0.0, 1.0], [2.0, 2.0]]])  # the hull's closest point is on an edge
    lam = min_norm_weights(g)
    np.testing.assert_allclose(lam, [[0.5, 0.5, 0.0]], atol=1e-12)
    d, _ = pareto_direction(g)
    np.testing.assert_allclose(d, [[0.5, 0.5]], atol=1e-12)


def test_pareto_stationary_point_has_zero_direction() -> None:
    g = np.array([[[1.0, 2.0, 0.0], [-2.0, -4.0, 0.0]]])
    d, lam = pareto_direction(g)
    np.testing.assert_allclose(d, 0.0, atol=1e-12)
    np.testing.assert_allclose(lam, [[2 / 3, 1 / 3]], atol=1e-12)


def test_normalize_uses_unit_gradients() -> None:
    g = np.array([[[100.0, 0.0], [0.0, 1.0]]])
    d, lam = pareto_direction(g, normalize=True)
    np.testing.assert_allclose(lam, [[0.5, 0.5]])
    np.testing.assert_allclose(d, [[0.5, 0.5]])
