"""The oracles of :mod:`mopg.oracles` and the LQG's exact oracle (docs/methods.md §4, §8).

* :class:`~mopg.oracles.Tally` counts one iteration per θ and the oracle's environment steps;
* :class:`~mopg.oracles.SampledOracle` refuses a missing generator, an unknown estimator and
  fewer than two episodes in one line; ``replace`` is a copy with options changed that gives the
  same numbers at the same seed; ``samples == P·N·H`` on the LQG; its ``J`` agrees with the exact
  finite-horizon return within 4 of its own standard errors at a fixed seed;
* :class:`~mopg.domains.lqg_oracle.ExactLQGOracle` is ``LQG.exact`` behind the oracle interface:
  its ``DJ`` is the central difference of its ``J``, the diagonal and full parameterisations
  agree on a diagonal gain, and ``fisher=True`` gives a symmetric positive definite ``F``.

Only one compiled kernel is used (the LQG's fused policy step of the order-1 rollout): the
G(PO)MDP estimator, whose kernel compiles for several seconds, is left to tests/test_estimators.py.
"""

from __future__ import annotations

import numpy as np
import pytest

from conftest import central_diff
from mopg.domains.lqg import LQG
from mopg.domains.lqg_oracle import ExactLQGOracle, lqg_policy
from mopg.estimators import GRADIENT_ESTIMATORS
from mopg.oracles import SampledOracle, Tally

DIAG_Q2 = np.array([[-0.5, -0.5], [-0.8, -0.3], [-0.2, -0.9]])


def full_gains(q: int, n: int, seed: int) -> np.ndarray:
    """Stable full gains around −0.5 I, as column-major ``vec(K)`` rows."""
    rng = np.random.default_rng(seed)
    K = -0.5 * np.eye(q) + 0.05 * rng.standard_normal((n, q, q))
    return K.transpose(0, 2, 1).reshape(n, q * q)


def as_full(diag: np.ndarray) -> np.ndarray:
    """Diagonal gains ``k[n, q]`` as full column-major ``vec(diag(k))`` rows."""
    return np.stack([np.diag(row).reshape(-1, order="F") for row in diag])


def one_line_error(excinfo: pytest.ExceptionInfo) -> str:
    message = str(excinfo.value)
    assert message and "\n" not in message, repr(message)
    return message


# ------------------------------------------------------------------------------ Tally
def test_tally_counts_one_iteration_per_theta_and_the_oracles_samples() -> None:
    dom = LQG(2)
    oracle = SampledOracle(dom, lqg_policy(dom, "diagonal"), episodes=4, horizon=5)
    tally = Tally()
    a = tally(oracle, DIAG_Q2, np.random.default_rng(1), order=0)
    b = tally(oracle, DIAG_Q2[:1], np.random.default_rng(2), order=2)
    assert (tally.iterations, tally.samples) == (3 + 1, (3 + 1) * 4 * 5)
    assert a.samples + b.samples == tally.samples
    # the estimate handed back is the oracle's own, at the same seed
    direct = oracle(DIAG_Q2[:1], order=2, rng=np.random.default_rng(2))
    np.testing.assert_array_equal(b.J, direct.J)
    np.testing.assert_array_equal(b.DJ, direct.DJ)
    np.testing.assert_array_equal(b.HJ, direct.HJ)
    # an exact oracle spends iterations but no samples; the tally passes the order on
    exact = tally(ExactLQGOracle(dom), DIAG_Q2, None, order=0)
    assert exact.DJ is None and exact.samples == 0
    assert (tally.iterations, tally.samples) == (4 + 3, 4 * 4 * 5)


# ------------------------------------------------------------------------------ SampledOracle
def test_sampled_oracle_refuses_a_missing_generator_in_one_line() -> None:
    dom = LQG(2)
    oracle = SampledOracle(dom, lqg_policy(dom, "diagonal"), episodes=3, horizon=2)
    for order in (0, 1, 2):
        with pytest.raises(ValueError) as excinfo:
            oracle(DIAG_Q2[0], order=order)
        assert "rng" in one_line_error(excinfo)


@pytest.mark.parametrize("name", ["ppo", "GPOMDP", ""])
def test_sampled_oracle_refuses_an_unknown_estimator_listing_the_valid_ones(name: str) -> None:
    dom = LQG(2)
    with pytest.raises(ValueError) as excinfo:
        SampledOracle(dom, lqg_policy(dom, "diagonal"), episodes=3, horizon=2, estimator=name)
    message = one_line_error(excinfo)
    assert repr(name) in message
    assert all(valid in message for valid in GRADIENT_ESTIMATORS)


@pytest.mark.parametrize(("episodes", "horizon"), [(1, 5), (0, 5), (-3, 5), (10, 0)])
def test_sampled_oracle_refuses_fewer_than_two_episodes_or_no_steps(episodes, horizon) -> None:
    dom = LQG(2)
    with pytest.raises(ValueError) as excinfo:
        SampledOracle(dom, lqg_policy(dom, "diagonal"), episodes=episodes, horizon=horizon)
    message = one_line_error(excinfo)
    assert "episodes >= 2" in message and f"got {episodes} and {horizon}" in message


