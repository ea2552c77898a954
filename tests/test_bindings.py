"""How a learner talks to each domain family (:mod:`mopg.experiments.bindings`).

* :func:`bindings.oracle` returns, for lqg2 (exact and sampled), dam2 (sampled) and
  ``gym:water-reservoir-v0`` (when MO-Gymnasium is importable), an oracle whose ``dim`` is the
  length of the policies the runner starts from (``theta0``, PMGA's manifold) and whose call
  gives ``J[P, q]``; the exact setting of a domain without closed forms is a one-line error;
* the reservoir learns under the learning protocol of its config (penalty, reward scaling,
  horizon, PMGA's ``learn_sigma``) and :func:`bindings.evaluate` measures under the evaluation
  protocol, whatever the learning options;
* :func:`bindings.policy_oracle` refuses a wrong theta length naming the accepted sizes, and
  ``deterministic=True`` outside gym;
* a registered toy domain (a :class:`~mopg.domains.base.DomainBase` with ``policy(sigma=None)``,
  one variant with closed forms) gets the generic bindings.

Reservoir simulations are kept to one compiled kernel configuration (no scores, no penalty, raw
rewards: the evaluation protocol's and PMGA's learning twin's), which compiles in a few seconds.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np
import pytest

from _targets import Targets, TargetsExact
from mopg.domains import LQG, Reservoir, register_domain, unregister_domain
from mopg.domains.lqg_oracle import ExactLQGOracle
from mopg.estimators import rollout
from mopg.experiments import bindings
from mopg.experiments.configs import algorithm_config, resolve
from mopg.experiments.manifolds import manifold as pmga_manifold
from mopg.oracles import SampledOracle

THETA5 = np.array([[50.0, -40.0, -10.0, 30.0, 80.0], [29.6, -53.3, -2.4, 13.5, 82.1]])


def one_line(excinfo: pytest.ExceptionInfo) -> str:
    message = str(excinfo.value)
    assert message and "\n" not in message, repr(message)
    return message


def runner_theta(domain: Any, algorithm: str, cfg: Any) -> np.ndarray:
    """The policies the runner starts from: RA's ``theta0`` (zeros of the oracle's size when
    ``None``), PMGA's manifold at ``rho0`` on three points of its generative space."""
    if algorithm == "pmga":
        man, _ = pmga_manifold(domain, cfg)
        rho0 = np.zeros(man.n_params) if cfg.rho0 is None else np.asarray(cfg.rho0)
        return man.phi(rho0, np.linspace(0.0, 1.0, 3)[:, None])
    assert cfg.theta0 is not None
    return np.asarray(cfg.theta0, dtype=float)[None]


# ------------------------------------------------------------------------------ the oracles
@pytest.mark.parametrize(
    ("domain", "algorithm", "setting", "structure", "kind"),
    [
        ("lqg2", "ra", "exact", "full", ExactLQGOracle),
        ("lqg2", "pmga", "exact", "diagonal", ExactLQGOracle),
        ("lqg2", "ra", "sampled", "full", SampledOracle),
        ("lqg2", "pmga", "sampled", "diagonal", SampledOracle),
        ("dam2", "ra", "sampled", "policy", SampledOracle),
        ("dam2", "pmga", "sampled", "policy", SampledOracle),
    ],
)
def test_the_oracle_has_the_runners_policy_length_and_returns_j(
    domain: str, algorithm: str, setting: str, structure: str, kind: type
) -> None:
    sets = ["episodes=4", "algorithm.horizon=3"] if setting == "sampled" else []
    rc = resolve(domain, algorithm, setting=setting, sets=sets)
    dom, cfg = rc.domain, rc.params
    theta = runner_theta(dom, algorithm, cfg)
    # PMGA asks for its manifold's structure, RA for the default one
    asked = pmga_manifold(dom, cfg)[1] if algorithm == "pmga" else None
    oracle, got = bindings.oracle(dom, cfg, setting, asked)
    assert type(oracle) is kind and got == structure
    assert oracle.dim == theta.shape[1] and oracle.n_obj == dom.n_obj == 2
    if dom.name == "dam2" and algorithm == "ra":
        return  # its learning twin's scaled rewards compile another kernel: checked below
    est = oracle(theta, order=0, rng=np.random.default_rng(0))
    assert est.J.shape == (len(theta), 2) and np.all(np.isfinite(est.J))
    if setting == "sampled":
        assert est.samples == len(theta) * 4 * 3


