"""Sampled oracle and estimators (docs/methods.md §4) against the exact finite-horizon LQG at fixed seeds.

The reference is the exact ``H``-step return ``J_H`` (``LQG.finite_horizon``), which the
estimators target without truncation bias; its derivatives are taken by central differences of that
closed form. Tolerances are 4 standard errors of the mean over seeds (from the sample variance),
plus the horizon-truncation bias ``|J_∞ − J_H|`` when comparing with the infinite-horizon oracle.
"""

from __future__ import annotations

import numpy as np
import pytest

from conftest import central_diff
from mopg.domains.lqg import LQG
from mopg.domains.lqg_oracle import ExactLQGOracle, lqg_policy
from mopg.estimators import enac, gpomdp, hessian, reinforce, rollout
from mopg.oracles import SampledOracle

SEEDS = range(20)
EPISODES = 1000
CASES = [(2, "diagonal"), (2, "full"), (3, "diagonal")]


def theta_for(q: int, structure: str) -> np.ndarray:
    rng = np.random.default_rng(100 + q)
    if structure == "diagonal":
        return -0.5 + 0.1 * rng.standard_normal((1, q))
    return (-0.5 * np.eye(q)).reshape(1, -1, order="F") + 0.05 * rng.standard_normal((1, q * q))


def within(
    estimates: np.ndarray, truth: np.ndarray, what: str, bias: np.ndarray | float = 0.0
) -> None:
    """Assert the mean over seeds is within ``bias + 4`` standard errors of ``truth``."""
    x = np.asarray(estimates)
    mean = x.mean(0)
    se = x.std(0, ddof=1) / np.sqrt(len(x))
    z = (np.abs(mean - truth) - bias) / se
    worst = np.unravel_index(np.argmax(z), z.shape)
    assert z.max() < 4.0, (
        f"{what}: mean over seeds {SEEDS[0]}..{SEEDS[-1]} ({EPISODES} episodes each) "
        f"is {z.max():.2f} SE from the exact value at index {worst}: "
        f"{mean[worst]:.6g} vs {np.broadcast_to(truth, mean.shape)[worst]:.6g} (SE {se[worst]:.3g})"
    )


@pytest.fixture(scope="module", params=CASES, ids=[f"lqg{q}-{s}" for q, s in CASES])
def sampled(request: pytest.FixtureRequest) -> dict:
    q, structure = request.param
    dom = LQG(q)
    pol = lqg_policy(dom, structure)
    theta = theta_for(q, structure)
    out: dict = {
        "dom": dom,
        "structure": structure,
        "theta": theta,
        **{k: [] for k in ("J", "reinforce", "gpomdp", "enac", "hessian")},
    }
    for seed in SEEDS:
        b = rollout(
            dom,
            pol,
            theta,
            episodes=EPISODES,
            horizon=dom.horizon,
            rng=np.random.default_rng(seed),
            per_step=True,
            hessian=True,
        )
        out["J"].append(b.returns.mean(1))
        out["reinforce"].append(reinforce(b))
        out["gpomdp"].append(gpomdp(b))
        out["enac"].append(enac(b)[0])
        out["hessian"].append(hessian(b))
    return out


def exact_finite(dom: LQG, structure: str, theta: np.ndarray) -> tuple[np.ndarray, ...]:
    def JH(t):
        return dom.finite_horizon(t, structure)

    DJ = central_diff(JH, theta, 1e-5)
    HJ = central_diff(lambda t: central_diff(JH, t, 1e-4), theta, 1e-4)
    return JH(theta), DJ, HJ


def test_mean_return(sampled: dict) -> None:
    dom, st, th = sampled["dom"], sampled["structure"], sampled["theta"]
    JH, _, _ = exact_finite(dom, st, th)
    within(sampled["J"], JH, "J vs finite-horizon closed form")
    Jinf = dom.exact(th, st, order=0)[0]
    within(sampled["J"], Jinf, "J vs infinite-horizon closed form", bias=np.abs(Jinf - JH))


@pytest.mark.parametrize("name", ["reinforce", "gpomdp"])
def test_gradient_estimators(sampled: dict, name: str) -> None:
    dom, st, th = sampled["dom"], sampled["structure"], sampled["theta"]
    _, DJH, _ = exact_finite(dom, st, th)
    within(sampled[name], DJH, f"{name} gradient vs d/dtheta J_H")
    _, DJinf, _ = dom.exact(th, st, order=1)
    within(sampled[name], DJinf, f"{name} vs exact DJ", bias=np.abs(DJinf - DJH))


def test_enac_natural_gradient(sampled: dict) -> None:
    dom, st, th = sampled["dom"], sampled["structure"], sampled["theta"]
    _, DJH, _ = exact_finite(dom, st, th)
    F = dom.fisher(th, st)
    natural = np.linalg.solve(F, DJH.transpose(0, 2, 1)).transpose(0, 2, 1)
    within(sampled["enac"], natural, "eNAC vs F^-1 dJ_H/dtheta")