def test_two_episodes_are_enough() -> None:
    """The boundary: a standard error needs two episodes, and two are accepted."""
    dom = LQG(2)
    oracle = SampledOracle(dom, lqg_policy(dom, "diagonal"), episodes=2, horizon=1)
    est = oracle(DIAG_Q2, order=0, rng=np.random.default_rng(0))
    assert np.all(np.isfinite(est.J_se)) and np.all(est.J_se > 0)


def test_replace_is_a_copy_with_options_changed_and_the_same_numbers() -> None:
    dom = LQG(2)
    theta = full_gains(2, 2, seed=3)
    base = SampledOracle(
        dom, lqg_policy(dom, "full"), episodes=30, horizon=8, estimator="reinforce"
    )
    richer = base.replace(fisher=True, contributions=True)
    assert richer is not base and (richer.fisher, richer.contributions) == (True, True)
    assert (base.fisher, base.contributions) == (False, False)  # the original is unchanged
    assert (richer.domain, richer.policy, richer.episodes, richer.horizon, richer.estimator) == (
        base.domain, base.policy, base.episodes, base.horizon, base.estimator
    )  # fmt: skip
    a = base(theta, order=1, rng=np.random.default_rng(12))
    b = richer(theta, order=1, rng=np.random.default_rng(12))
    for name in ("J", "J_se", "DJ"):
        np.testing.assert_array_equal(getattr(b, name), getattr(a, name), err_msg=name)
    assert a.samples == b.samples
    assert a.F is None and a.DJ_episodes is None
    assert b.F.shape == (2, 4, 4) and b.DJ_episodes.shape == (2, 30, 2, 4)
    # the per-episode terms are those whose mean over the episodes is the gradient
    np.testing.assert_allclose(b.DJ_episodes.mean(1), b.DJ, rtol=1e-10, atol=1e-10)
    # other changes: fewer episodes is another estimate, and is validated like a new oracle
    assert not np.array_equal(
        base.replace(episodes=29)(theta, order=0, rng=np.random.default_rng(12)).J, a.J
    )
    with pytest.raises(ValueError, match="episodes >= 2"):
        base.replace(episodes=1)


@pytest.mark.parametrize(
    ("structure", "P", "N", "H", "order"),
    # order 1 with full gains only: each structure compiles its own fused rollout step
    [("diagonal", 3, 2, 1, 0), ("diagonal", 3, 2, 1, 2), ("full", 2, 7, 13, 0),
     ("full", 2, 7, 13, 1), ("full", 1, 3, 4, 2)],
)  # fmt: skip
def test_samples_are_policies_times_episodes_times_horizon_on_the_lqg(structure, P, N, H, order):
    dom = LQG(2)
    theta = DIAG_Q2[:P] if structure == "diagonal" else full_gains(2, P, seed=P)
    oracle = SampledOracle(dom, lqg_policy(dom, structure), episodes=N, horizon=H, estimator="enac")
    est = oracle(theta, order=order, rng=np.random.default_rng(order))
    assert est.samples == P * N * H
    assert est.J.shape == est.J_se.shape == (P, 2)
    assert (est.DJ is None) == (order == 0) and (est.HJ is None) == (order < 2)


def test_sampled_j_agrees_with_the_exact_finite_horizon_return_within_4_standard_errors():
    """At a fixed seed, on lqg3 with full gains and a horizon other than the domain's: the
    oracle estimates its own ``horizon``'s return (the domain's 50 steps are far off)."""
    dom = LQG(3)
    theta = full_gains(3, 2, seed=5)
    H = 15
    est = SampledOracle(dom, lqg_policy(dom, "full"), episodes=3000, horizon=H)(
        theta, order=0, rng=np.random.default_rng(2024)
    )
    exact = dom.finite_horizon(theta, "full", horizon=H)
    z = np.abs(est.J - exact) / est.J_se
    assert z.max() < 4.0, z
    assert np.all(np.abs(est.J - dom.finite_horizon(theta, "full")) > 10 * est.J_se)
    # J_se is the standard error of the mean: a quarter of the episodes, about twice the error
    fewer = SampledOracle(dom, lqg_policy(dom, "full"), episodes=750, horizon=H)(
        theta, order=0, rng=np.random.default_rng(2024)
    )
    ratio = fewer.J_se / est.J_se
    assert np.all((ratio > 1.6) & (ratio < 2.4)), ratio


# ------------------------------------------------------------------------------ exact LQG oracle
@pytest.mark.parametrize("structure", ["diagonal", "full"])
def test_exact_oracle_is_lqg_exact(structure: str) -> None:
    dom = LQG(3)
    theta = (
        np.array([[-0.5, -0.4, -0.6], [-0.9, -0.2, -0.3]])
        if structure == "diagonal"
        else full_gains(3, 2, seed=8)
    )
    oracle = ExactLQGOracle(dom, structure)
    assert (oracle.n_obj, oracle.dim) == (3, theta.shape[1])
    for order in (0, 1, 2):
        est = oracle(theta, order=order, rng=np.random.default_rng(0))  # rng is ignored
        J, DJ, HJ = dom.exact(theta, structure, order=order)
        np.testing.assert_array_equal(est.J, J)
        for got, want in ((est.DJ, DJ), (est.HJ, HJ)):
            assert (got is None) == (want is None)
            if want is not None:
                np.testing.assert_array_equal(got, want)
        assert est.samples == 0 and est.J_se is None and est.F is None
    # one policy as a 1-D vector is a batch of one
    np.testing.assert_array_equal(oracle(theta[0], order=0).J, oracle(theta[:1], order=0).J)


