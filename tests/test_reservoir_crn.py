"""The reservoir's evaluation protocol (docs/methods.md §2): the fused simulation loop of
``Reservoir.evaluate_policies`` and its common random numbers (CRN) option.

* without CRN the fused loop gives the numbers of ``estimators.rollout`` stepping the domain
  bit for bit, and leaves the generator where the stepped rollout leaves it (the draws of
  several steps are made in one call); ``rollout(..., scores=False)`` hands off to it;
* with CRN every policy sees the same initial storages and inflows, its own policy noise, and
  its returns do not depend on the other policies or on the batching;
* CRN means agree with independent draws within standard errors, and differences between two
  nearby policies have a much smaller standard error under CRN.
"""

from __future__ import annotations

import numpy as np
import pytest

from mopg.domains.reservoir import Reservoir
from mopg.estimators import rollout
from mopg.experiments.bindings import evaluate

THETA = np.array(
    [
        [50.0, -40.0, -10.0, 30.0, 80.0],
        [93.8, -83.8, -8.2, 18.2, 87.0],
        [50.0, 0.0, 0.0, 0.0, 0.0],
        [29.6, -53.3, -2.4, 13.5, 82.1],
    ]
)


class Stepped:
    """The domain without its fast paths (``simulate_returns``, ``simulate_with_scores``):
    rollout steps it itself."""

    def __init__(self, domain):
        self._domain = domain

    def __getattr__(self, name):
        if name in ("simulate_returns", "simulate_with_scores") or name.startswith("__"):
            raise AttributeError(name)
        return getattr(self._domain, name)


