"""Linear-Gaussian policies (docs/methods.md §3): log-density, score and score Hessian are exact."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.stats

from conftest import central_diff
from mopg.policies import LinearGaussianPolicy

CASES = [(mean, var) for mean in ("full", "diagonal") for var in ("fixed", "sigma", "logistic")]


def make(mean: str, var: str) -> tuple[LinearGaussianPolicy, np.ndarray, np.ndarray, np.ndarray]:
    f = 3 if mean == "full" else 2
    pol = LinearGaussianPolicy(
        n_features=f, n_actions=2, mean=mean, variance=var, tau=2.5, sigma=0.7
    )
    rng = np.random.default_rng(CASES.index((mean, var)))
    theta = rng.standard_normal((3, pol.d))
    if var == "sigma":
        theta[:, pol.d_mean :] = np.abs(theta[:, pol.d_mean :]) + 0.5
    s = rng.standard_normal((3, 5, f))
    a = pol.sample(theta, s, rng)
    return pol, theta, s, a


@pytest.mark.parametrize(("mean", "var"), CASES)
def test_score_and_hessian_match_finite_differences(mean: str, var: str) -> None:
    pol, theta, s, a = make(mean, var)
    g, H = pol.score_and_hessian(theta, s, a)
    fd_g = central_diff(lambda t: pol.log_prob(t, s, a), theta, 1e-6)
    fd_H = central_diff(lambda t: pol.score(t, s, a), theta, 1e-6)
    assert g.shape == (3, 5, pol.d) and H.shape == (3, 5, pol.d, pol.d)
    np.testing.assert_allclose(g, fd_g, rtol=1e-6, atol=1e-7)
    np.testing.assert_allclose(H, fd_H, rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(pol.score_hessian(theta, s, a), H)


@pytest.mark.parametrize(("mean", "var"), CASES)
def test_log_prob_is_the_gaussian_density(mean: str, var: str) -> None:
    pol, theta, s, a = make(mean, var)
    mu = pol.action_mean(theta, s)
    v = pol.variance_terms(theta)[0][:, None, :]
    ref = scipy.stats.norm.logpdf(a, loc=mu, scale=np.sqrt(v)).sum(-1)
    np.testing.assert_allclose(pol.log_prob(theta, s, a), ref, rtol=1e-12)


def test_full_mean_is_column_major_vec() -> None:
    pol = LinearGaussianPolicy(n_features=3, n_actions=2)
    theta = np.arange(6.0)[None]
    M = theta[0].reshape(2, 3, order="F")
    s = np.random.default_rng(0).standard_normal((1, 4, 3))
    np.testing.assert_allclose(pol.action_mean(theta, s)[0], s[0] @ M.T)
    Phi = pol.mean_jacobian(s)
    np.testing.assert_allclose(np.einsum("pnam,pm->pna", Phi, theta), pol.action_mean(theta, s))


def test_logistic_variance_is_bounded_by_tau() -> None:
    pol = LinearGaussianPolicy(n_features=1, n_actions=1, variance="logistic", tau=3.0)
    theta = np.array([[0.0, -800.0], [0.0, 0.0], [0.0, 800.0]])
    v = pol.variance_terms(theta)[0][:, 0]
    assert np.all(np.isfinite(v)) and v[0] >= 0 and v[2] <= 3.0
    np.testing.assert_allclose(v[1], 1.5)


def test_sample_moments() -> None:
    pol = LinearGaussianPolicy(n_features=2, n_actions=2, mean="diagonal", sigma=0.5)
    theta = np.array([[-0.3, 0.8]])
    s = np.ones((1, 200_000, 2))
    a = pol.sample(theta, s, np.random.default_rng(5))
    se = 0.5 / np.sqrt(200_000)
    assert np.all(np.abs(a[0].mean(0) - [-0.3, 0.8]) < 4 * se)
    assert np.all(np.abs(a[0].std(0) - 0.5) < 0.005)


def test_bad_configuration_is_refused() -> None:
    with pytest.raises(ValueError, match="diagonal mean"):
        LinearGaussianPolicy(n_features=3, n_actions=2, mean="diagonal")
    with pytest.raises(ValueError, match="unknown variance"):
        LinearGaussianPolicy(n_features=3, n_actions=2, variance="wide")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="shape"):
        LinearGaussianPolicy(n_features=3, n_actions=2).check_theta(np.zeros((1, 5)))