def test_the_gym_oracle_has_the_runners_policy_length_and_returns_j() -> None:
    pytest.importorskip("mo_gymnasium")
    from mopg.domains.gym import GymOracle

    rc = resolve("gym:water-reservoir-v0", "ra", sets=["episodes=2", "algorithm.horizon=4"])
    dom, cfg = rc.domain, rc.params
    try:
        oracle, structure = bindings.oracle(dom, cfg, "sampled")
        assert isinstance(oracle, GymOracle) and structure == "policy"
        assert oracle.dim == dom.policy().d == dom.describe()["theta_length"]
        assert cfg.theta0 is None and oracle.dim == len(dom.theta0())  # the runner's zeros
        assert (oracle.episodes, oracle.horizon) == (2, 4)
        est = oracle(np.zeros((3, oracle.dim)), order=1, rng=np.random.default_rng(1))
        assert est.J.shape == (3, dom.n_obj) and est.DJ.shape == (3, dom.n_obj, oracle.dim)
        J = bindings.evaluate(dom, np.zeros((2, oracle.dim)), cfg.replace(eval_episodes=2),
                              seed=0, structure=structure)  # fmt: skip
        assert np.asarray(J).shape == (2, dom.n_obj)
        with pytest.raises(ValueError) as excinfo:
            bindings.oracle(dom, cfg, "exact")
        assert "has no exact oracle" in one_line(excinfo)
    finally:
        dom.close()


def test_the_exact_setting_on_the_reservoir_is_a_one_line_error() -> None:
    dom = Reservoir(2)
    for algorithm in ("ra", "pfa", "pmga"):
        cfg = algorithm_config(dom, algorithm, "sampled")
        with pytest.raises(ValueError) as excinfo:
            bindings.oracle(dom, cfg, "exact")
        assert one_line(excinfo) == "dam2 has no exact oracle; use --setting sampled"
    with pytest.raises(ValueError) as excinfo:  # and the route refuses it before any oracle
        resolve("dam2", "ra", setting="exact")
    assert "sampled" in one_line(excinfo)


def test_the_lqg_is_evaluated_exactly_whatever_the_config() -> None:
    dom = LQG(2)
    theta = np.array([[-0.5, 0.0, 0.0, -0.5], [-0.7, 0.05, -0.02, -0.4]])
    cfg = algorithm_config(dom, "ra", "sampled", episodes=10)
    want = ExactLQGOracle(dom, "full")(theta, order=0).J
    for seed in (0, 9):
        np.testing.assert_array_equal(
            bindings.evaluate(dom, theta, cfg, seed=seed, structure="full"), want
        )
    diag = np.array([[-0.5, -0.5], [-0.8, -0.3]])
    as_full = np.stack([np.diag(k).reshape(-1, order="F") for k in diag])
    np.testing.assert_allclose(
        bindings.evaluate(dom, diag, cfg, seed=0, structure="diagonal"),
        bindings.evaluate(dom, as_full, cfg, seed=0, structure="full"),
        rtol=1e-12,
    )


# ------------------------------------------------------------------------------ reservoir protocols
def test_the_reservoir_learns_under_the_learning_protocol_of_its_config() -> None:
    dom = Reservoir(2)
    cfg = algorithm_config(dom, "ra", "sampled", penalty="hinge", reward_scale=True, horizon=7,
                           episodes=33, tau=20.0, estimator="reinforce")  # fmt: skip
    oracle, structure = bindings.oracle(dom, cfg, "sampled")
    assert structure == "policy"
    assert oracle.domain == dom.learning(penalty="hinge", normalise=True, horizon=7)
    assert (oracle.domain.protocol, oracle.domain.horizon) == ("learning", 7)
    assert np.array_equal(oracle.domain.scale, dom.learning(normalise=True).scale)
    assert (oracle.episodes, oracle.horizon, oracle.estimator) == (33, 7, "reinforce")
    assert (oracle.policy.variance, oracle.policy.tau) == ("logistic", 20.0)
    assert oracle.dim == 6 == len(cfg.theta0)  # 5 mean weights and the logistic variance's w
    raw = bindings.oracle(dom, cfg.replace(penalty="none", reward_scale=False), "sampled")[0]
    assert (raw.domain.penalty, raw.domain.normalise) == ("none", False)
    # PMGA: raw rewards, its own horizon, and it explores with learn_sigma
    pm = algorithm_config(dom, "pmga", "sampled", learn_sigma=2.5, sigma=0.2, horizon=11)
    oracle, _ = bindings.oracle(dom, pm, "sampled")
    assert oracle.domain == dom.learning(penalty="none", normalise=False, horizon=11)
    assert (oracle.policy.variance, oracle.policy.sigma, oracle.dim) == ("fixed", 2.5, 5)
    no_learn = bindings.oracle(dom, pm.replace(learn_sigma=0.0), "sampled")[0]
    assert no_learn.policy.sigma == 0.2  # learn_sigma = 0: the evaluated sigma


