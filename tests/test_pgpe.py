"""Parameter-exploring policy gradients (mopg.pgpe) against the LQG's closed forms.

The hyper-policy's gradient ``∂/∂ξ E_{θ ~ N(μ, σ²)} J_det(θ)`` is computed from the exact oracle of
the deterministic controller (``LQG.exact(..., sigma=0)``) at many draws of ``θ`` — no episodes —
by the reparameterisation ``θ = μ + σ z``: ``∂/∂μ = E[∇J(θ)]``, ``∂/∂ω = E[∇J(θ) ⊙ σ z]``. The PGPE
estimate from episodes must agree within standard errors (its own, from the per-pair terms, and
the Monte-Carlo reference's), at fixed seeds.
"""

from __future__ import annotations

import numpy as np
import pytest

from mopg.domains.lqg import LQG
from mopg.domains.lqg_oracle import lqg_policy
from mopg.domains.reservoir import Reservoir
from mopg.pgpe import HyperPolicy, PGPEOracle

MU = np.array([-0.5, 0.1, 0.05, -0.4])  # vec(K), column-major, a stable gain off the diagonal
H = 200  # γ^200 ≈ 7e-10: the finite-horizon returns equal the closed form to that


def _reference(dom: LQG, mu: np.ndarray, sigma: np.ndarray, n: int, seed: int):
    """Monte-Carlo ``(J, ∂J/∂μ, ∂J/∂ω)`` and their standard errors from the exact oracle."""
    z = np.random.default_rng(seed).standard_normal((n, mu.size))
    theta = mu + sigma * z
    J, DJ, _ = dom.exact(theta, "full", order=1, sigma=0.0)  # (n, q), (n, q, d)
    g_w = DJ * (sigma * z)[:, None, :]
    se = lambda x: x.std(0, ddof=1) / np.sqrt(n)  # noqa: E731
    return (J.mean(0), DJ.mean(0), g_w.mean(0)), (se(J), se(DJ), se(g_w))


@pytest.mark.parametrize("learn_sigma", [True, False])
def test_pgpe_gradient_matches_the_exact_hyper_policy_gradient(learn_sigma):
    dom = LQG(2)
    sigma = 0.05
    hyper = HyperPolicy(4, learn_sigma=learn_sigma, sigma=sigma)
    oracle = PGPEOracle(dom, lqg_policy(dom, "full"), hyper, pairs=4000, horizon=H,
                        contributions=True)  # fmt: skip
    xi = hyper.xi0(MU)[None]
    est = oracle(xi, order=1, rng=np.random.default_rng(3))
    (J, g_mu, g_w), (sJ, s_mu, s_w) = _reference(dom, MU, np.full(4, sigma), 40_000, seed=4)
    terms = est.DJ_episodes[0]  # (pairs, q, dim)
    se = terms.std(0, ddof=1) / np.sqrt(terms.shape[0])
    d = 4
    tol_mu = 4 * np.hypot(se[:, :d], s_mu)
    assert np.all(np.abs(est.DJ[0, :, :d] - g_mu) <= tol_mu), (est.DJ[0, :, :d], g_mu, tol_mu)
    if learn_sigma:
        tol_w = 4 * np.hypot(se[:, d:], s_w)
        assert np.all(np.abs(est.DJ[0, :, d:] - g_w) <= tol_w), (est.DJ[0, :, d:], g_w, tol_w)
    assert np.all(np.abs(est.J[0] - J) <= 4 * np.hypot(est.J_se[0], sJ))
    # the symmetric estimate is far more precise than the gradient's size: the test can fail
    assert np.all(se[:, :d] < 0.05 * np.abs(g_mu).max())
    assert est.samples == 2 * 4000 * H


def test_noise_equivalent_starts_give_the_gaussian_policys_objective():
    """From ``s0 + N(0, γΣ/(1−γ))`` the deterministic gain's returns average to the Gaussian
    policy's closed-form ``J(K)`` plus ``tr(R_i Σ)/(1−γ)``, and the PGPE gradient (σ small) to its
    closed-form ``∇J(K)``: the two objectives differ by a constant."""
    dom = LQG(2)
    sim = dom.noise_equivalent_starts()
    J, DJ, _ = dom.exact(MU[None], "full", order=1)  # σ = 1, the reference front's policy
    const = np.trace(dom.Sigma @ dom.R, axis1=1, axis2=2) / (1.0 - dom.gamma)  # (q,)
    hyper = HyperPolicy(4, learn_sigma=False, sigma=0.01)
    oracle = PGPEOracle(sim, lqg_policy(dom, "full"), hyper, pairs=20_000, horizon=H,
                        contributions=True)  # fmt: skip
    est = oracle(MU[None], order=1, rng=np.random.default_rng(5))
    assert np.all(np.abs(est.J[0] - (J[0] + const)) <= 4 * est.J_se[0]), (est.J[0], J[0] + const)
    terms = est.DJ_episodes[0]
    se = terms.std(0, ddof=1) / np.sqrt(terms.shape[0])
    # σ = 0.01: the smoothing bias of E_θ is O(σ²) against a gradient of order 10
    assert np.all(np.abs(est.DJ[0] - DJ[0]) <= 4 * se + 1e-3), (est.DJ[0], DJ[0], se)
    with pytest.raises(AttributeError):
        sim.no_such_member  # noqa: B018


