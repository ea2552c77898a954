"""The simulator protocol and the optional capabilities of :mod:`mopg.simulator`.

* the built-in domains declare exactly the capabilities they have: the LQG its component-major
  step and fused policy step and its stability check, the reservoir (and its learning twins) its
  fast returns and scores, a gym domain its pool, run state, diagnostics, description and
  reference point (when MO-Gymnasium is importable);
* a wrapper forwarding only the :class:`~mopg.simulator.Simulator` members is a simulator with
  no capability, and :func:`mopg.estimators.rollout` on the reservoir gives the same numbers bit
  for bit (and leaves the generator in the same state) through its fast paths as through the
  generic loop the wrapper forces, while the fast paths are really taken.

The reservoir's fast paths compile one kernel per configuration: two here (returns alone, and
returns with the trajectory scores of a fixed-σ policy), a few seconds.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from mopg import simulator as S
from mopg.domains.lqg import LQG
from mopg.domains.reservoir import Reservoir
from mopg.estimators import rollout

CAPABILITIES = {
    name: getattr(S, name)
    for name in (
        "Pooled FastReturns FastScores Transposed FusedPolicyStep ExactOracle StabilityCheck "
        "RunState Diagnosed Described Named RefPoint"
    ).split()
}
THETA5 = np.array([[50.0, -40.0, -10.0, 30.0, 80.0], [93.8, -83.8, -8.2, 18.2, 87.0]])


def declared(domain: Any) -> set[str]:
    return {name for name, cap in CAPABILITIES.items() if isinstance(domain, cap)}


class SimulatorOnly:
    """Forwards the members of :class:`~mopg.simulator.Simulator` and nothing else."""

    def __init__(self, domain: Any) -> None:
        self._domain = domain
        self.name = domain.name

    @property
    def n_obj(self) -> int:
        return self._domain.n_obj

    @property
    def discount(self) -> float:
        return self._domain.discount

    @property
    def averaged(self) -> bool:
        return self._domain.averaged

    @property
    def horizon(self) -> int:
        return self._domain.horizon

    def reset(self, n: int, rng: np.random.Generator) -> np.ndarray:
        return self._domain.reset(n, rng)

    def step(self, s: np.ndarray, a: np.ndarray, rng: np.random.Generator):
        return self._domain.step(s, a, rng)


# ------------------------------------------------------------------------------ declarations
@pytest.mark.parametrize("q", [2, 3])
def test_the_lqg_declares_its_component_major_step_and_stability_check(q: int) -> None:
    dom = LQG(q)
    assert isinstance(dom, S.Simulator)
    assert declared(dom) == {"Transposed", "FusedPolicyStep", "StabilityCheck"}
    # the exact oracle is the LQG's own binding, not the registered domains' capability
    assert not isinstance(dom, S.ExactOracle)


@pytest.mark.parametrize(
    "domain",
    [Reservoir(2), Reservoir(3, features="alt"), Reservoir(4).learning(penalty="hinge")],
    ids=["dam2", "dam3-alt", "dam4-learning"],
)
def test_the_reservoir_declares_its_fast_returns_and_scores(domain: Reservoir) -> None:
    assert isinstance(domain, S.Simulator)
    assert declared(domain) == {"FastReturns", "FastScores"}
    assert not isinstance(domain, S.Transposed)  # episodes are one-dimensional storages


def test_a_gym_domain_declares_its_pool_state_diagnostics_description_and_ref_point() -> None:
    pytest.importorskip("mo_gymnasium")
    from mopg.domains import make_domain

    dom = make_domain("gym:water-reservoir-v0")
    try:
        assert isinstance(dom, S.Simulator)
        assert declared(dom) == {"Pooled", "RunState", "Diagnosed", "Described", "RefPoint"}
        assert dom.max_envs >= 1 and dom.ref_point is not None
        assert isinstance(dom.run_state(), dict) and isinstance(dom.describe(), dict)
    finally:
        dom.close()


def test_the_wrapper_is_a_simulator_without_capabilities() -> None:
    for dom in (LQG(2), Reservoir(2)):
        bare = SimulatorOnly(dom)
        assert isinstance(bare, S.Simulator) and declared(bare) == set()
        assert (bare.n_obj, bare.discount, bare.averaged, bare.horizon) == (
            dom.n_obj, dom.discount, dom.averaged, dom.horizon,
        )  # fmt: skip


def test_a_capability_is_declared_by_its_members_alone() -> None:
    """Each protocol asks for its own members: an object with them has the capability, one
    missing any of them has not (``isinstance`` never falls back on the class name)."""

    class Stable:
        def gain(self, theta, structure):
            return theta

        def check_stable(self, K):
            return None

    class HalfStable:
        def gain(self, theta, structure):
            return theta

    class Points:
        ref_point = None
        objective_names = ("a", "b")
        max_envs = 4

    assert declared(Stable()) == {"StabilityCheck"}
    assert declared(HalfStable()) == set()
    assert declared(Points()) == {"RefPoint", "Named", "Pooled"}
    assert not isinstance(Points(), S.Simulator)


# ------------------------------------------------------------------------------ fast paths
def _same(fast: Any, loop: Any, names: tuple[str, ...]) -> None:
    for name in names:
        a, b = getattr(fast, name), getattr(loop, name)
        assert (a is None) == (b is None), name
        if a is not None:
            assert a.shape == b.shape and a.tobytes() == b.tobytes(), name


def _spy(monkeypatch: pytest.MonkeyPatch, method: str) -> list[int]:
    """Count the calls of ``Reservoir.<method>`` that simulate (return something)."""
    calls: list[int] = []
    original = getattr(Reservoir, method)

    def spy(self, *args, **kwargs):
        out = original(self, *args, **kwargs)
        if out is not None:
            calls.append(1)
        return out

    monkeypatch.setattr(Reservoir, method, spy)
    return calls


@pytest.mark.parametrize("domain", [Reservoir(2), Reservoir(2).learning(horizon=7)],
                         ids=["evaluation", "learning"])  # fmt: skip
def test_reservoir_fast_returns_equal_the_generic_loop_bit_for_bit(domain, monkeypatch) -> None:
    calls = _spy(monkeypatch, "simulate_returns")
    pol = domain.policy(sigma=0.5)
    g1, g2 = np.random.default_rng(31), np.random.default_rng(31)
    kw = dict(episodes=40, horizon=domain.horizon, scores=False)
    fast = rollout(domain, pol, THETA5, rng=g1, **kw)
    loop = rollout(SimulatorOnly(domain), pol, THETA5, rng=g2, **kw)
    assert calls == [1]  # the fast path ran for the domain, not for the wrapper
    _same(fast, loop, ("returns", "score_sum"))
    assert fast.returns.shape == (2, 40, 2)
    assert g1.random() == g2.random()  # the same draws from the generator


def test_reservoir_fast_scores_equal_the_generic_loop_bit_for_bit(monkeypatch) -> None:
    calls = _spy(monkeypatch, "simulate_with_scores")
    dom = Reservoir(2).learning(horizon=9)
    pol = dom.policy(sigma=0.5)
    g1, g2 = np.random.default_rng(32), np.random.default_rng(32)
    fast = rollout(dom, pol, THETA5, episodes=30, horizon=9, rng=g1)
    loop = rollout(SimulatorOnly(dom), pol, THETA5, episodes=30, horizon=9, rng=g2)
    assert calls == [1]
    _same(fast, loop, ("returns", "score_sum", "gpomdp_grad", "gpomdp_episodes"))
    assert fast.score_sum.shape == (2, 30, 5) and np.any(fast.score_sum != 0)
    assert g1.random() == g2.random()
    # where the fast path does not apply (a Hessian), both run the generic loop: still equal
    h1 = rollout(dom, pol, THETA5, episodes=5, horizon=3, rng=np.random.default_rng(3),
                 hessian=True)  # fmt: skip
    h2 = rollout(SimulatorOnly(dom), pol, THETA5, episodes=5, horizon=3,
                 rng=np.random.default_rng(3), hessian=True)  # fmt: skip
    assert calls == [1]
    _same(h1, h2, ("returns", "score_sum", "hess_sum"))