def test_the_reservoir_is_evaluated_under_the_evaluation_protocol() -> None:
    """``evaluate`` ignores every learning option (penalty, scaling, horizon, episodes,
    learn_sigma) and measures ``eval_episodes`` 100-step episodes of the evaluation twin on
    the stream ``[seed, 1]``; the learning oracle measures its own twin."""
    dom = Reservoir(2)
    pm = algorithm_config(dom, "pmga", "sampled", eval_episodes=60, learn_sigma=3.0, horizon=10,
                          episodes=8)  # fmt: skip
    J = bindings.evaluate(dom, THETA5, pm, seed=4, structure="policy")
    assert J.shape == (2, 2)
    ref = dom.evaluation().evaluate_policies(
        pm.policy(dom), THETA5, episodes=60, rng=np.random.default_rng([4, 1]), crn=pm.eval_crn
    )
    np.testing.assert_array_equal(J, ref)
    for changes in ({"learn_sigma": 0.5}, {"horizon": 3, "episodes": 50}):
        np.testing.assert_array_equal(
            bindings.evaluate(dom, THETA5, pm.replace(**changes), seed=4, structure="policy"), J
        )
    # not vacuous: the evaluated sigma, the episodes and the seed do change the numbers
    for other in (pm.replace(sigma=5.0), pm.replace(eval_episodes=61)):
        assert not np.array_equal(
            bindings.evaluate(dom, THETA5, other, seed=4, structure="policy"), J
        )
    assert not np.array_equal(bindings.evaluate(dom, THETA5, pm, seed=5, structure="policy"), J)
    # the learning oracle simulates the learning twin (s0 ~ U(0, 160), 10 steps, sigma 3)
    oracle, _ = bindings.oracle(dom, pm, "sampled")
    est = oracle(THETA5, order=0, rng=np.random.default_rng(7))
    twin = rollout(dom.learning(horizon=10), dom.policy(sigma=3.0), THETA5, episodes=8,
                   horizon=10, rng=np.random.default_rng(7), scores=False)  # fmt: skip
    np.testing.assert_array_equal(est.J, twin.returns.mean(1))
    assert est.samples == 2 * 8 * 10
    # RA's logistic-variance policy is evaluated with its own sigma too, its learning
    # penalty and scaling notwithstanding
    ra = algorithm_config(dom, "ra", "sampled", eval_episodes=60, penalty="hinge")
    theta6 = np.column_stack([THETA5, [0.0, 1.0]])
    Jra = bindings.evaluate(dom, theta6, ra, seed=4, structure="policy")
    np.testing.assert_array_equal(
        bindings.evaluate(dom, theta6, ra.replace(penalty="printed", reward_scale=False,
                                                  horizon=3), seed=4, structure="policy"),
        Jra,
    )  # fmt: skip


# ------------------------------------------------------------------------------ policy_oracle
def test_policy_oracle_on_the_lqg_takes_diagonal_or_full_gains() -> None:
    dom = LQG(3)
    oracle, info = bindings.policy_oracle(dom, 3, exact=True, episodes=0, horizon=None)
    assert isinstance(oracle, ExactLQGOracle) and oracle.dim == 3
    assert info == {"structure": "diagonal", "setting": "exact"}
    oracle, info = bindings.policy_oracle(dom, 9, exact=False, episodes=5, horizon=None)
    assert isinstance(oracle, SampledOracle) and oracle.dim == 9
    assert (oracle.episodes, oracle.horizon) == (5, dom.horizon)
    assert info == {"structure": "full", "setting": "sampled", "episodes": 5, "horizon": 50}
    for n in (1, 4, 8, 10):
        for exact in (True, False):
            with pytest.raises(ValueError) as excinfo:
                bindings.policy_oracle(dom, n, exact=exact, episodes=5, horizon=None)
            message = one_line(excinfo)
            assert f"--theta has {n} values" in message
            assert "3 (diagonal K) or 9 (full K, column-major)" in message