def test_fisher_is_the_hessian_of_the_kl():
    hyper = HyperPolicy(3, learn_sigma=True, sigma=0.7)
    xi = hyper.xi0(np.array([0.3, -1.0, 2.0]))
    xi[3:] += np.array([0.1, -0.2, 0.3])
    F = hyper.fisher(xi[None])[0]
    h = 1e-4
    D = xi.size
    fd = np.empty((D, D))
    for i in range(D):
        for j in range(D):
            e_i, e_j = np.eye(D)[i] * h, np.eye(D)[j] * h

            def kl(delta):
                return hyper.kl(xi[None], (xi + delta)[None])[0]

            fd[i, j] = (kl(e_i + e_j) - kl(e_i - e_j) - kl(-e_i + e_j) + kl(-e_i - e_j)) / (
                4 * h * h
            )
    np.testing.assert_allclose(fd, F, rtol=1e-5, atol=1e-6)
    assert np.allclose(hyper.kl(xi[None], xi[None]), 0.0)


def test_antithetic_pairs_share_their_environment_noise():
    """On the reservoir (random inflows, random initial storages) a pair at ``ε → 0`` sees the
    same episode twice when its halves share their noise."""
    dom = Reservoir(2).learning(penalty="none", normalise=False, horizon=20)
    policy = dom.policy(sigma=0.1)
    hyper = HyperPolicy(5, learn_sigma=False, sigma=1e-12)
    mu = np.array([[50.0, -50.0, 0.0, 0.0, 50.0]])
    crn = PGPEOracle(dom, policy, hyper, pairs=50, horizon=20)
    est = crn(mu, order=1, rng=np.random.default_rng(0))
    free = crn.replace(crn=False)(mu, order=1, rng=np.random.default_rng(0))
    # with shared noise a pair's difference is the controller's own (∂J/∂θ · 2ε, finite as
    # σ → 0); without it the difference is the episodes' spread, divided by σ
    assert np.isfinite(est.DJ).all() and np.abs(est.DJ).max() < 1e-6 * np.abs(free.DJ).max()
    assert est.J_se[0].max() > 0 and free.J_se[0].max() > 0
    again = crn(mu, order=1, rng=np.random.default_rng(0))
    np.testing.assert_array_equal(again.J, est.J)


def test_fixed_noise_simulates_every_call_from_one_scenario():
    """``fixed_noise`` (PEGASUS): calls with different generators at ``ε → 0`` see the same
    episodes — their returns agree to the perturbation — while without it they differ by the
    inflows' spread; copies made by ``replace`` keep the run's scenario."""
    dom = Reservoir(2).learning(penalty="none", normalise=False, horizon=20)
    hyper = HyperPolicy(5, learn_sigma=False, sigma=1e-9)
    mu = np.array([[50.0, -50.0, 0.0, 0.0, 50.0]])
    fixed = PGPEOracle(dom, dom.policy(sigma=0.1), hyper, pairs=20, horizon=20, fixed_noise=True)
    a = fixed(mu, order=0, rng=np.random.default_rng(1))
    b = fixed.replace(pairs=20)(mu, order=0, rng=np.random.default_rng(2))
    np.testing.assert_allclose(a.J, b.J, rtol=1e-9)
    free = fixed.replace(fixed_noise=False)
    c = free(mu, order=0, rng=np.random.default_rng(1))
    d = free(mu, order=0, rng=np.random.default_rng(2))
    assert np.abs(c.J - d.J).max() > 10 * np.abs(a.J - b.J).max() + 1e-6
    assert np.abs(c.J - d.J).max() > 0.5 * (c.J_se + d.J_se).max()