def test_hessian_estimator(sampled: dict) -> None:
    dom, st, th = sampled["dom"], sampled["structure"], sampled["theta"]
    _, _, HJH = exact_finite(dom, st, th)
    within(sampled["hessian"], HJH, "Hessian estimator vs d2/dtheta2 J_H")
    HJinf = dom.exact(th, st, order=2)[2]
    within(sampled["hessian"], HJinf, "Hessian estimator vs exact HJ", bias=np.abs(HJinf - HJH))


def test_exact_fisher_matches_sample_fisher() -> None:
    dom = LQG(2)
    th = theta_for(2, "full")
    b = rollout(
        dom,
        lqg_policy(dom, "full"),
        th,
        episodes=20000,
        horizon=dom.horizon,
        rng=np.random.default_rng(0),
    )
    G = b.score_sum[0]
    terms = np.einsum("nk,nl->nkl", G, G)
    se = terms.std(0, ddof=1) / np.sqrt(len(G))
    F = dom.fisher(th, "full")[0]
    assert np.all(np.abs(terms.mean(0) - F) < 4 * se + 1e-9), "sample Fisher (seed 0) off"


def test_sampled_oracle_20000_episodes() -> None:
    """Acceptance: sampled J with 20,000 episodes within truncation bias + 4 SE."""
    dom = LQG(2)
    th = np.array([[-0.5, -0.5], [-0.8, -0.3]])
    oracle = SampledOracle(dom, lqg_policy(dom, "diagonal"), episodes=20000, horizon=50)
    est = oracle(th, order=0, rng=np.random.default_rng(2026))
    JH = dom.finite_horizon(th, "diagonal")
    Jinf = ExactLQGOracle(dom)(th, order=0).J
    assert np.all(np.abs(est.J - JH) < 4 * est.J_se), "seed 2026"
    assert np.all(np.abs(est.J - Jinf) < np.abs(Jinf - JH) + 4 * est.J_se), "seed 2026"
    assert est.samples == 2 * 20000 * 50


def test_sampled_oracle_is_reproducible_and_batched() -> None:
    dom = LQG(3)
    oracle = SampledOracle(dom, lqg_policy(dom, "full"), episodes=50, horizon=20, estimator="enac")
    th = np.tile((-0.5 * np.eye(3)).reshape(1, -1, order="F"), (4, 1))
    a = oracle(th, order=2, rng=np.random.default_rng(7))
    b = oracle(th, order=2, rng=np.random.default_rng(7))
    np.testing.assert_array_equal(a.DJ, b.DJ)
    np.testing.assert_array_equal(a.HJ, b.HJ)
    assert a.DJ.shape == (4, 3, 9) and a.HJ.shape == (4, 3, 9, 9)
    # the four identical policies get independent episodes
    assert not np.allclose(a.J[0], a.J[1])


def test_sampled_oracle_rejects_bad_options() -> None:
    dom = LQG(2)
    with pytest.raises(ValueError, match="unknown gradient estimator"):
        SampledOracle(dom, lqg_policy(dom, "diagonal"), episodes=10, horizon=5, estimator="ppo")
    oracle = SampledOracle(dom, lqg_policy(dom, "diagonal"), episodes=10, horizon=5)
    with pytest.raises(ValueError, match="Generator"):
        oracle(np.array([[-0.5, -0.5]]))


@pytest.mark.parametrize("structure", ["diagonal", "full"])
def test_online_gpomdp_equals_stored_per_step_version(structure: str) -> None:
    dom = LQG(3)
    pol = lqg_policy(dom, structure)
    th = np.tile(theta_for(3, structure), (2, 1))
    kwargs = dict(episodes=200, horizon=30, scores=True)
    stored = rollout(dom, pol, th, rng=np.random.default_rng(4), per_step=True, **kwargs)
    online = rollout(dom, pol, th, rng=np.random.default_rng(4), gpomdp=True, **kwargs)
    np.testing.assert_array_equal(stored.returns, online.returns)
    reference = gpomdp(stored)
    np.testing.assert_allclose(
        gpomdp(online), reference, rtol=1e-10, atol=1e-10 * np.abs(reference).max()
    )


class _Hooked:
    """LQG with a ``simulate_returns`` hook that records its calls and may decline."""

    def __init__(self, domain, answer):
        self._domain, self.answer, self.calls = domain, answer, 0

    def __getattr__(self, name):
        if name.startswith("__"):
            raise AttributeError(name)
        return getattr(self._domain, name)

    def simulate_returns(self, policy, theta, *, episodes, horizon, rng):
        self.calls += 1
        if self.answer is None:
            return None
        return np.full((len(theta), episodes, self._domain.n_obj), self.answer)


