"""MO-LQG closed forms (docs/methods.md §1, §10) against finite differences, check values and scipy."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg

from conftest import central_diff
from mopg.domains.lqg import LQG, UnstableGainError
from mopg.domains.lqg_oracle import ExactLQGOracle


def random_stable_theta(q: int, structure: str, n: int, seed: int) -> np.ndarray:
    """Random gains around −0.5 I that are comfortably stable."""
    rng = np.random.default_rng(seed)
    if structure == "diagonal":
        return rng.uniform(-0.9, -0.1, size=(n, q))
    K = -0.5 * np.eye(q) + 0.08 * rng.standard_normal((n, q, q))
    return K.transpose(0, 2, 1).reshape(n, q * q)  # column-major vec


@pytest.mark.parametrize("q", [2, 3, 5])
@pytest.mark.parametrize("structure", ["diagonal", "full"])
def test_derivatives_match_central_differences(q: int, structure: str) -> None:
    dom = LQG(q)
    theta = random_stable_theta(q, structure, n=4, seed=10 * q + len(structure))
    J, DJ, HJ = dom.exact(theta, structure, order=2)
    fd_DJ = central_diff(lambda t: dom.exact(t, structure, order=0)[0], theta, 1e-5)
    fd_HJ = central_diff(lambda t: dom.exact(t, structure, order=1)[1], theta, 1e-5)
    np.testing.assert_allclose(DJ, fd_DJ, rtol=1e-6, atol=1e-6 * np.abs(DJ).max())
    np.testing.assert_allclose(HJ, fd_HJ, rtol=1e-6, atol=1e-6 * np.abs(HJ).max())
    assert J.shape == (4, q) and DJ.shape == (4, q, theta.shape[1])
    assert HJ.shape == (4, q, theta.shape[1], theta.shape[1])
    np.testing.assert_allclose(HJ, HJ.swapaxes(-1, -2), atol=1e-9 * np.abs(HJ).max())


@pytest.mark.parametrize("q", [2, 3])
def test_diagonal_closed_form_equals_full_lyapunov_path(q: int) -> None:
    dom = LQG(q)
    k = random_stable_theta(q, "diagonal", n=3, seed=q)
    full = np.stack([np.diag(row).reshape(-1, order="F") for row in k])
    Jd, DJd, HJd = dom.exact(k, "diagonal", order=2)
    Jf, DJf, HJf = dom.exact(full, "full", order=2)
    diag_idx = [j * q + j for j in range(q)]
    np.testing.assert_allclose(Jf, Jd, rtol=1e-12)
    np.testing.assert_allclose(DJf[..., diag_idx], DJd, rtol=1e-10, atol=1e-10)
    np.testing.assert_allclose(HJf[..., diag_idx, :][..., diag_idx], HJd, rtol=1e-9, atol=1e-9)


def test_check_values_two_objectives() -> None:
    dom = LQG(2)
    J = dom.exact(np.array([[-0.5, -0.5]]), "diagonal", order=0)[0]
    np.testing.assert_allclose(J, [[-185.806, -185.806]], atol=5e-4)
    k = dom.weighted_sum_gains(np.array([[1.0, 0.0]]))
    np.testing.assert_allclose(k, [[-0.89908, -0.24025]], atol=5e-6)
    J1 = dom.exact(k, "diagonal", order=0)[0]
    np.testing.assert_allclose(J1, [[-152.369, -306.503]], atol=5e-4)
    # the single-objective optimum is stationary for its own objective
    DJ = dom.exact(k, "diagonal", order=1)[1]
    assert np.abs(DJ[0, 0]).max() < 1e-9


def test_check_values_three_objectives() -> None:
    dom = LQG(3)
    k = dom.weighted_sum_gains(np.array([[1.0, 0.0, 0.0]]))
    np.testing.assert_allclose(k, [[-0.89908, -0.24025, -0.24025]], atol=5e-6)
    J = dom.exact(k, "diagonal", order=0)[0]
    np.testing.assert_allclose(J, [[-195.838, -349.972, -349.972]], atol=5e-4)


def test_riccati_gain_matches_scipy_dare() -> None:
    dom = LQG(3)
    rng = np.random.default_rng(0)
    w = rng.dirichlet(np.ones(3), size=5)
    k = dom.weighted_sum_gains(w)
    g = dom.gamma
    for wi, ki in zip(w, k, strict=True):
        Qw = np.einsum("i,iab->ab", wi, dom.Q)
        Rw = np.einsum("i,iab->ab", wi, dom.R)
        # discounted LQR  ==  undiscounted with A = B = sqrt(gamma) I
        A = B = np.sqrt(g) * np.eye(3)
        P = scipy.linalg.solve_discrete_are(A, B, Qw, Rw)
        K = -np.linalg.solve(Rw + B.T @ P @ B, B.T @ P @ A)
        np.testing.assert_allclose(np.diag(K), ki, rtol=1e-9)
        np.testing.assert_allclose(K - np.diag(np.diag(K)), 0.0, atol=1e-12)


@pytest.mark.parametrize("q", [2, 3])
def test_weighted_sum_gain_maximises_scalarised_return(q: int) -> None:
    """Each WS gain is a stationary point of wᵀJ even for full K (the noise does not matter)."""
    dom = LQG(q)
    w = np.random.default_rng(q).dirichlet(np.ones(q), size=4)
    k = dom.weighted_sum_gains(w)
    full = np.stack([np.diag(row).reshape(-1, order="F") for row in k])
    DJ = dom.exact(full, "full", order=1)[1]
    grad = np.einsum("pi,pid->pd", w, DJ)
    assert np.abs(grad).max() < 1e-8


def test_weighted_sum_front_sizes() -> None:
    w2, _, J2 = LQG(2).weighted_sum_front()
    w3, _, J3 = LQG(3).weighted_sum_front()
    assert J2.shape == (1001, 2) and J3.shape == (5151, 3)
    np.testing.assert_allclose(w2.sum(1), 1.0)
    np.testing.assert_allclose(w3.sum(1), 1.0)
    assert (w3 >= 0).all() and np.isclose(
        w3[:, 0], 0.0
    ).sum() == 101  # zeros kept (docs/methods.md §14)


@pytest.mark.parametrize("structure", ["diagonal", "full"])
def test_unstable_gain_is_refused(structure: str) -> None:
    dom = LQG(2)
    theta = np.array([[1.0, 1.0]]) if structure == "diagonal" else np.array([[1.0, 0, 0, 1.0]])
    with pytest.raises(UnstableGainError, match="unstable LQG gain"):
        dom.exact(theta, structure)
    # the boundary |1 + k| = 1/sqrt(gamma) is refused too, just inside is finite
    edge = 1.0 / np.sqrt(dom.gamma) - 1.0
    with pytest.raises(UnstableGainError):
        dom.exact(np.array([[edge, -0.5]]), "diagonal")
    J = dom.exact(np.array([[edge - 1e-6, -0.5]]), "diagonal", order=0)[0]
    assert np.isfinite(J).all()


def test_finite_horizon_converges_to_closed_form() -> None:
    dom = LQG(2)
    theta = random_stable_theta(2, "full", n=3, seed=7)
    J = dom.exact(theta, "full", order=0)[0]
    J50 = dom.finite_horizon(theta, "full")
    J2000 = dom.finite_horizon(theta, "full", horizon=2000)
    np.testing.assert_allclose(J2000, J, rtol=1e-10)
    # truncation removes at most gamma^50 of the return's magnitude (plus the noise terms)
    assert np.all(J50 > J) and np.all(np.abs(J50 - J) < 0.01 * np.abs(J))


def test_simulator_step_matches_matrix_form() -> None:
    dom = LQG(3)
    rng = np.random.default_rng(1)
    s, a = rng.standard_normal((5, 3)), rng.standard_normal((5, 3))
    s2, r = dom.step(s, a, rng)
    ref = -(np.einsum("na,iab,nb->ni", s, dom.Q, s) + np.einsum("na,iab,nb->ni", a, dom.R, a))
    np.testing.assert_allclose(r, ref, rtol=1e-12)
    np.testing.assert_allclose(s2, s + a)


def test_exact_oracle_interface() -> None:
    oracle = ExactLQGOracle(LQG(2), "full")
    est = oracle(np.array([-0.5, 0, 0, -0.5]), order=2)
    assert est.J.shape == (1, 2) and est.DJ.shape == (1, 2, 4) and est.HJ.shape == (1, 2, 4, 4)
    assert est.samples == 0
    assert oracle.dim == 4 and oracle.n_obj == 2


def test_paper_utopia_antiutopia() -> None:
    np.testing.assert_array_equal(LQG(2).utopia, [-150, -150])
    np.testing.assert_array_equal(LQG(3).antiutopia, [-360, -360, -360])
    # beyond the paper: the box still contains the exact extreme points
    dom = LQG(5)
    ext = dom.extreme_points()
    assert np.all(ext <= dom.utopia) and np.all(ext >= dom.antiutopia)


@pytest.mark.parametrize("q", [2, 3, 9])
def test_step_transposed_equals_step_bit_for_bit(q: int) -> None:
    dom = LQG(q)
    rng = np.random.default_rng(q)
    s = rng.standard_normal((3, 7, q)) * 10.0
    a = rng.standard_normal((3, 7, q)) * 10.0
    s1, r = dom.step(s.reshape(-1, q), a.reshape(-1, q), rng)
    s1t, rt = dom.step_transposed(s.transpose(0, 2, 1).copy(), a.transpose(0, 2, 1).copy())
    assert s1t.transpose(0, 2, 1).reshape(-1, q).tobytes() == s1.tobytes()
    assert np.ascontiguousarray(rt.transpose(0, 2, 1)).reshape(-1, q).tobytes() == r.tobytes()