def test_policy_oracle_on_the_reservoir_takes_five_weights() -> None:
    dom = Reservoir(2)
    oracle, info = bindings.policy_oracle(dom, 5, exact=False, episodes=7, horizon=12)
    assert oracle.dim == 5 and (oracle.episodes, oracle.horizon) == (7, 12)
    assert oracle.domain is dom and info["protocol"] == "evaluation"
    for n in (4, 6):
        with pytest.raises(ValueError) as excinfo:
            bindings.policy_oracle(dom, n, exact=False, episodes=7, horizon=None)
        message = one_line(excinfo)
        assert f"--theta has {n} values; dam2 takes 5" in message
    with pytest.raises(ValueError) as excinfo:
        bindings.policy_oracle(dom, 5, exact=True, episodes=7, horizon=None)
    assert "dam2 has no closed form" in one_line(excinfo)


@pytest.mark.parametrize("domain", [LQG(2), Reservoir(2)], ids=["lqg2", "dam2"])
def test_policy_oracle_refuses_deterministic_outside_gym(domain: Any) -> None:
    n = 2 if isinstance(domain, LQG) else 5
    for exact in (False, True):
        with pytest.raises(ValueError) as excinfo:
            bindings.policy_oracle(domain, n, exact=exact, episodes=3, horizon=None,
                                   deterministic=True)  # fmt: skip
        assert one_line(excinfo) == "--deterministic applies to gym:ENV_ID domains only"


def test_policy_oracle_on_gym_names_its_layout_and_takes_the_mean_action() -> None:
    pytest.importorskip("mo_gymnasium")
    from mopg.domains import make_domain
    from mopg.domains.gym import MeanActionPolicy

    dom = make_domain("gym:water-reservoir-v0")
    try:
        d = dom.policy().d
        with pytest.raises(ValueError) as excinfo:
            bindings.policy_oracle(dom, d + 1, exact=False, episodes=2, horizon=None)
        message = one_line(excinfo)
        assert f"--theta has {d + 1} values" in message and f"takes {d} " in message
        assert f"mopg describe {dom.name}" in message
        oracle, info = bindings.policy_oracle(dom, d, exact=False, episodes=2, horizon=5,
                                              deterministic=True)  # fmt: skip
        assert isinstance(oracle.policy, MeanActionPolicy) and info["deterministic"] is True
        assert (oracle.episodes, oracle.horizon) == (2, 5)
        with pytest.raises(ValueError) as excinfo:
            bindings.policy_oracle(dom, d, exact=True, episodes=2, horizon=None)
        assert "has no closed form" in one_line(excinfo)
    finally:
        dom.close()


# ------------------------------------------------------------------------------ a new domain
@dataclass(frozen=True)
class Toy(Targets):
    """The two-target domain (tests/_targets.py); it records its closes."""

    name: str = field(default="toy", compare=False)
    closed: ClassVar[list[str]] = []

    def close(self) -> None:
        self.closed.append(self.name)


@dataclass(frozen=True)
class ExactToy(Toy):
    """:class:`Toy` with its closed forms."""

    name: str = field(default="toyx", compare=False)
    exact_structure = "mean"

    def exact_oracle(self, structure: str) -> TargetsExact:
        return TargetsExact(self.sigma, structure)


@pytest.fixture
def toys():
    register_domain("toy", r"toy", lambda m, **o: Toy(**o), "toy (a test domain)", Toy)
    register_domain("toyx", r"toyx", lambda m, **o: ExactToy(**o), "toyx (a test domain)",
                    ExactToy)  # fmt: skip
    Toy.closed.clear()
    yield
    unregister_domain("toy")
    unregister_domain("toyx")