def test_rollout_hands_returns_only_rollouts_to_a_domain_hook():
    dom = LQG(2, horizon=5)
    pol = lqg_policy(dom, "diagonal")
    th = theta_for(2, "diagonal")
    hooked = _Hooked(dom, 7.0)
    b = rollout(hooked, pol, th, episodes=4, horizon=5, rng=np.random.default_rng(0), scores=False)
    assert hooked.calls == 1 and np.all(b.returns == 7.0) and b.score_sum.shape == (1, 4, 2)
    assert not b.score_sum.any()
    for kw in ({"scores": True}, {"scores": False, "per_step": True}):  # the loop is needed
        rollout(hooked, pol, th, episodes=4, horizon=5, rng=np.random.default_rng(0), **kw)
    assert hooked.calls == 1
    declined = _Hooked(dom, None)  # None: rollout steps the domain itself, the same numbers
    kw = dict(episodes=4, horizon=5, scores=False)
    b1 = rollout(declined, pol, th, rng=np.random.default_rng(3), **kw)
    b2 = rollout(dom, pol, th, rng=np.random.default_rng(3), **kw)
    assert declined.calls == 1
    np.testing.assert_array_equal(b1.returns, b2.returns)


class _Untransposed:
    """A domain without ``step_transposed``: :func:`rollout` runs its generic per-step loop."""

    def __init__(self, domain):
        self._domain = domain

    def __getattr__(self, name):
        if name.startswith("__") or name == "step_transposed":
            raise AttributeError(name)
        return getattr(self._domain, name)


@pytest.mark.parametrize(
    ("q", "mean", "variance", "P", "N"),
    [
        (2, "diagonal", "fixed", 1, 1),
        (3, "full", "fixed", 5, 40),
        (3, "full", "sigma", 2, 7),
        (3, "diagonal", "logistic", 3, 9),
        (5, "full", "logistic", 1, 3),
        (9, "full", "fixed", 2, 5),
    ],
)
def test_component_major_rollout_equals_the_generic_loop_bit_for_bit(q, mean, variance, P, N):
    """The LQG's fast path (``step_transposed``, component-major arrays) gives the numbers of the
    generic loop exactly: returns, score sums, the online G(PO)MDP estimate and its per-episode
    terms, for every mean structure and variance kind, one policy or several."""
    from mopg.policies import LinearGaussianPolicy

    dom = LQG(q, sigma=0.7)
    pol = LinearGaussianPolicy(q, q, mean=mean, variance=variance, sigma=0.7, tau=2.0)
    rng = np.random.default_rng([q, P, N])
    K = -0.5 * np.eye(q) + 0.1 * rng.standard_normal((P, q, q))
    tm = K.transpose(0, 2, 1).reshape(P, -1) if mean == "full" else np.diagonal(K, 0, 1, 2)
    tv = {"fixed": np.zeros((P, 0)), "sigma": 0.5 + rng.random((P, q))}.get(
        variance, rng.standard_normal((P, q))
    )
    th = np.concatenate([tm, tv], 1)
    for kw in ({}, {"gpomdp": True}, {"gpomdp": True, "contributions": True}):
        fast = rollout(dom, pol, th, episodes=N, horizon=6, rng=np.random.default_rng(1), **kw)
        loop = rollout(
            _Untransposed(dom), pol, th, episodes=N, horizon=6, rng=np.random.default_rng(1), **kw
        )
        for name in ("returns", "score_sum", "gpomdp_grad", "gpomdp_episodes"):
            a, b = getattr(fast, name), getattr(loop, name)
            assert (a is None) == (b is None), name
            if a is not None:
                assert a.shape == b.shape and a.tobytes() == b.tobytes(), name


def test_the_compiled_lqg_step_divides_by_a_zero_variance_as_numpy_does():
    """A zero variance (``sigma`` variance at 0) gives the generic loop's inf / NaN scores, not a
    ``ZeroDivisionError`` (the kernels use numpy's error model), so the runner's divergence
    check still sees them; a subclass of the LQG is stepped by numpy."""
    from mopg.policies import LinearGaussianPolicy

    dom = LQG(2, sigma=0.7)
    pol = LinearGaussianPolicy(2, 2, mean="diagonal", variance="sigma", sigma=0.7)
    th = np.array([[-0.5, -0.4, 0.0, 0.5]])
    with np.errstate(all="ignore"):
        kw = dict(episodes=5, horizon=3, gpomdp=True)
        fast = rollout(dom, pol, th, rng=np.random.default_rng(2), **kw)
        loop = rollout(_Untransposed(dom), pol, th, rng=np.random.default_rng(2), **kw)
    assert not np.isfinite(fast.score_sum).all()
    np.testing.assert_array_equal(fast.score_sum, loop.score_sum)
    np.testing.assert_array_equal(fast.returns, loop.returns)

    class Shifted(LQG):
        pass

    assert Shifted(2).policy_step_transposed(pol, pol.variance_terms(th)) is None
    assert dom.policy_step_transposed(pol, pol.variance_terms(th)) is not None