def test_options_are_checked():
    dom = LQG(2)
    with pytest.raises(ValueError, match="pairs >= 2"):
        PGPEOracle(dom, lqg_policy(dom, "full"), HyperPolicy(4), pairs=1, horizon=10)
    with pytest.raises(ValueError, match="4 parameters"):
        PGPEOracle(dom, lqg_policy(dom, "diagonal"), HyperPolicy(4), pairs=2, horizon=10)
    oracle = PGPEOracle(dom, lqg_policy(dom, "full"), HyperPolicy(4), pairs=2, horizon=10)
    with pytest.raises(ValueError, match="order <= 1"):
        oracle(HyperPolicy(4).xi0(MU)[None], order=2, rng=np.random.default_rng(0))
    with pytest.raises(ValueError, match="explicit numpy Generator"):
        oracle(HyperPolicy(4).xi0(MU)[None])
    with pytest.raises(ValueError, match="sigma must be > 0"):
        HyperPolicy(4, sigma=0.0)


@pytest.mark.parametrize("learn_sigma", [True, False])
def test_reuse_of_one_call_is_the_plain_estimate(learn_sigma):
    """Multiple importance sampling over the samples of one call and one hyper-policy weighs
    every episode 1: the plain symmetric estimate (J and DJ), with an effective size of 2n."""
    dom = LQG(2)
    hyper = HyperPolicy(4, learn_sigma=learn_sigma, sigma=0.1)
    plain = PGPEOracle(dom, lqg_policy(dom, "full"), hyper, pairs=50, horizon=30)
    reuse = plain.replace(reuse_iterations=4)
    xi = hyper.xi0(MU)[None]
    a = plain(xi, order=1, rng=np.random.default_rng(5))
    b = reuse(xi, order=1, rng=np.random.default_rng(5))
    np.testing.assert_allclose(b.J, a.J, rtol=1e-12)
    np.testing.assert_allclose(b.DJ, a.DJ, rtol=1e-9, atol=1e-9 * np.abs(a.DJ).max())
    assert reuse.ess == [[pytest.approx(100.0)]] and b.samples == a.samples


def test_reuse_at_one_hyper_policy_pools_the_calls():
    """Calls at the same ξ weigh every stored episode alike: J is the mean of the calls' J and
    the μ-gradient the mean of their symmetric estimates; a moved ξ keeps fewer effective
    samples."""
    dom = LQG(2)
    hyper = HyperPolicy(4, learn_sigma=False, sigma=0.1)
    plain = PGPEOracle(dom, lqg_policy(dom, "full"), hyper, pairs=40, horizon=30)
    reuse = plain.replace(reuse_iterations=3)
    xi = hyper.xi0(MU)[None]
    rngs = [np.random.default_rng(s) for s in (1, 2, 3)]
    plain_est = [plain(xi, order=1, rng=np.random.default_rng(s)) for s in (1, 2, 3)]
    for rng in rngs:
        pooled = reuse(xi, order=1, rng=rng)
    np.testing.assert_allclose(pooled.J, np.mean([e.J for e in plain_est], axis=0), rtol=1e-12)
    np.testing.assert_allclose(pooled.DJ, np.mean([e.DJ for e in plain_est], axis=0),
                               rtol=1e-9, atol=1e-9 * np.abs(pooled.DJ).max())  # fmt: skip
    assert reuse.ess[-1][0] == pytest.approx(240.0)
    reuse(xi + 0.05, order=1, rng=np.random.default_rng(4))  # moved: the old samples count less
    assert 80.0 < reuse.ess[-1][0] < 240.0 * 0.99
    assert len(reuse.memory) == 3


def test_whitening_basis_makes_the_action_metric_the_identity():
    """``W`` of :func:`whitening_basis`: ``Wᵀ G W = I`` for the action metric ``G`` of the states,
    so the perturbation ``W z`` moves the mean action by ``|z|`` in root mean square over them;
    the hyper-policy maps coordinates and controllers both ways."""
    from mopg.pgpe import whitening_basis

    dom = Reservoir(q=2, protocol="learning")
    pol = dom.policy(sigma=1e-6)
    states = dom.reset(2000, np.random.default_rng(3))
    W = whitening_basis(pol, states)
    phi = pol.phi(states)
    for z in np.random.default_rng(4).standard_normal((5, pol.d_mean)):
        a = pol.action_mean((W @ z)[None, :], phi)
        assert np.sqrt(np.mean(a**2)) == pytest.approx(np.linalg.norm(z), rel=1e-9)
    hyper = HyperPolicy(pol.d_mean, sigma=2.0, basis=W)
    theta0 = np.array([50.0, -50.0, 0.0, 0.0, 50.0])
    xi0 = hyper.xi0(theta0)
    assert np.allclose(hyper.theta(hyper.split(xi0)[0])[0], theta0)
    with pytest.raises(ValueError, match="do not span"):  # one state: a rank-one metric
        whitening_basis(pol, states[:1])