def test_a_new_domain_gets_the_generic_bindings(toys) -> None:
    for fn in (bindings.oracle, bindings.evaluate, bindings.policy_oracle):
        assert fn.dispatch(Toy) is fn.dispatch(ExactToy) is fn.dispatch(object)
    rc = resolve(
        "toy", "ra", sets=["algorithm.sigma=0.3", "episodes=6", "eval_episodes=40", "seed=2"]
    )
    dom, cfg = rc.domain, rc.params
    assert rc.setting == "sampled" and type(dom) is Toy
    oracle, structure = bindings.oracle(dom, cfg, "sampled")
    assert type(oracle) is SampledOracle and structure == "policy"
    assert oracle.domain is dom and oracle.policy.sigma == 0.3 and dom.sigma == 0.5
    assert (oracle.episodes, oracle.horizon, oracle.dim) == (6, dom.horizon, 2)
    est = oracle(np.zeros((3, 2)), order=1, rng=np.random.default_rng(0))
    assert est.J.shape == (3, 2) and est.DJ.shape == (3, 2, 2) and est.samples == 3 * 6
    longer = bindings.oracle(dom, cfg.replace(horizon=4), "sampled")[0]
    assert longer.horizon == 4
    # no closed form: the exact setting is refused by the route and by the binding
    with pytest.raises(ValueError) as excinfo:
        bindings.oracle(dom, cfg, "exact")
    assert one_line(excinfo) == "toy has no exact oracle; use --setting sampled"
    with pytest.raises(ValueError, match="supports --setting sampled only"):
        resolve("toy", "ra", setting="exact")
    # evaluation: eval_episodes fresh episodes of the policy with cfg.sigma on [seed, 1]
    theta = np.array([[0.2, 0.3], [0.9, 1.1]])
    J = bindings.evaluate(dom, theta, cfg, seed=rc.seed, structure=structure)
    want = rollout(dom, dom.policy(sigma=0.3), theta, episodes=40, horizon=1,
                   rng=np.random.default_rng([2, 1]), scores=False).returns.mean(1)  # fmt: skip
    np.testing.assert_array_equal(J, want)
    assert Toy.closed == ["toy"]  # and the simulator is released
    # one policy: the domain's own policy, its size checked
    oracle, info = bindings.policy_oracle(dom, 2, exact=False, episodes=5, horizon=None)
    assert type(oracle) is SampledOracle and oracle.dim == 2 and oracle.policy.sigma == 0.5
    assert info == {"setting": "sampled", "episodes": 5, "horizon": 1}
    with pytest.raises(ValueError) as excinfo:
        bindings.policy_oracle(dom, 3, exact=False, episodes=5, horizon=None)
    assert one_line(excinfo) == "--theta has 3 values; toy takes 2"
    with pytest.raises(ValueError) as excinfo:
        bindings.policy_oracle(dom, 2, exact=True, episodes=5, horizon=None)
    assert "toy has no closed form" in one_line(excinfo)
    with pytest.raises(ValueError, match=re.escape("--deterministic applies to gym:ENV_ID")):
        bindings.policy_oracle(dom, 2, exact=False, episodes=5, horizon=None, deterministic=True)


def test_a_new_domain_with_closed_forms_gets_its_exact_oracle(toys) -> None:
    rc = resolve("toyx", "ra")
    assert rc.setting == "exact"  # the first setting of a domain with closed forms
    dom, cfg = rc.domain, rc.params
    oracle, structure = bindings.oracle(dom, cfg, "exact")
    assert oracle == TargetsExact(0.5, "mean") and structure == "mean"
    assert bindings.oracle(dom, cfg, "exact", "other")[0].structure == "other"
    # the sampled setting simulates, under the parameterisation's name
    s = resolve("toyx", "ra", setting="sampled", sets=["episodes=4"])
    sampled, structure = bindings.oracle(s.domain, s.params, "sampled")
    assert type(sampled) is SampledOracle and structure == "mean" and sampled.dim == oracle.dim
    # evaluation is the closed form, whatever the seed
    theta = np.array([[0.2, 0.3], [0.9, 1.1]])
    for seed in (0, 1):
        np.testing.assert_array_equal(
            bindings.evaluate(dom, theta, s.params, seed=seed, structure="mean"),
            TargetsExact(0.5, "mean")(theta, order=0).J,
        )
    oracle, info = bindings.policy_oracle(dom, 2, exact=True, episodes=0, horizon=None)
    assert oracle == TargetsExact(0.5, "mean") and info == {"setting": "exact"}


def test_policy_oracle_refuses_a_wrong_length_with_closed_forms_too(toys) -> None:
    with pytest.raises(ValueError, match="--theta has 3 values"):
        bindings.policy_oracle(ExactToy(), 3, exact=True, episodes=0, horizon=None)