def _rollout_J(dom, policy, theta, episodes, rng, max_steps):
    """What evaluate_policies computed before the fused loop: stepped rollouts in batches."""
    ev = dom.evaluation()
    chunk = max(1, max_steps // (episodes * ev.horizon))
    out = []
    for i in range(0, len(theta), chunk):
        b = rollout(Stepped(ev), policy, theta[i : i + chunk], episodes=episodes,
                    horizon=ev.horizon, rng=rng, scores=False)  # fmt: skip
        out.append(b.returns.mean(1))
    return np.concatenate(out)


@pytest.mark.parametrize("q", [2, 3, 4])
@pytest.mark.parametrize("features", ["paper", "alt"])
def test_fused_loop_equals_rollout_bit_for_bit(q, features):
    dom = Reservoir(q, features=features)
    for policy, theta in (
        (dom.policy(sigma=0.1), THETA),
        (dom.policy(variance="logistic", tau=50.0), np.column_stack([THETA, [1.0, -1, 0, 2]])),
    ):
        for episodes, max_steps in ((300, 2_000_000), (250, 50_000)):
            fast = dom.evaluate_policies(policy, theta, episodes=episodes, max_steps=max_steps,
                                         rng=np.random.default_rng(4))  # fmt: skip
            ref = _rollout_J(dom, policy, theta, episodes, np.random.default_rng(4), max_steps)
            np.testing.assert_array_equal(fast, ref)


def test_crn_shares_draws_and_ignores_the_batching():
    dom = Reservoir(3)
    pol = dom.policy(sigma=0.1)
    kw = dict(episodes=400, crn=True)
    full = dom.evaluate_policies(pol, THETA, rng=np.random.default_rng(1), **kw)
    small = dom.evaluate_policies(pol, THETA, rng=np.random.default_rng(1), max_steps=40_000, **kw)
    np.testing.assert_array_equal(full, small)  # one policy per batch: the same numbers
    # the same policy at two positions differs only by its own noise: with σ = 0.1 the
    # returns are almost equal (same storages and inflows), far closer than independent draws
    twice = dom.evaluate_policies(pol, THETA[[0, 0]], rng=np.random.default_rng(1), **kw)
    assert not np.array_equal(twice[0], twice[1])
    np.testing.assert_allclose(twice[0], twice[1], rtol=0, atol=2e-3)
    indep = dom.evaluate_policies(pol, THETA[[0, 0]], rng=np.random.default_rng(1), episodes=400)
    assert np.abs(indep[0] - indep[1]).max() > 10 * np.abs(twice[0] - twice[1]).max()
    with pytest.raises(ValueError, match="episodes"):
        dom.evaluate_policies(pol, THETA, rng=np.random.default_rng(1), episodes=0, crn=True)


def test_crn_means_agree_with_independent_draws_within_standard_errors():
    dom = Reservoir(3)
    ev = dom.evaluation()
    pol = dom.policy(sigma=0.1)
    N = 4000
    theta = np.vstack([THETA, THETA[0] + [3.0, 0.0, 0.0, 0.0, 0.0]])  # the last: near the first
    rng = np.random.default_rng(20261215)
    noise = [np.random.default_rng([7, p]) for p in range(len(theta))]
    R_crn = ev._simulate(pol, theta, N, rng, noise)  # (P, N, q) per-episode returns
    R_ind = ev._simulate(pol, theta, N, np.random.default_rng(99), None)
    m_c, m_i = R_crn.mean(1), R_ind.mean(1)
    se = np.sqrt(R_crn.var(1, ddof=1) / N + R_ind.var(1, ddof=1) / N)
    z = (m_c - m_i) / np.maximum(se, 1e-12)
    assert np.abs(z).max() < 4.0, z
    # the means evaluate_policies reports are these per-episode means
    J = dom.evaluate_policies(pol, theta, episodes=N, rng=np.random.default_rng(99))
    np.testing.assert_allclose(J, m_i, rtol=1e-12)
    # the difference between two nearby policies: its standard error is far smaller under CRN
    d_c = R_crn[0] - R_crn[-1]
    d_i = R_ind[0] - R_ind[-1]
    assert np.all(d_c.std(0) < 0.5 * d_i.std(0)), (d_c.std(0), d_i.std(0))


def test_non_reservoir_policy_features_fall_back_to_the_generic_path():
    dom = Reservoir(2)
    other = Reservoir(2, features="alt")
    pol = other.policy(sigma=0.1)  # alt features evaluated on a paper-feature domain
    fast = dom.evaluate_policies(pol, THETA[:2], episodes=200, rng=np.random.default_rng(3))
    ref = _rollout_J(dom, pol, THETA[:2], 200, np.random.default_rng(3), 2_000_000)
    np.testing.assert_array_equal(fast, ref)


@pytest.mark.parametrize("q", [2, 3, 4])
def test_rollout_hands_off_to_the_fused_loop_bit_for_bit(q):
    """rollout(..., scores=False) uses Reservoir.simulate_returns: the stepped loop's numbers
    and generator state, for the evaluation protocol and learning twins (penalties, scaling,
    a horizon other than the domain's, one that is not a multiple of the draw block)."""
    dom = Reservoir(q)
    pol = dom.policy(sigma=0.5)
    cases = [
        (dom, 100),
        (dom.learning(horizon=10), 10),
        (dom.learning(penalty="hinge", normalise=True, horizon=10), 7),
        (dom.learning(penalty="printed", horizon=13), 13),
        (Reservoir(q, S=2.0, q_mef=3.0), 9),
    ]
    for d, H in cases:
        kw = dict(episodes=123, horizon=H, scores=False)
        g1, g2 = np.random.default_rng(8), np.random.default_rng(8)
        fast = rollout(d, pol, THETA[:3], rng=g1, **kw)
        ref = rollout(Stepped(d), pol, THETA[:3], rng=g2, **kw)
        np.testing.assert_array_equal(fast.returns, ref.returns)
        np.testing.assert_array_equal(fast.score_sum, ref.score_sum)
        assert g1.random() == g2.random()  # the same number of draws
    assert dom.simulate_returns(_Other(pol), THETA[:1], episodes=5, horizon=5, rng=g1) is None


def test_the_compiled_step_with_foreign_features_and_nan_bit_for_bit():
    """The compiled step with a release mean computed in numpy (the policy's features are not
    the domain's: paper features on the ``alt`` domain), and a NaN policy: NaN returns, as the
    stepped loop gives (numpy's maximum and minimum propagate it)."""
    dom = Reservoir(3, features="alt")
    pol = Reservoir(3).policy(sigma=0.3)
    theta = np.vstack([THETA[:2], np.full(5, np.nan)])
    for d, H in ((dom, 100), (dom.learning(penalty="printed", normalise=True, horizon=12), 12)):
        kw = dict(episodes=77, horizon=H, scores=False)
        fast = rollout(d, pol, theta, rng=np.random.default_rng(5), **kw).returns
        ref = rollout(Stepped(d), pol, theta, rng=np.random.default_rng(5), **kw).returns
        np.testing.assert_array_equal(fast, ref)
        assert np.isnan(fast[2]).all() and np.isfinite(fast[:2]).all()


class _Other:
    """A policy that only looks like the linear-Gaussian one (e.g. a wrapper)."""

    def __init__(self, policy):
        self._policy = policy

    def __getattr__(self, name):
        return getattr(self._policy, name)


def test_crn_draw_blocks_leave_the_numbers_unchanged(monkeypatch):
    """The draws of DRAW_BLOCK steps per call: the same numbers for any block size."""
    import mopg.domains.reservoir as reservoir

    dom = Reservoir(3)
    pol = dom.policy(sigma=0.1)
    out = {}
    for block in (1, 3, 4, 100):
        monkeypatch.setattr(reservoir, "DRAW_BLOCK", block)
        for crn in (False, True):
            out[block, crn] = dom.evaluate_policies(
                pol, THETA, episodes=150, rng=np.random.default_rng(2), crn=crn
            )
    for crn in (False, True):
        for block in (3, 4, 100):
            np.testing.assert_array_equal(out[block, crn], out[1, crn])


def test_the_learned_policies_are_evaluated_with_common_random_numbers() -> None:
    """``Reservoir.evaluate`` (what every learned front goes through) uses CRN unless the
    config says ``eval_crn = false``: the same numbers as ``evaluate_policies(crn=True)`` on the
    run's evaluation stream, and a point's returns do not depend on the rest of the front."""
    from mopg.experiments.configs import apply_sets, default_config, from_dict

    cfg_map = apply_sets(default_config("dam2", "pmga", "sampled", seed=4), ["eval_episodes=200"])
    run = from_dict(cfg_map)
    dom, cfg = run.domain, run.params
    J = evaluate(dom, THETA, cfg, seed=4, structure="policy")
    ref = dom.evaluate_policies(
        cfg.policy(dom), THETA, episodes=200, rng=np.random.default_rng([4, 1]), crn=True
    )
    np.testing.assert_array_equal(J, ref[:, :2])
    np.testing.assert_array_equal(evaluate(dom, THETA[:2], cfg, seed=4, structure="policy"), J[:2])
    off = from_dict(apply_sets(cfg_map, ["eval_crn=false"])).params
    assert not np.array_equal(evaluate(dom, THETA, off, seed=4, structure="policy"), J)


def test_the_compiled_step_divides_by_zero_as_numpy_does():
    """``S = 0`` (a contrived scaling) gives the stepped loop's infinite rewards, not a
    ``ZeroDivisionError`` (the kernel uses numpy's error model)."""
    dom = Reservoir(3, S=0.0)
    pol = dom.policy(sigma=0.1)
    kw = dict(episodes=20, horizon=4, scores=False)
    with np.errstate(all="ignore"):
        fast = rollout(dom, pol, THETA[:2], rng=np.random.default_rng(6), **kw).returns
        ref = rollout(Stepped(dom), pol, THETA[:2], rng=np.random.default_rng(6), **kw).returns
    assert not np.isfinite(fast).all()
    np.testing.assert_array_equal(fast, ref)


@pytest.mark.parametrize("q", [2, 3, 4])
def test_rollout_with_scores_hands_off_to_the_compiled_loop_bit_for_bit(q):
    """rollout(..., scores=True) (what eNAC, REINFORCE and G(PO)MDP need) uses
    Reservoir.simulate_with_scores: the stepped loop's returns, trajectory scores, online
    G(PO)MDP estimate and per-episode terms, and generator state, for fixed and learned variances, the learning twins' penalties and scaling, several
    policies, and a policy on other features (which the loop steps itself)."""
    dom = Reservoir(q)
    fixed = dom.policy(sigma=0.5)
    logistic = dom.policy(variance="logistic", tau=50.0)
    th_log = np.column_stack([THETA, [1.0, -1.0, 0.0, 2.0]])
    cases = [
        (dom, fixed, THETA, 100),
        (dom.learning(horizon=10), logistic, th_log, 10),
        (dom.learning(penalty="hinge", normalise=True, horizon=10), logistic, th_log, 7),
        (dom.learning(penalty="printed", horizon=13), fixed, THETA[:1], 13),
        (Reservoir(q, S=2.0, q_mef=3.0), logistic, th_log[:2], 9),
        (Reservoir(q, features="alt"), fixed, THETA, 6),  # paper features on the alt domain
    ]
    for d, pol, th, H in cases:
        for kw in ({}, {"contributions": True}, {"gpomdp": True},
                   {"gpomdp": True, "contributions": True}):  # fmt: skip
            g1, g2 = np.random.default_rng(9), np.random.default_rng(9)
            fast = rollout(d, pol, th, episodes=57, horizon=H, rng=g1, **kw)
            ref = rollout(Stepped(d), pol, th, episodes=57, horizon=H, rng=g2, **kw)
            for name in ("returns", "score_sum", "gpomdp_grad", "gpomdp_episodes"):
                a, b = getattr(fast, name), getattr(ref, name)
                assert (a is None) == (b is None), name
                if a is not None:
                    assert a.shape == b.shape and a.tobytes() == b.tobytes(), (name, kw)
            assert g1.random() == g2.random()  # the same number of draws
    assert dom.simulate_with_scores(_Other(fixed), THETA[:1], episodes=5, horizon=5, rng=g1) is None
    assert (
        Reservoir(q, features="alt").simulate_with_scores(
            fixed, THETA[:1], episodes=5, horizon=5, rng=g1
        )
        is None
    )