def test_raw_coordinates_give_the_gradient_and_the_action_metric_in_theta():
    """:class:`~mopg.pgpe.RawCoordinates` (PMGA's view of a whitened hyper-policy): at the same
    draws, ``∇_θ J = W⁻ᵀ ∇_u J`` (so ``∇_θ J · W δu`` is the change of ``J`` along ``δu``) and the
    Fisher in ``θ`` is ``G/σ²``, ``G`` the action metric of the whitening states; ``J`` and the
    controllers are the inner oracle's."""
    from mopg.pgpe import RawCoordinates, whitening_basis

    dom = Reservoir(q=2, protocol="learning", horizon=5)
    pol = dom.policy(sigma=1e-6)
    states = dom.reset(2000, np.random.default_rng(3))
    W = whitening_basis(pol, states)
    inner = PGPEOracle(dom, pol, HyperPolicy(pol.d_mean, learn_sigma=False, sigma=0.5, basis=W),
                       pairs=8, horizon=5, fisher=True)  # fmt: skip
    raw = RawCoordinates(inner)
    theta = np.array([[50.0, -40.0, 5.0, 0.0, 30.0], [60.0, 0.0, 0.0, 10.0, 0.0]])
    u = np.linalg.solve(W, theta.T).T
    a = raw(theta, rng=np.random.default_rng(7))
    b = inner(u, rng=np.random.default_rng(7))
    np.testing.assert_allclose(a.J, b.J, rtol=1e-12)  # u by another solve: rounding apart
    np.testing.assert_allclose(a.DJ @ W, b.DJ, rtol=1e-10, atol=1e-12)
    phi = pol.phi(states)
    A = np.stack([pol.action_mean(np.eye(5)[k : k + 1], phi).reshape(len(phi)) for k in range(5)],
                 axis=-1)  # fmt: skip
    G = A.T @ A / len(phi)
    np.testing.assert_allclose(a.F, np.broadcast_to(G / 0.25, (2, 5, 5)), rtol=1e-8)
    np.testing.assert_array_equal(raw.controller(theta), theta)
    assert raw.hyper.basis is None and raw.replace(fisher=False)(theta, rng=np.random.default_rng(
        7)).F is None  # fmt: skip
    with pytest.raises(ValueError, match="fixed-sigma hyper-policy over a basis"):
        RawCoordinates(PGPEOracle(dom, pol, HyperPolicy(pol.d_mean), pairs=2, horizon=5))


@pytest.mark.parametrize(
    ("domain", "algorithm", "expected"),
    [
        ("lqg2", "ra", {"param_starts": "noise_equivalent", "param_sigma": 0.03, "average": 0.9}),
        ("lqg2", "pfa", {"param_starts": "noise_equivalent", "correction": "weighted"}),
        ("dam2", "ra", {"param_basis": "whitened", "horizon": 10, "max_iter": 1600}),
        ("dam2", "pfa", {"param_basis": "whitened", "horizon": 10, "average": 0.95}),
        ("dam3", "pfa", {"param_basis": "whitened", "horizon": 50, "max_corr_iter": 370}),
        ("dam3", "ra", {"warm_start": "neighbour", "root": 3, "horizon": 100, "warm_iter": 766}),
        (
            "dam2",
            "pmga",
            {
                "indicator": "weighted_sum",
                "degree": 3,
                "rho0": None,
                "param_basis": "whitened",
                "horizon": 10,
                "iterations": 1500,
            },
        ),
        (
            "dam3",
            "pmga",
            {
                "indicator": "weighted_sum",
                "node_weights": "equal",
                "degree": 6,
                "pin_vertices": False,
                "step": "fixed",
                "average": 0.95,
                "horizon": 50,
            },
        ),
    ],
)
def test_exploration_parameter_selects_the_preset_and_sets_override_it(domain, algorithm, expected):
    """``--set exploration=parameter`` runs the (domain, algorithm)'s parameter-space preset;
    a value given beside it wins."""
    from mopg.experiments.configs import resolve

    rc = resolve(domain, algorithm, setting="sampled", seed=0, sets=("exploration=parameter",))
    got = rc.params
    assert got.exploration == "parameter"
    for key, value in expected.items():
        assert getattr(got, key) == value, key
    rc.domain.close()
    over = resolve(domain, algorithm, setting="sampled", seed=0,
                   sets=("exploration=parameter", "param_sigma=0.5"))  # fmt: skip
    assert over.params.param_sigma == 0.5
    over.domain.close()


def test_noise_equivalent_starts_are_refused_off_the_lqg():
    from mopg.experiments.configs import resolve
    from mopg.experiments.runner import run

    rc = resolve("dam2", "ra", setting="sampled", seed=0,
                 sets=("exploration=parameter", "param_starts=noise_equivalent", "max_iter=1"))  # fmt: skip
    with pytest.raises(ValueError, match="available on the LQG"):
        run(rc)