@pytest.mark.parametrize("structure", ["diagonal", "full"])
def test_exact_oracle_gradient_is_the_central_difference_of_its_j(structure: str) -> None:
    dom = LQG(2)
    oracle = ExactLQGOracle(dom, structure)
    theta = DIAG_Q2 if structure == "diagonal" else full_gains(2, 3, seed=9)
    est = oracle(theta, order=2)
    fd = central_diff(lambda t: oracle(t, order=0).J, theta, 1e-5)
    np.testing.assert_allclose(est.DJ, fd, rtol=1e-6, atol=1e-6 * np.abs(est.DJ).max())
    fd_H = central_diff(lambda t: oracle(t, order=1).DJ, theta, 1e-5)
    np.testing.assert_allclose(est.HJ, fd_H, rtol=1e-5, atol=1e-6 * np.abs(est.HJ).max())


@pytest.mark.parametrize("kind", ["discounted", "trajectory"])
def test_diagonal_and_full_structures_agree_on_a_diagonal_gain(kind: str) -> None:
    dom = LQG(2)
    diag = DIAG_Q2
    full = as_full(diag)
    idx = [j * 2 + j for j in range(2)]  # the diagonal entries of column-major vec(K)
    d = ExactLQGOracle(dom, "diagonal", fisher=True, fisher_kind=kind)(diag, order=2)
    f = ExactLQGOracle(dom, "full", fisher=True, fisher_kind=kind)(full, order=2)
    np.testing.assert_allclose(f.J, d.J, rtol=1e-12)
    np.testing.assert_allclose(f.DJ[..., idx], d.DJ, rtol=1e-10, atol=1e-10)
    np.testing.assert_allclose(f.HJ[..., idx, :][..., idx], d.HJ, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(f.F[:, idx][:, :, idx], d.F, rtol=1e-12)
    # the sampled oracles agree too: the same draws, the same returns, scores and Hessians
    sd = SampledOracle(dom, lqg_policy(dom, "diagonal"), episodes=25, horizon=6, estimator="enac")
    sf = SampledOracle(dom, lqg_policy(dom, "full"), episodes=25, horizon=6, estimator="enac")
    a = sd.replace(fisher=True)(diag, order=2, rng=np.random.default_rng(4))
    b = sf.replace(fisher=True)(full, order=2, rng=np.random.default_rng(4))
    np.testing.assert_allclose(b.J, a.J, rtol=1e-12)
    np.testing.assert_allclose(b.F[:, idx][:, :, idx], a.F, rtol=1e-9)
    np.testing.assert_allclose(b.HJ[..., idx, :][..., idx], a.HJ, rtol=1e-9, atol=1e-9)


def _assert_spd(F: np.ndarray, what: str) -> None:
    np.testing.assert_allclose(F, F.swapaxes(-1, -2), rtol=1e-12, atol=0, err_msg=what)
    eig = np.linalg.eigvalsh(F)
    assert np.all(eig > 1e-8 * np.abs(eig).max()), (what, eig)


@pytest.mark.parametrize("structure", ["diagonal", "full"])
def test_fisher_is_symmetric_positive_definite(structure: str) -> None:
    dom = LQG(2)
    theta = DIAG_Q2 if structure == "diagonal" else full_gains(2, 3, seed=10)
    d = theta.shape[1]
    plain = ExactLQGOracle(dom, structure)
    assert plain(theta).F is None  # only when asked
    for kind in ("discounted", "trajectory"):
        est = plain.replace(fisher=True, fisher_kind=kind)(theta, order=1)
        assert est.F.shape == (3, d, d)
        _assert_spd(est.F, f"exact {kind}")
        assert plain.replace(fisher=True, fisher_kind=kind)(theta, order=0).F is None


def test_the_estimated_fisher_is_symmetric_positive_definite() -> None:
    """``Cov(G)`` of ``N > d`` episodes, for every estimator (eNAC's ``DJ`` is then ``F̂ w``)."""
    dom = LQG(2)
    theta = full_gains(2, 3, seed=10)
    for estimator in ("reinforce", "enac"):
        sampled = SampledOracle(
            dom, lqg_policy(dom, "full"), episodes=40, horizon=10, estimator=estimator,
            fisher=True,
        )  # fmt: skip
        est = sampled(theta, order=1, rng=np.random.default_rng(21))
        assert est.F.shape == (3, 4, 4)
        _assert_spd(est.F, f"sampled {estimator}")
        assert sampled(theta, order=0, rng=np.random.default_rng(21)).F is None
