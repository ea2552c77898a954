"""Policy manifolds and integration nodes (docs/methods.md §9): exact derivatives, pinning, presets."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from conftest import central_diff
from mopg.domains.lqg import LQG
from mopg.experiments.manifolds import lqg2_paper, lqg2_pinned, lqg3_pinned, reservoir
from mopg.experiments.manifolds import manifold as pmga_manifold
from mopg.manifolds import (
    PolynomialManifold,
    simplex_points,
    simplex_sample,
    simplex_vertices,
)

CASES = list(itertools.product((1, 2), (1, 2, 3), ("none", "lqg_sigmoid"), (False, True)))


def fd_rho(f, rho: np.ndarray, h: float) -> np.ndarray:
    """Central differences of ``f(rho[k]) -> X[...]``, stacked on a new last axis ``k``."""
    cols = []
    for i in range(rho.size):
        e = np.zeros(rho.size)
        e[i] = h
        cols.append((f(rho + e) - f(rho - e)) / (2.0 * h))
    return np.stack(cols, axis=-1) if cols else np.zeros((*f(rho).shape, 0))


def close(exact: np.ndarray, approx: np.ndarray, rtol: float = 1e-6) -> None:
    scale = max(float(np.abs(exact).max(initial=0.0)), 1e-12)
    np.testing.assert_allclose(exact, approx, rtol=rtol, atol=rtol * scale)


def make(b: int, degree: int, squash: str, pinned: bool, seed: int):
    rng = np.random.default_rng(seed)
    d = 3
    V = None
    if pinned:
        V = (
            rng.uniform(-0.95, -0.05, (b + 1, d))
            if squash != "none"
            else rng.normal(size=(b + 1, d))
        )
    man = PolynomialManifold(b=b, degree=degree, dim=d, squash=squash, vertex_theta=V)
    rho = 0.7 * rng.standard_normal(man.n_params)
    t, _ = simplex_sample(b, 6, rng)
    return man, rho, t, V


@pytest.mark.parametrize(("b", "degree", "squash", "pinned"), CASES)
def test_derivatives_match_central_differences(
    b: int, degree: int, squash: str, pinned: bool
) -> None:
    man, rho, t, _ = make(b, degree, squash, pinned, CASES.index((b, degree, squash, pinned)))
    jet = man.jet(rho, t)
    n, d, k = t.shape[0], man.dim, man.n_params
    assert jet.theta.shape == (n, d)
    assert jet.D_t.shape == (n, d, b)
    assert jet.D_rho.shape == (n, d, k)
    assert jet.D_rho_D_t.shape == (n, d, b, k)
    np.testing.assert_array_equal(man.phi(rho, t), jet.theta)
    np.testing.assert_array_equal(man.D_t(rho, t), jet.D_t)
    np.testing.assert_array_equal(man.D_rho(rho, t), jet.D_rho)
    np.testing.assert_array_equal(man.D_rho_D_t(rho, t), jet.D_rho_D_t)
    h = 1e-6
    close(jet.D_t, central_diff(lambda s: man.phi(rho, s), t, h))
    if k == 0:
        return
    close(jet.D_rho, fd_rho(lambda r: man.phi(r, t), rho, h))
    # the mixed derivative both ways: ∂/∂ρ of D_t and ∂/∂t of D_ρ
    close(jet.D_rho_D_t, fd_rho(lambda r: man.D_t(r, t), rho, h))
    close(jet.D_rho_D_t, central_diff(lambda s: man.D_rho(rho, s), t, h).transpose(0, 1, 3, 2))


@pytest.mark.parametrize(("b", "degree", "squash"), [(b, g, s) for b, g, s, p in CASES if p])
def test_pinned_manifold_hits_vertex_values(b: int, degree: int, squash: str) -> None:
    man, rho, _, V = make(b, degree, squash, True, 7)
    assert man.n_params == man.dim * (math.comb(degree + b, b) - b - 1)
    for r in (rho, np.zeros_like(rho), 50.0 * rho):
        if squash == "none":  # bitwise: ψ vanishes exactly at the vertices
            np.testing.assert_array_equal(man.phi(r, simplex_vertices(b)), V)
        else:  # up to the rounding of the logit / sigmoid round trip
            np.testing.assert_allclose(man.phi(r, simplex_vertices(b)), V, rtol=1e-14)


@settings(derandomize=True, max_examples=60, deadline=None)
@given(
    b=st.integers(1, 3),
    degree=st.integers(1, 4),
    squash=st.sampled_from(["none", "lqg_sigmoid"]),
    data=st.data(),
)
def test_property_pinning_is_exact_for_any_rho(b: int, degree: int, squash: str, data) -> None:
    d = 2
    lo, hi = (-0.999, -0.001) if squash != "none" else (-1e3, 1e3)
    flat = st.floats(lo, hi, allow_nan=False, allow_infinity=False)
    V = np.array(data.draw(st.lists(flat, min_size=(b + 1) * d, max_size=(b + 1) * d))).reshape(
        b + 1, d
    )
    man = PolynomialManifold(b=b, degree=degree, dim=d, squash=squash, vertex_theta=V)
    rho = np.array(
        data.draw(st.lists(st.floats(-1e3, 1e3), min_size=man.n_params, max_size=man.n_params))
    )
    np.testing.assert_allclose(man.phi(rho, simplex_vertices(b)), V, rtol=1e-12, atol=1e-12)


def test_unpinned_polynomial_is_the_monomial_expansion() -> None:
    man = PolynomialManifold(b=2, degree=2, dim=1)
    assert [tuple(a) for a in man.exponents] == [(0, 0), (1, 0), (0, 1), (2, 0), (1, 1), (0, 2)]
    rho = np.arange(1.0, 7.0)
    t = np.array([[0.2, 0.3]])
    t1, t2 = 0.2, 0.3
    expected = 1 + 2 * t1 + 3 * t2 + 4 * t1**2 + 5 * t1 * t2 + 6 * t2**2
    np.testing.assert_allclose(man.phi(rho, t), [[expected]], rtol=1e-15)


def test_lqg2_paper_matches_the_paper_formula() -> None:
    man = lqg2_paper()
    assert (man.n_params, man.dim, man.b) == (4, 2, 1)
    rho = np.array([0.3, -1.2, 2.0, 0.5])
    t = np.linspace(0, 1, 11)[:, None]
    expected = np.column_stack(
        [-1 / (1 + np.exp(rho[0] + rho[1] * t[:, 0])), -1 / (1 + np.exp(rho[2] + rho[3] * t[:, 0]))]
    )
    np.testing.assert_allclose(man.phi(rho, t), expected, rtol=1e-14)


def test_lqg2_pinned_reproduces_the_spec_form() -> None:
    man = lqg2_pinned()
    assert (man.n_params, man.dim, man.b, man.degree) == (2, 2, 1, 2)
    rho = np.array([0.8, -1.7])
    # exact structure: p_1 = x1 + (x2 − x1 + ρ1) t − ρ1 t², p_2 = x2 + (x1 − x2 + ρ2) t − ρ2 t²
    x = np.log1p(LQG(2).weighted_sum_gains(np.eye(2))[0]) - np.log(
        -LQG(2).weighted_sum_gains(np.eye(2))[0]
    )
    x1, x2 = x
    c = man.coefficients(rho)
    np.testing.assert_allclose(c[:, 0], [x1, x2 - x1 + rho[0], -rho[0]], rtol=1e-14)
    np.testing.assert_allclose(c[:, 1], [x2, x1 - x2 + rho[1], -rho[1]], rtol=1e-14)
    # the printed constants (5 decimals)
    np.testing.assert_allclose([x1, x2, x2 - x1], [-2.18708, 1.15129, 3.33837], atol=5e-6)
    t = np.linspace(0, 1, 21)
    r1, r2 = rho
    spec = np.column_stack(
        [
            -1 / (1 + np.exp(-2.18708 - r1 * t**2 + (3.33837 + r1) * t)),
            -1 / (1 + np.exp(1.15129 - r2 * t**2 + (r2 - 3.33837) * t)),
        ]
    )
    np.testing.assert_allclose(man.phi(rho, t[:, None]), spec, atol=5e-6)
    # and exactly, with the rounded constants as vertex values
    man_r = lqg2_pinned(-1 / (1 + np.exp(np.array([[-2.18708, 1.15129], [1.15129, -2.18708]]))))
    np.testing.assert_allclose(man_r.phi(rho, t[:, None]), spec, rtol=1e-13)


def test_lqg3_pinned_goes_through_the_single_objective_optima() -> None:
    man = lqg3_pinned()
    assert (man.n_params, man.dim, man.b, man.degree) == (9, 3, 2, 2)
    assert [tuple(a) for a in man.free_exponents] == [(2, 0), (1, 1), (0, 2)]
    k = LQG(3).weighted_sum_gains(np.eye(3))
    np.testing.assert_allclose(np.diag(k), -0.89908, atol=5e-6)
    rho = np.random.default_rng(3).standard_normal(9)
    np.testing.assert_allclose(man.phi(rho, simplex_vertices(2)), k, rtol=1e-14)
    # each gain: sigmoid of the affine interpolant + ρ_a (t1 − t1²) − ρ_b t1 t2 + ρ_c (t2 − t2²)
    t = np.array([[0.2, 0.5], [0.1, 0.1]])
    x = np.log1p(k) - np.log(-k)
    for j in range(3):
        ra, rb, rc = rho[3 * j : 3 * j + 3]
        t1, t2 = t[:, 0], t[:, 1]
        p = x[0, j] * (1 - t1 - t2) + x[1, j] * t1 + x[2, j] * t2
        p += ra * (t1 - t1**2) - rb * t1 * t2 + rc * (t2 - t2**2)
        np.testing.assert_allclose(man.phi(rho, t)[:, j], -1 / (1 + np.exp(p)), rtol=1e-13)


@pytest.mark.parametrize(
    ("q", "pinned", "n_params", "degree"),
    [(2, True, 5, 2), (2, False, 10, 1), (3, True, 15, 2), (3, False, 30, 2)],
)
def test_reservoir_presets(q: int, pinned: bool, n_params: int, degree: int) -> None:
    V = np.random.default_rng(q).normal(0, 30, (q, 5)) if pinned else None
    man = reservoir(q, V)
    assert (man.n_params, man.degree, man.b, man.dim, man.squash) == (
        n_params,
        degree,
        q - 1,
        5,
        "none",
    )
    if pinned:
        rho = np.full(man.n_params, -20.0)
        np.testing.assert_allclose(man.phi(rho, simplex_vertices(q - 1)), V, rtol=1e-13, atol=1e-12)
    assert reservoir(2, np.zeros((2, 5)), degree=1).n_params == 0
    with pytest.raises(ValueError, match="q = 2 or 3"):
        reservoir(4)


def test_input_validation() -> None:
    man = lqg2_pinned()
    with pytest.raises(ValueError, match="rho must have shape"):
        man.phi(np.zeros(3), np.zeros((2, 1)))
    with pytest.raises(ValueError, match="t must have shape"):
        man.phi(np.zeros(2), np.zeros(2))
    with pytest.raises(ValueError, match=r"\(-1, 0\)"):
        PolynomialManifold(b=1, degree=2, dim=1, squash="lqg_sigmoid", vertex_theta=[[0.5], [-0.5]])
    with pytest.raises(ValueError, match="shape"):
        PolynomialManifold(b=2, degree=2, dim=1, vertex_theta=[[0.5], [-0.5]])
    with pytest.raises(ValueError, match="unknown squash"):
        PolynomialManifold(b=1, degree=2, dim=1, squash="tanh")
    assert hash(man) == hash(lqg2_pinned()) and man == lqg2_pinned()


# ------------------------------------------------------------------------------- integration
def tri_moment(a: int, c: int) -> float:
    """``∫_T t1^a t2^c dt = a! c! / (a + c + 2)!`` on the unit triangle."""
    return math.factorial(a) * math.factorial(c) / math.factorial(a + c + 2)


def test_interval_rules() -> None:
    n = 513
    t, w = simplex_points(1, n)
    assert t.shape == (n, 1) and np.isclose(w.sum(), 1.0, rtol=1e-15)
    assert t.min() == 0.0 and t.max() == 1.0
    np.testing.assert_allclose(w @ t[:, 0], 0.5, rtol=1e-14)
    h = 1.0 / (n - 1)
    np.testing.assert_allclose(w @ t[:, 0] ** 2 - 1 / 3, h**2 / 6, rtol=1e-6)  # trapezoid error
    t, w = simplex_points(1, 6, "gauss")
    for p in range(12):
        np.testing.assert_allclose(w @ t[:, 0] ** p, 1 / (p + 1), rtol=1e-13)
    t, w = simplex_points(1, 4096, "sobol")
    assert np.isclose(w.sum(), 1.0) and abs(w @ t[:, 0] ** 2 - 1 / 3) < 1e-3


def test_triangle_rules() -> None:
    m = 40
    t, w = simplex_points(2, (m + 1) * (m + 2) // 2)
    assert np.all(t >= 0) and np.all(t.sum(1) <= 1 + 1e-15)
    np.testing.assert_allclose(w.sum(), 0.5, rtol=1e-14)
    for a, c in [(1, 0), (0, 1)]:  # linear: exact
        np.testing.assert_allclose(w @ (t[:, 0] ** a * t[:, 1] ** c), tri_moment(a, c), rtol=1e-13)
    for a, c in [(2, 0), (1, 1), (0, 2), (2, 1)]:  # O(m⁻²)
        assert abs(w @ (t[:, 0] ** a * t[:, 1] ** c) - tri_moment(a, c)) < 1.0 / m**2
    t, w = simplex_points(2, 25, "gauss")
    assert np.all(t >= 0) and np.all(t.sum(1) <= 1)
    for a, c in itertools.product(range(9), repeat=2):
        if a + c <= 8:
            np.testing.assert_allclose(
                w @ (t[:, 0] ** a * t[:, 1] ** c), tri_moment(a, c), rtol=1e-12
            )
    t, w = simplex_points(2, 4096, "sobol")
    assert np.all(t >= 0) and np.all(t.sum(1) <= 1)
    np.testing.assert_allclose(w.sum(), 0.5, rtol=1e-14)
    for a, c in [(1, 0), (0, 1), (1, 1), (2, 0)]:
        assert (
            abs(w @ (t[:, 0] ** a * t[:, 1] ** c) - tri_moment(a, c))
            < 2e-3 * tri_moment(a, c) + 1e-5
        )
    t3, w3 = simplex_points(3, 4096)
    assert t3.shape == (4096, 3) and np.all(t3.sum(1) <= 1 + 1e-15)
    np.testing.assert_allclose(w3.sum(), 1 / 6, rtol=1e-14)
    assert abs(w3 @ t3[:, 0] - 1 / 24) < 1e-4
    with pytest.raises(ValueError, match="triangular number"):
        simplex_points(2, 20, "grid")
    with pytest.raises(ValueError, match="perfect square"):
        simplex_points(2, 20, "gauss")
    with pytest.raises(ValueError, match="unknown kind"):
        simplex_points(1, 20, "grid")


def test_simplex_sample_is_uniform_on_the_triangle() -> None:
    t, w = simplex_sample(2, 20000, np.random.default_rng(0))
    assert np.all(t >= 0) and np.all(t.sum(1) <= 1)
    np.testing.assert_allclose(w.sum(), 0.5)
    # mean of t1 under the uniform law is 1/3 (std of the mean ≈ 0.0017)
    assert abs(t[:, 0].mean() - 1 / 3) < 0.01


def test_pmga_degree_reaches_the_pinned_manifolds_and_is_refused_where_it_has_no_effect():
    """``degree`` (PMGA config) builds higher-degree pinned reservoir manifolds that still pass
    through the vertex policies; the LQG's fixed families refuse it instead of ignoring it."""
    import pytest

    from mopg.experiments.configs import apply_sets, default_config, from_dict

    cfg_map = apply_sets(default_config("dam2", "pmga", "sampled"), ["degree=3"])
    run = from_dict(cfg_map)
    dom, cfg = run.domain, run.params
    manifold, _ = pmga_manifold(dom, cfg)
    assert manifold.degree == 3 and manifold.n_params == 10
    rho = np.random.default_rng(0).normal(size=manifold.n_params)
    ends = manifold.phi(rho, np.array([[0.0], [1.0]]))
    np.testing.assert_allclose(ends, np.asarray(cfg.vertex_theta), atol=1e-9)
    lqg_map = apply_sets(default_config("lqg2", "pmga", "exact"), ["degree=3"])
    lqg_run = from_dict(lqg_map)
    lqg, lqg_cfg = lqg_run.domain, lqg_run.params
    with pytest.raises(ValueError, match="degree has no effect"):
        pmga_manifold(lqg, lqg_cfg)
