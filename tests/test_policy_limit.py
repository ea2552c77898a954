"""The policy-class limit of the reservoir (mopg.algorithms.policy_limit)."""

import numpy as np

from mopg.algorithms.policy_limit import DETERMINISTIC_SIGMA, policy_class_front
from mopg.algorithms.sdp import reference_front
from mopg.domains import make_domain
from mopg.domains.reservoir import THETA0, VERTICES
from mopg.metrics import loss


def test_limit_beats_its_starts_and_the_ra_start():
    """Every optimised release is at least as good as each start on the weighted sum it
    optimises (measured on fresh evaluation draws, so within their noise), and the front's loss
    against SDP is far below that of the start policies alone."""
    dom = make_domain("dam2")
    W, F = reference_front(dom)
    res = policy_class_front(
        dom, episodes=100, horizon=10, max_evaluations=150, eval_episodes=2000, seed=3
    )
    assert res.theta.shape == (len(W), 5) and res.J.shape == (len(W), 2)
    starts = np.array([*VERTICES[2], THETA0[:5]], dtype=float)
    policy = dom.policy(sigma=DETERMINISTIC_SIGMA)
    J0 = dom.evaluate_policies(policy, starts, episodes=2000, rng=np.random.default_rng([3, 1]))
    ours, theirs = loss(res.J, F, W), loss(J0, F, W)
    assert ours < 0.5 * theirs and ours < 0.03, (ours, theirs)
    assert res.samples == res.iterations * 100 * 10


def test_limit_is_a_function_of_its_seed():
    dom = make_domain("dam2")
    kw = {"episodes": 20, "horizon": 5, "max_evaluations": 20, "eval_episodes": 50}
    a = policy_class_front(dom, **kw, seed=1)
    b = policy_class_front(dom, **kw, seed=1)
    c = policy_class_front(dom, **kw, seed=2)
    assert np.array_equal(a.J, b.J) and np.array_equal(a.theta, b.theta)
    assert not np.array_equal(a.J, c.J)
