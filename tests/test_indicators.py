"""PMGA indicators (docs/methods.md §9): values, exact gradients, sign invariance, Pareto-norm on the LQG."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from conftest import central_diff
from mopg.domains.lqg import LQG
from mopg.indicators import (
    Antiutopia,
    AntiutopiaUtopia,
    Hypervolume,
    Mixed,
    ParetoNorm,
    Utopia,
    _min_norm_weights_q2,
)

P_U, P_AU = np.array([-150.0, -150.0]), np.array([-310.0, -310.0])
P_U3, P_AU3 = np.full(3, -195.0), np.full(3, -360.0)


def j_only(p_U: np.ndarray, p_AU: np.ndarray) -> list:
    return [
        Utopia(p_U),
        Antiutopia(p_AU),
        Mixed(p_U, p_AU),
        Mixed(p_U, p_AU, beta1=2.5, beta2=0.3),
        AntiutopiaUtopia(p_U, p_AU, beta=0.7),
    ]


def close(exact: np.ndarray, approx: np.ndarray, rtol: float = 1e-6) -> None:
    scale = max(float(np.abs(exact).max(initial=0.0)), 1e-300)
    np.testing.assert_allclose(exact, approx, rtol=rtol, atol=rtol * scale)


@pytest.mark.parametrize("q", [2, 3])
@pytest.mark.parametrize("which", range(5))
def test_gradients_match_central_differences(q: int, which: int) -> None:
    p_U, p_AU = (P_U, P_AU) if q == 2 else (P_U3, P_AU3)
    ind = j_only(p_U, p_AU)[which]
    J = np.random.default_rng(10 * q + which).uniform(-380.0, -140.0, (7, q))
    I, g = ind.value_and_grad(J)
    assert I.shape == (7,) and g.shape == (7, q)
    close(g, central_diff(lambda x: ind.value_and_grad(x)[0], J, 1e-3))


def test_values_by_hand() -> None:
    J = np.array([[-150.0, -310.0], [-200.0, -250.0]])
    dU = ((J / P_U - 1) ** 2).sum(1)
    dA = ((J / P_AU - 1) ** 2).sum(1)
    np.testing.assert_allclose(Utopia(P_U).value_and_grad(J)[0], -dU)
    np.testing.assert_allclose(Antiutopia(P_AU).value_and_grad(J)[0], dA)
    np.testing.assert_allclose(Mixed(P_U, P_AU).value_and_grad(J)[0], dA / dU - 1)
    np.testing.assert_allclose(
        AntiutopiaUtopia(P_U, P_AU, 0.5).value_and_grad(J)[0], dA * (1 - 0.5 * dU)
    )
    # the utopia indicator is maximal (zero, with zero gradient) at the utopia point itself
    I, g = Utopia(P_U).value_and_grad(P_U[None])
    assert I[0] == 0.0 and np.all(g == 0.0)


def test_antiutopia_utopia_prefers_accurate_wide_points() -> None:
    """Closer to utopia at equal distance from antiutopia → larger; and vice versa."""
    ind = AntiutopiaUtopia(P_U, P_AU, beta=1.0)
    near_u = np.array([[-160.0, -160.0]])
    far_u = np.array([[-200.0, -200.0]])
    assert ind.value_and_grad(near_u)[0] > ind.value_and_grad(far_u)[0]
    # the gradient points towards the utopia (both objectives should increase)
    assert np.all(ind.value_and_grad(far_u)[1] > 0)
    assert np.all(Mixed(P_U, P_AU).value_and_grad(far_u)[1] > 0)


points = st.lists(st.floats(-1e3, -1.0), min_size=3, max_size=3)


@settings(derandomize=True, max_examples=100, deadline=None)
@given(J=st.lists(points, min_size=1, max_size=4), p_U=points, p_AU=points, which=st.integers(0, 4))
def test_property_sign_invariance(J, p_U, p_AU, which) -> None:
    """Reward form (J, p ≤ 0) and cost form (signs flipped) give the same indicator values;
    gradients w.r.t. the cost flip sign."""
    J, p_U, p_AU = np.array(J), np.array(p_U), np.array(p_AU)
    if np.any(np.isclose(J, p_U[None], rtol=1e-6).all(axis=1)):
        return  # the mixed indicator is infinite at the utopia itself
    reward, cost = j_only(p_U, p_AU)[which], j_only(-p_U, -p_AU)[which]
    I_r, g_r = reward.value_and_grad(J)
    I_c, g_c = cost.value_and_grad(-J)
    np.testing.assert_allclose(I_c, I_r, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(g_c, -g_r, rtol=1e-12, atol=1e-15)


def test_value_and_grad_theta_chains_through_DJ() -> None:
    lqg = LQG(2)
    theta = np.array([[-0.5, -0.7], [-0.3, -0.9]])
    J, DJ, _ = lqg.exact(theta, "diagonal", order=1)
    for ind in j_only(P_U, P_AU):
        _, g = ind.value_and_grad_theta(J, DJ)
        fd = central_diff(
            lambda x, ind=ind: ind.value_and_grad(lqg.exact(x, "diagonal", order=0)[0])[0],
            theta,
            1e-6,
        )
        close(g, fd)
        assert not ind.uses_jacobian


def test_input_validation() -> None:
    with pytest.raises(ValueError, match="non-zero"):
        Utopia([0.0, -1.0])
    with pytest.raises(ValueError, match="same length"):
        Mixed(P_U, P_AU3)
    with pytest.raises(ValueError, match="shape"):
        Antiutopia(P_AU).value_and_grad(np.zeros((3, 3)))
    with pytest.raises(ValueError, match="q = 2 only"):
        ParetoNorm(P_AU3)
    with pytest.raises(ValueError, match="needs HJ"):
        ParetoNorm(P_AU).value_and_grad_theta(np.full((1, 2), -200.0), np.ones((1, 2, 2)))
    assert hash(Mixed(P_U, P_AU)) == hash(Mixed(tuple(P_U), list(P_AU)))


# ------------------------------------------------------------------------------- Pareto norm
def test_min_norm_weights_q2_against_a_fine_grid() -> None:
    rng = np.random.default_rng(0)
    G = rng.standard_normal((200, 2, 3))
    G[:50, 1] = G[:50, 0] * 3.0  # parallel gradients: clipped at a vertex
    lam = _min_norm_weights_q2(G)
    grid = np.linspace(0, 1, 20001)
    V = grid[None, :, None] * G[:, None, 0] + (1 - grid)[None, :, None] * G[:, None, 1]
    best = np.linalg.norm(V, axis=2).min(axis=1)
    ours = np.linalg.norm(np.einsum("nq,nqd->nd", lam, G), axis=1)
    assert np.all(ours <= best + 1e-12)
    assert np.all(ours >= best - 1e-6 * (1 + best))
    assert np.allclose(lam.sum(1), 1) and np.all(lam >= 0)
    same = np.repeat(G[:1, :1], 2, axis=1)
    np.testing.assert_allclose(_min_norm_weights_q2(same), [[0.5, 0.5]])


def lqg_thetas(q: int, n: int, seed: int) -> np.ndarray:
    return np.random.default_rng(seed).uniform(-1.2, -0.05, (n, q))


@pytest.mark.parametrize(("normalize", "squared"), list(itertools.product((True, False), repeat=2)))
def test_pareto_norm_theta_gradient_on_the_exact_lqg(normalize: bool, squared: bool) -> None:
    lqg = LQG(2)
    theta = lqg_thetas(2, 40, 1)
    ind = ParetoNorm(P_AU, beta=0.8, normalize=normalize, squared=squared)
    J, DJ, HJ = lqg.exact(theta, "diagonal", order=2)
    I, g = ind.value_and_grad(J, DJ, HJ)
    assert I.shape == (40,) and g.shape == (40, 2) and ind.uses_jacobian

    def value(x: np.ndarray) -> np.ndarray:
        Jx, DJx, _ = lqg.exact(x, "diagonal", order=1)
        return ind.value_and_partials(Jx, DJx)[0]

    np.testing.assert_allclose(value(theta), I)
    close(g, central_diff(value, theta, 1e-6), rtol=1e-6)
    if not normalize:  # the sample exercises both the clipped and the interior closed form
        lam = _min_norm_weights_q2(DJ)
        assert np.any((lam[:, 0] > 0) & (lam[:, 0] < 1)) and np.any(
            (lam[:, 0] == 0) | (lam[:, 0] == 1)
        )


def test_pareto_norm_partials_against_finite_differences_in_DJ() -> None:
    rng = np.random.default_rng(5)
    J = rng.uniform(-300, -160, (6, 2))
    DJ = rng.standard_normal((6, 2, 3))
    for normalize, squared in itertools.product((True, False), repeat=2):
        ind = ParetoNorm(P_AU, beta=0.4, normalize=normalize, squared=squared)
        _, gJ, gDJ = ind.value_and_partials(J, DJ)
        close(gJ, central_diff(lambda x, ind=ind: ind.value_and_partials(x, DJ)[0], J, 1e-3))
        flat = DJ.reshape(6, -1)
        fd = central_diff(
            lambda x, ind=ind: ind.value_and_partials(J, x.reshape(6, 2, 3))[0], flat, 1e-6
        )
        close(gDJ, fd.reshape(6, 2, 3))


def test_pareto_norm_reference_normalised_form() -> None:
    """With unit gradients the min-norm point is their midpoint: ‖(ĝ1 + ĝ2)/2‖."""
    lqg = LQG(2)
    theta = lqg_thetas(2, 5, 2)
    _, DJ, _ = lqg.exact(theta, "diagonal", order=1)
    P, _ = ParetoNorm(P_AU).pareto_norm(DJ)
    Gh = DJ / np.linalg.norm(DJ, axis=2, keepdims=True)
    np.testing.assert_allclose(P, np.linalg.norm(Gh.mean(axis=1), axis=1), rtol=1e-14)
    # on the Pareto front (weighted-sum optima) the gradients are opposite: I_P = 0
    _, k, _ = lqg.weighted_sum_front(10)
    _, DJ_front, _ = lqg.exact(k[1:-1], "diagonal", order=1)
    assert np.all(ParetoNorm(P_AU).pareto_norm(DJ_front)[0] < 1e-6)


def brute_force_min_norm(G: np.ndarray) -> np.ndarray:
    """Exact min-norm weights by enumerating the supports (slow, obvious; tests only)."""
    n, q, _ = G.shape
    out = np.zeros((n, q))
    for i in range(n):
        best = np.inf
        for r in range(1, q + 1):
            for S in itertools.combinations(range(q), r):
                Gs = G[i, list(S)]
                M = Gs @ Gs.T
                K = np.block([[M, np.ones((r, 1))], [np.ones((1, r)), np.zeros((1, 1))]])
                try:
                    sol = np.linalg.solve(K, np.r_[np.zeros(r), 1.0])
                except np.linalg.LinAlgError:
                    continue
                lam = sol[:r]
                if np.all(lam >= -1e-12):
                    val = np.linalg.norm(lam @ Gs)
                    if val < best:
                        best = val
                        out[i] = 0.0
                        out[i, list(S)] = np.maximum(lam, 0.0)
    return out


def test_pareto_norm_with_an_injected_solver_on_lqg3() -> None:
    lqg = LQG(3)
    theta = lqg_thetas(3, 8, 3)
    ind = ParetoNorm(P_AU3, beta=0.5, min_norm_weights=brute_force_min_norm)
    J, DJ, HJ = lqg.exact(theta, "diagonal", order=2)
    _, g = ind.value_and_grad(J, DJ, HJ)

    def value(x: np.ndarray) -> np.ndarray:
        Jx, DJx, _ = lqg.exact(x, "diagonal", order=1)
        return ind.value_and_partials(Jx, DJx)[0]

    close(g, central_diff(value, theta, 1e-6), rtol=1e-6)


# ------------------------------------------------------------------------- hypervolume (a set indicator)
def test_hypervolume_by_hand() -> None:
    h = Hypervolume((-0.5, -9.0), (-2.5, -11.0), margin=0.0)
    # normalised: (0.75, 0.25), (0.25, 0.75), (0.5, 0.5) and (0.45, 0.4), dominated by the third
    J = np.array([[-1.0, -10.5], [-2.0, -9.5], [-1.5, -10.0], [-1.6, -10.2]])
    value, grad = h.value_and_grad(J)
    assert value == pytest.approx(0.1875 + 0.125 + 0.0625)
    # ∂HV/∂z of a staircase point: the width / height of its own step; ÷ the box width 2
    np.testing.assert_allclose(grad, [[0.125, 0.125], [0.125, 0.125], [0.125, 0.125], [0, 0]],
                               atol=1e-8)  # fmt: skip
    np.testing.assert_allclose(h.contributions(J), [0.0625, 0.0625, 0.0325, 0.0], atol=1e-12)
    # a zero coordinate is a valid utopia here (J ⊘ p is not taken); bad points are refused
    assert Hypervolume((0.0, 0.0), (-1.0, -1.0), margin=0.0).value(np.array([[-0.5, -0.5]])) == 0.25
    for bad in (((0.0, 0.0), (0.0, -1.0)), ((0.0, np.nan), (-1.0, -1.0)), ((0.0,), (-1.0, -1.0))):
        with pytest.raises(ValueError):
            Hypervolume(*bad)
    # the margin moves the reference point beyond the antiutopia: a point on its edge counts
    edge = np.array([[-2.5, -9.5]])
    assert h.value(edge) == 0.0
    assert Hypervolume((-0.5, -9.0), (-2.5, -11.0), margin=0.1).value(edge) > 0.0


@pytest.mark.parametrize("q", [2, 3])
def test_hypervolume_gradient_matches_differences_of_the_value(q: int) -> None:
    rng = np.random.default_rng(q)
    p_U, p_AU = (P_U, P_AU) if q == 2 else (P_U3, P_AU3)
    h = Hypervolume(p_U, p_AU)
    J = p_AU + rng.uniform(0.05, 0.95, size=(12, q)) * (p_U - p_AU)
    value, grad = h.value_and_grad(J)
    fd = np.zeros_like(J)
    for n, i in itertools.product(range(J.shape[0]), range(q)):
        e = np.zeros_like(J)
        e[n, i] = 1e-4
        fd[n, i] = (h.value(J + e) - h.value(J - e)) / 2e-4
    np.testing.assert_allclose(grad, fd, rtol=1e-5, atol=1e-9)
    assert value == pytest.approx(h.value(J)) and np.all(grad >= 0.0)
    assert np.any(grad == 0.0) or q == 2  # 12 random 3-D points: some are dominated


@settings(max_examples=40, deadline=None)
@given(
    st.lists(st.tuples(st.floats(0.01, 0.99), st.floats(0.01, 0.99)), min_size=1, max_size=8),
    st.floats(0.05, 0.95),
)
def test_property_hypervolume_ignores_dominated_points(points, shrink) -> None:
    """A point dominated by one of the set changes neither the value nor the others' gradient,
    and gets no gradient itself."""
    h = Hypervolume(tuple(P_U), tuple(P_AU))
    J = P_AU + np.array(points) * (P_U - P_AU)
    worse = P_AU + shrink * (J[:1] - P_AU)  # strictly dominated by the first point
    v, g = h.value_and_grad(J)
    v2, g2 = h.value_and_grad(np.vstack([J, worse]))
    assert v2 == pytest.approx(v, abs=1e-12)
    np.testing.assert_allclose(g2[:-1], g, atol=1e-7)
    assert np.all(g2[-1] == 0.0) and np.all(g >= 0.0)
