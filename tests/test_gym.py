"""The reservoir against its slow twin and MO-Gymnasium's ``water-reservoir-v0``; the gym adapter.

* Exactness (no MO-Gymnasium needed): the batched ``Reservoir.transition`` / ``step`` equal the
  per-element pure-Python reference of ``tests/_reference_reservoir.py`` bit for bit on the same
  inflow draws, for q = 2, 3, 4, every penalty variant, raw and normalised rewards.
* Distribution (skipped only where ``mo_gymnasium`` is not importable): mopg's ``Reservoir`` and
  MO-Gymnasium's ``DamEnv`` run the same fixed policies with independent seeds; per-objective mean
  per-step-average returns must agree within 4 combined standard errors and the per-episode
  return distributions must pass a two-sample KS test (p > 1e-3) at the fixed seeds.

Mapping (mo_gymnasium 1.3.2, ``mo_gymnasium/envs/water_reservoir/dam_env.py``). The constants
(``S = 1``, ``W_IRR = 50``, ``H_FLO_U = 50``, ``S_MIN_REL = 100``, inflow ``N(40, 10²)``,
``Q_MEF = 0``, ``GAMMA_H2O = 1000``, ``W_HYD = 4.36``, ``Q_FLO_D = 30``, ``ETA = 1``, ``G = 9.81``),
the release bounds ``[max(s − 100, 0), s]``, the transition ``s' = max(s + ε − ã, 0)`` and the four
objectives (the hydropower term uses ``h' = s'/S``, as mopg does) are the same, so

* ``DamEnv(nO=q, penalize=False, normalized_action=False)`` (the default), returns averaged over
  the steps, ≡ ``Reservoir(q, protocol="evaluation")``: both start uniformly on the same ten
  storages (MO-Gymnasium stores them as float32);
* ``DamEnv(nO=q, penalize=True)`` ≡ ``Reservoir(q, protocol="learning", penalty="hinge")``
  (``−|ã − a|`` added to every objective) **except the start**: MO-Gymnasium draws
  ``s0 ~ integers(0, 160)`` (0, 1, …, 159), mopg ``U(0, 160)``; the test gives mopg's simulator
  MO-Gymnasium's integer start to compare the dynamics.

No counterpart: mopg's ``penalty="printed"`` and ``normalise=True`` (MO-Gymnasium has neither),
MO-Gymnasium's ``normalized_action=True`` (a release fraction mapped linearly onto the bounds
without clipping). MO-Gymnasium keeps the state in float32 (mopg float64: differences ~1e-6,
far below the tolerances). Its utopia / antiutopia differ from mopg's docs/methods.md §2 values in the 3rd
utopia entry (−0.0001 vs −0.001) and the 4th objective's (−9 / −12 vs −0.5 / −40); these are
metadata, not dynamics, and are not compared.
"""

from __future__ import annotations

import json
import pickle
import sys
import warnings

import numpy as np
import pytest
from scipy import stats

from _reference_reservoir import reference_step, reference_trajectories, reference_transition
from mopg.domains.reservoir import PAPER_CENTRES, PAPER_WIDTHS, Reservoir
from mopg.estimators import rollout

SIGMA = 0.1
LINEAR = np.array([50.0, -40.0, -10.0, 30.0, 80.0])  # release grows with the storage


def _variants():
    for q in (2, 3, 4):
        yield Reservoir(q)
        for penalty in ("none", "printed", "hinge"):
            for normalise in (False, True):
                yield Reservoir(q).learning(penalty=penalty, normalise=normalise)


VARIANTS = list(_variants())
IDS = [f"q{d.q}-{d.protocol}-{d.penalty}-{'norm' if d.normalise else 'raw'}" for d in VARIANTS]


def _states_actions(rng: np.random.Generator, n: int) -> tuple[np.ndarray, np.ndarray]:
    """Storages incl. 0 and > 100 (a_lo > 0); releases below, inside and above the bounds."""
    s = np.concatenate([[0.0, 0.0, 100.0, 150.0, 30.0], rng.uniform(0.0, 220.0, n - 5)])
    a = np.concatenate([[-5.0, 10.0, 20.0, 200.0, 30.0], rng.normal(50.0, 60.0, n - 5)])
    return s[:, None], a[:, None]


# ----------------------------------------------------------------------------- exactness
@pytest.mark.parametrize("dom", VARIANTS, ids=IDS)
def test_transition_equals_reference_exactly(dom):
    rng = np.random.default_rng(20240611)
    s, a = _states_actions(rng, 400)
    eps = rng.normal(40.0, 30.0, size=s.shape)  # wide, so that s' = 0 (empty reservoir) occurs
    s_next, r = dom.transition(s, a, eps)
    ref = [reference_transition(dom, s[i, 0], a[i, 0], eps[i, 0]) for i in range(len(s))]
    assert np.array_equal(s_next[:, 0], [x[0] for x in ref])
    assert np.array_equal(r, np.array([x[1] for x in ref]))
    assert r.shape == (len(s), dom.q)


@pytest.mark.parametrize("dom", VARIANTS, ids=IDS)
def test_step_equals_reference_for_the_same_draws(dom):
    s, a = _states_actions(np.random.default_rng(7), 300)
    s1, r1 = dom.step(s, a, np.random.default_rng(11))
    s2, r2 = reference_step(dom, s, a, np.random.default_rng(11))  # one scalar draw per element
    assert np.array_equal(s1, s2)
    assert np.array_equal(r1, r2)


@pytest.mark.parametrize("q", [2, 3, 4])
@pytest.mark.parametrize("penalty", ["none", "printed", "hinge"])
def test_trajectories_equal_reference_exactly(q, penalty):
    dom = Reservoir(q).learning(penalty=penalty, normalise=penalty != "none", horizon=30)
    rng = np.random.default_rng(3)
    n, H = 64, 30
    s0 = dom.reset(n, rng)
    actions = rng.normal(45.0, 40.0, size=(H, n))
    inflows = rng.normal(dom.inflow_mean, dom.inflow_std, size=(H, n))
    states_ref, rewards_ref = reference_trajectories(dom, s0[:, 0], actions, inflows)
    s = s0
    for t in range(H):
        s, r = dom.transition(s, actions[t][:, None], inflows[t][:, None])
        assert np.array_equal(s[:, 0], states_ref[t + 1])
        assert np.array_equal(r, rewards_ref[t])


# ----------------------------------------------------------------------------- MO-Gymnasium
@pytest.fixture(scope="module")
def mo_gym():
    return pytest.importorskip("mo_gymnasium")


class _IntegerStart:
    """mopg's reservoir with MO-Gymnasium's ``penalize=True`` start ``s0 ~ integers(0, 160)``."""

    def __init__(self, base: Reservoir):
        self.base = base

    def __getattr__(self, key):
        return getattr(self.base, key)

    def reset(self, n: int, rng: np.random.Generator) -> np.ndarray:
        return rng.integers(0, 160, size=(n, 1)).astype(float)


def mogym_returns(
    mo_gym, theta: np.ndarray, *, q: int, penalize: bool, episodes: int, horizon: int, seed: int
) -> np.ndarray:
    """Per-episode per-step-average returns ``(episodes, q)`` of ``water-reservoir-v0``, stepped
    one environment step at a time with ``a = θᵀφ(s) + σ ξ`` (mopg's paper features ``φ``)."""
    with warnings.catch_warnings():  # DamEnv's float64 reward bounds in a float32 Box
        warnings.simplefilter("ignore", UserWarning)
        env = mo_gym.make("water-reservoir-v0", nO=q, penalize=penalize, time_limit=horizon)
    phi = Reservoir(q).phi
    rng = np.random.default_rng(seed)
    out = np.zeros((episodes, q))
    for n in range(episodes):
        obs, _ = env.reset(seed=int(rng.integers(2**31 - 1)))
        for _ in range(horizon):
            a = float(phi(np.asarray(obs, dtype=float)) @ theta) + SIGMA * rng.standard_normal()
            obs, r, _, _, _ = env.step(np.array([a]))
            out[n] += r
    env.close()
    return out / horizon


def mopg_returns(dom, theta: np.ndarray, *, episodes: int, seed: int) -> np.ndarray:
    batch = rollout(
        dom, Reservoir(dom.q).policy(sigma=SIGMA), theta[None], episodes=episodes,
        horizon=dom.horizon, rng=np.random.default_rng(seed), scores=False,
    )  # fmt: skip
    return batch.returns[0]


def assert_same_distribution(R_gym: np.ndarray, R_mopg: np.ndarray, label: str) -> None:
    se = np.sqrt(R_gym.var(0, ddof=1) / len(R_gym) + R_mopg.var(0, ddof=1) / len(R_mopg))
    diff = R_gym.mean(0) - R_mopg.mean(0)
    # 4 combined standard errors; 1e-4 absolute covers MO-Gymnasium's float32 state
    assert np.all(np.abs(diff) <= 4.0 * se + 1e-4), (
        f"{label}: mean returns differ, MO-Gym {R_gym.mean(0)}, mopg {R_mopg.mean(0)}, "
        f"z = {diff / np.maximum(se, 1e-12)}"
    )
    for i in range(R_gym.shape[1]):
        if np.ptp(R_gym[:, i]) == 0 and np.ptp(R_mopg[:, i]) == 0:
            assert R_gym[0, i] == pytest.approx(R_mopg[0, i], abs=1e-4)
            continue
        p = stats.ks_2samp(R_gym[:, i], R_mopg[:, i]).pvalue
        assert p > 1e-3, f"{label}: objective {i + 1} return distributions differ (KS p = {p:.2g})"


EVAL_POLICIES = {
    "const30": np.array([30.0, 0, 0, 0, 0]),
    "const50": np.array([50.0, 0, 0, 0, 0]),
    "const80": np.array([80.0, 0, 0, 0, 0]),
    "linear": LINEAR,
}
H_DIST, N_GYM, N_MOPG = 20, 600, 4000


@pytest.mark.parametrize("label", list(EVAL_POLICIES))
def test_reservoir_matches_mogym_evaluation(mo_gym, label):
    theta = EVAL_POLICIES[label]
    R_gym = mogym_returns(
        mo_gym, theta, q=4, penalize=False, episodes=N_GYM, horizon=H_DIST, seed=101
    )
    R_mopg = mopg_returns(Reservoir(4, horizon=H_DIST), theta, episodes=N_MOPG, seed=202)
    assert_same_distribution(R_gym, R_mopg, f"evaluation/{label}")


@pytest.mark.parametrize("label", ["const120", "linear"])
def test_reservoir_hinge_penalty_matches_mogym_penalize(mo_gym, label):
    theta = {"const120": np.array([120.0, 0, 0, 0, 0]), "linear": LINEAR}[label]
    R_gym = mogym_returns(
        mo_gym, theta, q=4, penalize=True, episodes=N_GYM, horizon=H_DIST, seed=303
    )
    dom = _IntegerStart(Reservoir(4).learning(penalty="hinge", horizon=H_DIST))
    R_mopg = mopg_returns(dom, theta, episodes=N_MOPG, seed=404)
    assert_same_distribution(R_gym, R_mopg, f"penalize/{label}")


# ----------------------------------------------------------------------------- the adapter
@pytest.fixture(scope="module")
def dam_gym(mo_gym):
    from mopg.domains.gym import make_gym_domain

    dom = make_gym_domain(
        "gym:water-reservoir-v0", env_kwargs={"nO": 3}, features="rbf",
        centres=list(PAPER_CENTRES), widths=list(PAPER_WIDTHS), returns="average",
    )  # fmt: skip
    yield dom
    dom.close()


def test_gym_domain_metadata(dam_gym):
    assert dam_gym.name == "gym:water-reservoir-v0"
    assert (dam_gym.n_obj, dam_gym.state_dim, dam_gym.action_dim) == (3, 1, 1)
    assert dam_gym.horizon == 100 and dam_gym.averaged and dam_gym.discount == 1.0
    assert dam_gym.utopia == (-0.5, -9.0, -0.0001)  # the environment's own points
    assert dam_gym.antiutopia == (-65.0, -12.0, -0.7)
    s = np.linspace(0.0, 200.0, 9)[:, None]
    assert np.array_equal(
        dam_gym.phi(s), Reservoir(3).phi(s)
    )  # docs/methods.md §3's features, exactly


def test_gym_rollout_shapes_and_reproducibility(dam_gym):
    from mopg.domains.gym import gym_policy

    policy = gym_policy(dam_gym, sigma=SIGMA)
    theta = np.stack([LINEAR, EVAL_POLICIES["const50"]])

    def run(seed):
        return rollout(dam_gym, policy, theta, episodes=6, horizon=12,
                       rng=np.random.default_rng(seed), per_step=True, hessian=True)  # fmt: skip

    a, b, c = run(5), run(5), run(6)
    assert a.returns.shape == (2, 6, 3) and a.score_sum.shape == (2, 6, 5)
    assert np.all(np.isfinite(a.returns)) and np.all(a.returns <= 0)
    for x, y in [(a.returns, b.returns), (a.score_sum, b.score_sum), (a.hess_sum, b.hess_sum)]:
        assert np.array_equal(x, y)
    assert not np.array_equal(a.returns, c.returns)


def test_gym_adapter_matches_reservoir_in_distribution(dam_gym):
    policy = dam_gym.policy(sigma=SIGMA)
    R_gym = rollout(dam_gym, policy, LINEAR[None], episodes=600, horizon=H_DIST,
                    rng=np.random.default_rng(8), scores=False).returns[0]  # fmt: skip
    R_mopg = mopg_returns(Reservoir(3, horizon=H_DIST), LINEAR, episodes=N_MOPG, seed=9)
    assert_same_distribution(R_gym, R_mopg, "adapter/linear")


def test_gym_done_stops_counting(mo_gym):
    """An episode that ends (the env's time limit) contributes nothing after its last step."""
    from mopg.domains.gym import make_gym_domain

    theta = LINEAR[None]
    out = {}
    for limit in (5, 10):
        dom = make_gym_domain(
            "water-reservoir-v0", env_kwargs={"time_limit": limit}, features="rbf",
            centres=list(PAPER_CENTRES), widths=list(PAPER_WIDTHS),
        )  # fmt: skip
        assert dom.horizon == limit  # the environment's own time limit
        out[limit] = rollout(dom, dom.policy(), theta, episodes=4, horizon=10,
                             rng=np.random.default_rng(1), per_step=True)  # fmt: skip
        dom.close()
    short, full = out[5], out[10]
    assert (short.steps, full.steps) == (4 * 5, 4 * 10)  # real steps only
    assert np.allclose(short.returns, full.step_rewards[:, :, :5].sum(2), rtol=0, atol=1e-12)
    assert np.array_equal(short.step_rewards[:, :, 5:], np.zeros_like(short.step_rewards[:, :, 5:]))
    assert np.allclose(short.score_sum, full.cum_score[:, :, 4], rtol=0, atol=1e-12)


def test_gym_mountaincar_continuous(mo_gym):
    from mopg.domains.gym import make_gym_domain

    dom = make_gym_domain(
        "mo-mountaincarcontinuous-v0", horizon=40, returns="discounted", gamma=0.99,
        features="rbf", centres=[[-0.9, 0.0], [-0.3, 0.0], [0.3, 0.0]], widths=0.5,
        obs_norm="none", variance="fixed",
    )  # fmt: skip
    assert (dom.n_obj, dom.state_dim, dom.action_dim, dom.n_features) == (2, 2, 1, 4)
    weight = sum(0.99**t for t in range(40))
    assert np.allclose(dom.utopia, (0.0, 0.0)) and np.allclose(dom.antiutopia, (-weight, -weight))
    policy = dom.policy(sigma=0.5)
    theta = np.array([[0.0, 0.5, 0.0, -0.5], [0.1, 0.0, 0.0, 0.0], [0.0, 0.0, 0.0, 0.0]])
    a = rollout(dom, policy, theta, episodes=3, horizon=40, rng=np.random.default_rng(2))
    b = rollout(dom, policy, theta, episodes=3, horizon=40, rng=np.random.default_rng(2))
    assert a.returns.shape == (3, 3, 2) and a.score_sum.shape == (3, 3, 4)
    assert np.array_equal(a.returns, b.returns) and np.array_equal(a.score_sum, b.score_sum)
    dom.close()


def test_gym_options_rebuild_and_reresolve(mo_gym):
    from mopg.domains.gym import make_gym_domain

    dom = make_gym_domain("water-reservoir-v0")
    opts = dom.options()
    assert opts["utopia"] is None and opts["horizon"] is None  # "the environment's"
    assert dom.utopia == (-50.0, -900.0) and dom.horizon == 100  # per-step points x 100 steps
    again = make_gym_domain(dom.name, env_id=dom.env_id, **opts)  # what a config round trip does
    assert (again.utopia, again.antiutopia, again.horizon) == (dom.utopia, dom.antiutopia, 100)
    three = make_gym_domain(dom.name, **{**opts, "env_kwargs": {"nO": 3}, "returns": "average"})
    assert three.n_obj == 3 and three.utopia == (-0.5, -9.0, -0.0001)
    summed = make_gym_domain(dom.name, **{**opts, "horizon": 10})
    assert summed.utopia == (-5.0, -90.0)  # per-step points x sum of the step weights


def test_gym_domain_pickles(dam_gym):
    theta = LINEAR[None]
    rollout(dam_gym, dam_gym.policy(), theta, episodes=2, horizon=3, rng=np.random.default_rng(0))
    clone = pickle.loads(pickle.dumps(dam_gym))
    a = rollout(clone, clone.policy(), theta, episodes=2, horizon=3, rng=np.random.default_rng(0))
    b = rollout(dam_gym, dam_gym.policy(), theta, episodes=2, horizon=3,
                rng=np.random.default_rng(0))  # fmt: skip
    assert np.array_equal(a.returns, b.returns)
    clone.close()


# ----------------------------------------------------------------------------- errors
def _one_line_error(excinfo) -> str:
    msg = str(excinfo.value)
    assert "\n" not in msg
    return msg


def test_unknown_env_id_lists_close_matches(mo_gym):
    from mopg.domains.gym import make_gym_domain

    with pytest.raises(ValueError) as excinfo:
        make_gym_domain("gym:water-reservior-v0")
    msg = _one_line_error(excinfo)
    assert "unknown" in msg and "water-reservoir-v0" in msg


def test_discrete_action_env_is_refused(mo_gym):
    from mopg.domains.gym import make_gym_domain

    with pytest.raises(ValueError) as excinfo:
        make_gym_domain("deep-sea-treasure-v0")
    msg = _one_line_error(excinfo)
    assert "Discrete(4)" in msg and "continuous Box" in msg


def test_single_objective_env_is_refused(mo_gym):
    from mopg.domains.gym import make_gym_domain

    with pytest.raises(ValueError, match="not a multi-objective") as excinfo:
        make_gym_domain("Pendulum-v1")
    _one_line_error(excinfo)


@pytest.mark.parametrize(
    ("options", "needle"),
    [
        ({"horizn": 10}, "unknown option horizn"),
        ({"features": "poly"}, "unknown gym features"),
        ({"features": "rbf"}, "needs centres"),
        ({"features": "rbf", "centres": [[0.0, 1.0]], "widths": 1.0}, "shape (k, 1)"),
        ({"utopia": [0.0]}, "utopia must be 2"),
        ({"gamma": 0.9}, "gamma has no effect with returns='sum'"),
        ({"returns": "discounted", "gamma": 1.0}, "gamma must be in (0, 1)"),
        ({"returns": "mean"}, "unknown returns"),
        ({"horizon": 200}, "exceeds water-reservoir-v0's own time limit of 100"),
        ({"tau": 2.0}, "tau has no effect with variance='fixed'"),
        ({"variance": "logistic", "sigma": 1.0, "tau": 0.5}, "sigma has no effect"),
        ({"obs_norm": "bounds"}, "needs a bounded observation space"),
        ({"max_envs": 0}, "max_envs"),
        ({"env_kwargs": {"bogus": 1}}, "bad env_kwargs"),
    ],
)
def test_bad_options_are_one_line_errors(mo_gym, options, needle):
    from mopg.domains.gym import make_gym_domain

    with pytest.raises(ValueError) as excinfo:
        make_gym_domain("water-reservoir-v0", **options)
    assert needle in _one_line_error(excinfo)


def test_missing_extra_names_the_install(monkeypatch):
    from mopg.domains.gym import MissingExtraError, make_gym_domain

    monkeypatch.setitem(sys.modules, "mo_gymnasium", None)  # `import mo_gymnasium` now fails
    with pytest.raises(MissingExtraError) as excinfo:
        make_gym_domain("water-reservoir-v0")
    assert isinstance(excinfo.value, ImportError) and isinstance(excinfo.value, ValueError)
    assert "pip install 'mopg[gym]'" in _one_line_error(excinfo)


# ----------------------------------------------------------------------------- issue 12
def _plain_loop(env_id, seeds, action_fn, horizon=None, **kwargs):
    """Episode returns (sums) and real steps of a plain Gymnasium loop, one env, given seeds."""
    import mo_gymnasium

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        env = mo_gymnasium.make(env_id, **kwargs)
    R, steps = [], 0
    for seed in seeds:
        obs, _ = env.reset(seed=int(seed))
        total, t, done = 0.0, 0, False
        while not done and (horizon is None or t < horizon):
            obs, r, term, trunc, _ = env.step(action_fn(obs))
            total, t, steps, done = total + np.asarray(r, float), t + 1, steps + 1, term or trunc
        R.append(total)
    env.close()
    return np.array(R), steps


PUMP = np.array([0.0, 0.0, 3.0])  # a = 3 v/0.07 (affine features on [-1, 1]): reaches the goal


def _mountaincar(**options):
    from mopg.domains.gym import make_gym_domain

    return make_gym_domain("mo-mountaincarcontinuous-v0", variance="fixed", **options)


def test_finished_episodes_are_not_stepped_and_samples_are_real_steps(mo_gym):
    """Deterministic goal-reaching policy: returns and steps equal a plain loop exactly, and
    finished environments are never stepped again."""
    from mopg.domains.gym import MeanActionPolicy

    dom = _mountaincar()
    calls = []
    rng = np.random.default_rng(4)
    seeds = np.random.default_rng(4).integers(0, 2**31 - 1, size=6)
    batch = rollout(dom, MeanActionPolicy(dom.policy()), PUMP[None], episodes=6,
                    horizon=dom.horizon, rng=rng, scores=False)  # fmt: skip
    for env in dom._pool[:6]:
        calls.append(env.unwrapped.state is not None)

    def act(obs):
        return np.array([np.clip(3.0 * obs[1] / 0.07, -1, 1)], dtype=np.float32)

    R, steps = _plain_loop("mo-mountaincarcontinuous-v0", seeds, act)
    assert batch.steps == steps and steps < 6 * dom.horizon  # the episodes end early
    assert np.allclose(batch.returns[0], R, rtol=0, atol=1e-4)
    # the oracle reports the real steps
    from mopg.oracles import SampledOracle

    oracle = SampledOracle(dom, MeanActionPolicy(dom.policy()), episodes=6, horizon=dom.horizon)
    est = oracle(PUMP[None], order=0, rng=np.random.default_rng(4))
    assert est.samples == steps
    dom.close()


def test_finished_environments_get_no_step_calls(mo_gym, monkeypatch):
    dom = _mountaincar(horizon=30)
    policy = dom.policy()
    rollout(dom, policy, np.zeros((1, 3)), episodes=3, horizon=5, rng=np.random.default_rng(0))
    counts = [0] * 3
    for i, env in enumerate(dom._pool[:3]):
        original = env.step

        def counted(a, i=i, original=original):
            counts[i] += 1
            return original(a)

        monkeypatch.setattr(env, "step", counted)
    b = rollout(dom, policy, np.zeros((1, 3)), episodes=3, horizon=100,
                rng=np.random.default_rng(1))  # fmt: skip
    assert counts == [30, 30, 30] and b.steps == 90  # horizon=30 replaced the 999-step limit


def test_returns_kinds_and_gamma(mo_gym):
    theta = PUMP[None]
    out = {}
    for kind, extra in (("sum", {}), ("average", {}), ("discounted", {"gamma": 0.9})):
        dom = _mountaincar(horizon=50, returns=kind, **extra)
        b = rollout(dom, dom.policy(), theta, episodes=3, horizon=50,
                    rng=np.random.default_rng(5), per_step=True)  # fmt: skip
        out[kind] = b
        dom.close()
    raw = out["sum"].step_rewards
    assert np.allclose(out["average"].returns, raw.sum(2) / 50)
    assert np.allclose(out["discounted"].returns, (raw * 0.9 ** np.arange(50)[:, None]).sum(2))
    assert np.allclose(out["sum"].returns[..., 0], -50.0)  # time: -1 per step, no goal in 50


def test_pool_is_reused_and_bounded(mo_gym):
    dom = _mountaincar(horizon=5, max_envs=4)
    policy = dom.policy()
    theta = np.zeros((5, 3))
    rollout(dom, policy, theta, episodes=2, horizon=5, rng=np.random.default_rng(0))
    first = list(dom._pool)
    assert len(first) == 4  # groups of 2 policies x 2 episodes
    rollout(dom, policy, theta[:1], episodes=3, horizon=5, rng=np.random.default_rng(0))
    assert dom._pool[:3] == first[:3] and len(dom._pool) == 4  # reused, not made again
    grouped = rollout(dom, policy, theta, episodes=2, horizon=5, rng=np.random.default_rng(9))
    assert grouped.returns.shape == (5, 2, 2) and grouped.steps == 50
    dom.close()


def test_running_observation_normalisation(mo_gym):
    from mopg.domains.gym import make_gym_domain

    dom = make_gym_domain("water-reservoir-v0", obs_norm="running")
    policy = dom.policy()
    theta = np.array([[50.0, 0.0]])
    s = np.array([[100.0]])
    assert np.allclose(dom.phi(s), [[1.0, 100.0]])  # no statistics yet: identity
    rollout(dom, policy, theta, episodes=4, horizon=20, rng=np.random.default_rng(0))
    dom.reset(1, np.random.default_rng(0))  # folds the statistics of the rollout
    state = dom.run_state()
    assert state["obs_count"] == 4 * 21 + 1
    mean, std = state["obs_mean"][0], np.sqrt(state["obs_m2"][0] / state["obs_count"])
    assert np.allclose(dom.phi(s), [[1.0, (100.0 - mean) / std]])
    J = dom.evaluate_policies(theta, episodes=3, rng=np.random.default_rng(1))  # frozen
    assert dom.run_state()["obs_count"] == state["obs_count"] and J.shape == (1, 2)
    again = make_gym_domain("water-reservoir-v0", obs_norm="running")
    again.load_state(state)
    assert np.array_equal(again.phi(s), dom.phi(s))


def test_logistic_variance_and_theta0(mo_gym):
    dom = _mountaincar()
    assert dom.policy().d == 3
    mc = __import__("mopg.domains.gym", fromlist=["x"]).make_gym_domain(
        "mo-mountaincarcontinuous-v0"
    )  # the preset: learnable σ = 0.7 with τ = 0.98
    pol = mc.policy()
    assert (pol.variance, pol.d, mc.tau) == ("logistic", 4, 0.98)
    assert np.isclose(mc.sigma, 0.7)
    v = pol.variance_terms(mc.theta0()[None])[0]
    assert np.allclose(v, 0.49)
    custom = _mountaincar(sigma=0.3)
    assert custom.policy().sigma == 0.3 and custom.describe()["theta_length"] == 3


def test_describe_and_wrong_length_hint(mo_gym, capsys):
    from mopg.cli import main

    assert main(["describe", "gym:mo-mountaincarcontinuous-v0"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert info["theta_length"] == 4 and info["n_features"] == 3 and info["objectives"] == 2
    assert "Box" in info["observation_space"] and info["returns"] == "sum"
    assert main(["evaluate", "gym:mo-mountaincarcontinuous-v0", "--theta", "0,0",
                 "--episodes", "2"]) == 2  # fmt: skip
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "takes 4" in err and "mopg describe" in err
    assert main(["evaluate", "lqg2", "--theta", "-0.5,-0.5", "--episodes", "2",
                 "--deterministic"]) == 2  # fmt: skip
    assert "gym:ENV_ID domains only" in capsys.readouterr().err
    assert main(["evaluate", "gym:deep-sea-treasure-v0", "--theta", "0", "--episodes", "2"]) == 2
    assert "mopg describe" in capsys.readouterr().err


def test_evaluate_deterministic_counts_real_steps(mo_gym, capsys):
    from mopg.cli import main

    args = ["evaluate", "gym:mo-mountaincarcontinuous-v0", "--theta", "0,0,3", "--episodes", "4",
            "--set", "variance=fixed", "--deterministic"]  # fmt: skip
    assert main(args) == 0
    out = json.loads(capsys.readouterr().out)
    seeds = np.random.default_rng(0).integers(0, 2**31 - 1, size=4)

    def act(obs):
        return np.array([np.clip(3.0 * obs[1] / 0.07, -1, 1)], dtype=np.float32)

    R, steps = _plain_loop("mo-mountaincarcontinuous-v0", seeds, act)
    assert out["samples"] == steps and np.allclose(out["J"], R.mean(0), atol=1e-4)


def _run(domain, algorithm, sets, seed=1):
    from mopg.experiments.configs import apply_sets, default_config
    from mopg.experiments.runner import run_config

    config = default_config(domain, algorithm, seed=seed)
    return run_config(apply_sets(config, sets))


@pytest.mark.parametrize("algorithm", ["ra", "pfa", "pmga"])
def test_algorithms_run_on_gym_domains(mo_gym, algorithm, tmp_path):
    sets = {
        "ra": ["directions=2", "max_iter=3"],
        "pfa": ["max_opt_iter=2", "max_corr_iter=1", "max_points=4"],
        "pmga": ["iterations=2", "vertex_iters=2", "n_points=2"],
    }[algorithm]
    domain = "gym:water-reservoir-v0"
    out = _run(domain, algorithm, [*sets, "episodes=4", "domain.horizon=10", "eval_episodes=2"])
    s = out.summary
    assert s["samples"] > 0 and s["solutions"] >= 1 and s["hypervolume_kind"] == "normalised_box"
    assert s["ref_point"] == [-25.0, -110.0]  # the antiutopia (sums of 10 steps)
    assert s["sparsity"] >= 0 and s["expected_utility"] is not None
    if algorithm == "pmga":
        V = np.asarray(s["domain_state"]["vertex_theta"])
        assert V.shape == (2, 2) and s["setup_samples"] > 0
    from mopg.experiments.runner import reevaluate_run, write_run

    path = write_run(tmp_path / "run", out)
    again = reevaluate_run(path, episodes=2, seed=1)  # the run's own evaluation, repeated
    assert np.allclose(again["J"], out.result.J)


def test_budget_in_environment_steps(mo_gym):
    out = _run("gym:mo-mountaincarcontinuous-v0", "ra",
               ["directions=1", "max_iter=50", "episodes=4", "max_steps=20000",
                "eval_episodes=2"])  # fmt: skip
    s = out.summary
    one_call = 2 * 4 * 999  # 2 chains x 4 episodes x the horizon
    # a hard cap: the estimate that could pass it is not run, and no more than one is left
    assert 20_000 - one_call < s["samples"] <= 20_000
    assert s["domain_state"]["budget_exhausted"] is True


@pytest.mark.parametrize("algorithm", ["ra", "pfa"])
def test_natural_gradients_run_out_of_budget_cleanly(mo_gym, algorithm):
    """Action exploration with natural gradients: once the budget is spent the estimates are
    zero and their Fisher matrix the identity (it was all zeros, and the run stopped with
    "the Fisher information is singular"), so the run ends with what it learned."""
    extra = {"ra": ["directions=1", "max_iter=50"],
             "pfa": ["max_opt_iter=3", "max_corr_iter=1", "max_points=10"]}[algorithm]  # fmt: skip
    out = _run("gym:mo-mountaincarcontinuous-v0", algorithm,
               [*extra, "gradient=natural", "episodes=4", "max_steps=30000",
                "eval_episodes=2"])  # fmt: skip
    s = out.summary
    assert s["domain_state"]["budget_exhausted"] is True and 0 < s["samples"] <= 30_000
    assert np.all(np.isfinite(out.result.theta)) and len(out.result.theta) >= 1


def test_cannot_move_is_flagged(mo_gym, capsys):
    out = _run("gym:mo-mountaincarcontinuous-v0", "ra",
               ["domain.variance=fixed", "directions=1", "max_iter=2", "episodes=4",
                "eval_episodes=2", "tol=0.05"])  # fmt: skip
    flags = out.summary["cannot_move"]
    assert "zero_gradients" in flags and "converged_at_start" in flags
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("mopg: warning:") and "cannot move" in err[0]


def test_hypervolume_from_a_reference_point_alone():
    from mopg import metrics

    F = np.array([[1.0, 3.0], [2.0, 2.0], [3.0, 1.0], [0.5, 0.5]])
    assert metrics.hypervolume_ref(F, [0.0, 0.0]) == pytest.approx(6.0)  # 3 + 2 + 1 (stairs)
    assert metrics.hypervolume_ref(F, [2.5, 0.0]) == pytest.approx(0.5)
    assert metrics.hypervolume_ref(F, [5.0, 5.0]) == 0.0
    assert metrics.sparsity(F[:3]) == pytest.approx((1 + 1 + 1 + 1) / 2)
    W = np.array([[1.0, 0.0], [0.5, 0.5], [0.0, 1.0]])
    assert metrics.expected_utility(F, W) == pytest.approx((3 + 2 + 3) / 3)


@pytest.mark.parametrize("algorithm", ["ra", "pfa"])
def test_parameter_exploration_on_gym(mo_gym, algorithm, tmp_path):
    """PGPE on a gym domain: deterministic controllers of the fixed-variance policy (``θ`` has
    only the mean weights), the step budget holds, and the run's evaluation is the mean action
    of the learned means, repeated exactly by ``mopg evaluate RUN_DIR``."""
    from mopg.experiments.runner import reevaluate_run, write_run

    sets = {"ra": ["directions=1", "max_iter=50"],
            "pfa": ["max_opt_iter=20", "max_corr_iter=1", "max_points=3"]}[algorithm]  # fmt: skip
    out = _run("gym:mo-mountaincarcontinuous-v0", algorithm,
               ["exploration=parameter", *sets, "episodes=4", "max_steps=30000",
                "eval_episodes=2"])  # fmt: skip
    s = out.summary
    assert out.result.theta.shape[1] == 3  # [1, position, velocity] -> one force, no variance
    assert s["exploration"] == "parameter" and len(s["hyper_sigma"]) == len(out.result.theta)
    one_call = 2 * 2 * 4 * 999  # at most 2 chains x 4 episodes (2 pairs) x the horizon
    assert 30_000 - one_call < s["samples"] <= 30_000
    assert s["domain_state"]["budget_exhausted"] is True
    path = write_run(tmp_path / "run", out)
    again = reevaluate_run(path, episodes=2, seed=s["seed"])
    assert np.array_equal(again["J"], out.result.J)


@pytest.mark.parametrize("sets", [
    ("max_corr_iter=1", "max_steps=40000"),
    # the budget spent within a correction: the next generation keeps nothing (a gym domain's
    # archive coordinates then met an empty array and the run failed)
    ("max_corr_iter=2", "max_steps=30000", "domain.obs_norm=running"),
])  # fmt: skip
def test_pfa_stops_when_its_step_budget_is_spent(mo_gym, sets):
    """Once the budget is spent every gradient is zero, so a child is its parent: PFA ends the
    walk there instead of returning copies up to ``max_points`` (it returned 20 rows, 7 / 5 of
    them distinct, on these runs before)."""
    out = _run("gym:mo-mountaincarcontinuous-v0", "pfa",
               ["exploration=parameter", "max_opt_iter=2", "max_points=20", "episodes=4",
                "eval_episodes=2", *sets])  # fmt: skip
    s, theta = out.summary, out.result.theta
    assert s["domain_state"]["budget_exhausted"] is True
    assert 1 < len(theta) < 20 and s["points_written"] == len(theta)
    assert len(np.unique(theta, axis=0)) == len(theta)  # no copies


def test_pmga_with_parameter_exploration_on_gym(mo_gym):
    """PMGA's gym manifold with ``exploration = parameter``: its vertices are found by the
    run's parameter-space estimates over the controllers' mean weights (no variance weight),
    ``vertex_iters`` unit steps of ``vertex_alpha`` from zero, charged to the run's setup."""
    out = _run("gym:mo-mountaincarcontinuous-v0", "pmga",
               ["exploration=parameter", "learn_param_sigma=false", "indicator=weighted_sum",
                "p_U=0,0", "p_AU=-200,-200", "iterations=2", "vertex_iters=3",
                "vertex_alpha=0.2", "n_points=2", "episodes=4", "eval_episodes=2",
                "front_points=7"], seed=1)  # fmt: skip
    # (seed 1: both vertices move; where no episode ends early the time objective has no
    # gradient and its vertex stays at zero, as on seeds 0 and 3-5)
    s = out.summary
    assert len(out.result.theta) == 7 and s["points_written"] == 7  # the front asked for
    V = np.asarray(s["domain_state"]["vertex_theta"])
    assert V.shape == (2, 3)  # [1, position, velocity] -> one force, per objective
    norms = np.linalg.norm(V, axis=1)
    assert np.all(norms > 0) and np.all(norms <= 3 * 0.2 + 1e-12)
    assert not np.allclose(V[0], V[1])  # each vertex follows its own objective
    assert out.result.theta.shape[1] == 3 and s["exploration"] == "parameter"
    assert 0 < s["setup_samples"] < s["samples"]


def test_pmga_vertex_search_draws_from_the_run_seed_unless_vertex_seed_is_set(mo_gym):
    """The vertex search is part of the run: two seeds search from different random streams
    (they once shared stream 0, so every seed of a cell had the same vertices); a
    ``vertex_seed`` set shares the vertices across seeds, and the default is that seed."""
    sets = ["exploration=parameter", "learn_param_sigma=false", "indicator=weighted_sum",
            "p_U=0,0", "p_AU=-200,-200", "iterations=1", "vertex_iters=3", "vertex_alpha=0.2",
            "n_points=2", "episodes=4", "eval_episodes=1", "front_points=2"]  # fmt: skip

    def vertices(seed, extra=()):
        out = _run("gym:mo-mountaincarcontinuous-v0", "pmga", [*sets, *extra], seed=seed)
        used = 7 if extra else seed
        assert out.summary["vertex_seed"] == used  # the stream is recorded with the run
        return np.asarray(out.summary["domain_state"]["vertex_theta"])

    v1, v2 = vertices(1), vertices(2)
    assert not np.allclose(v1, v2)
    assert np.array_equal(vertices(1, ["vertex_seed=7"]), vertices(2, ["vertex_seed=7"]))
    assert not np.allclose(vertices(1, ["vertex_seed=7"]), v1)


def test_pmga_vertex_weights(mo_gym):
    """``vertex_weights``: the identity gives the default vertices bit for bit; a row of
    weights moves its vertex along that weighted sum's estimated gradient from the same draws
    (the search's stream does not depend on the weights), so a row that repeats objective 1
    gives vertex 1 again at policy 2; a wrong number of rows is refused before the search
    steps an environment; the option at its default leaves a run's cache key as it was."""
    import dataclasses

    from mopg.experiments import manifolds
    from mopg.experiments.configs import default_config, from_dict
    from mopg.experiments.tables.cache import config_key

    sets = ["exploration=parameter", "learn_param_sigma=false", "indicator=weighted_sum",
            "p_U=0,0", "p_AU=-200,-200", "iterations=1", "vertex_iters=3", "vertex_alpha=0.2",
            "n_points=2", "episodes=4", "eval_episodes=1", "front_points=2"]  # fmt: skip

    def vertices(extra=()):
        out = _run("gym:mo-mountaincarcontinuous-v0", "pmga", [*sets, *extra], seed=1)
        return np.asarray(out.summary["domain_state"]["vertex_theta"])

    default = vertices()
    assert np.array_equal(vertices(["vertex_weights=[[1,0],[0,1]]"]), default)
    first = vertices(["vertex_weights=[[1,0],[1,0]]"])
    assert np.array_equal(first[0], default[0]) and not np.allclose(first[1], default[1])
    mixed = vertices(["vertex_weights=[[1,0],[0.5,0.5]]"])
    assert np.array_equal(mixed[0], default[0])
    assert not np.allclose(mixed[1], default[1]) and not np.allclose(mixed[1], first[1])
    assert np.all(np.linalg.norm(mixed, axis=1) <= 3 * 0.2 + 1e-12)  # 3 unit steps of 0.2
    run = from_dict(default_config("gym:mo-mountaincarcontinuous-v0", "pmga", seed=5))
    one_row = dataclasses.replace(run.params, vertex_seed=5, vertex_weights=((1.0, 0.0),))
    with pytest.raises(ValueError, match="one row per vertex"):
        manifolds.find_vertices(run.domain, one_row)
    run.domain.close()
    config = default_config("gym:mo-mountaincarcontinuous-v0", "pmga", seed=5)
    assert config["algorithm"]["vertex_weights"] is None
    before = {**config, "algorithm": {k: v for k, v in config["algorithm"].items()
                                      if k != "vertex_weights"}}  # fmt: skip
    assert config_key(config) == config_key(before)
    weighted = {**config, "algorithm": {**config["algorithm"], "vertex_weights": [[1, 0], [0, 1]]}}
    assert config_key(weighted) != config_key(config)


def test_pmga_vertex_search_has_a_stream_of_its_own(mo_gym, monkeypatch):
    """The vertex search's generator is ``[vertex_seed, 3]``: not the learning's (``seed``),
    the evaluation's (``[seed, 1]``) or the protocol's episode seeds (``[seed, 2]``); a search
    without a ``vertex_seed`` is refused before it steps an environment."""
    from mopg.experiments import manifolds
    from mopg.experiments.configs import default_config, from_dict

    seen = []
    real = np.random.default_rng

    def spy(seed=None):
        seen.append(seed)
        return real(seed)

    monkeypatch.setattr(manifolds.np.random, "default_rng", spy)
    _run("gym:mo-mountaincarcontinuous-v0", "pmga",
         ["exploration=parameter", "learn_param_sigma=false", "indicator=weighted_sum",
          "p_U=0,0", "p_AU=-200,-200", "iterations=1", "vertex_iters=1", "n_points=2",
          "episodes=4", "eval_episodes=1", "front_points=2"], seed=5)  # fmt: skip
    assert [5, 3] in seen  # (np.random is global: every generator of the run is seen)
    monkeypatch.undo()
    run = from_dict(default_config("gym:mo-mountaincarcontinuous-v0", "pmga", seed=5))
    with pytest.raises(ValueError, match="vertex_seed"):
        manifolds.find_vertices(run.domain, run.params)
    run.domain.close()


def test_pmga_front_points_below_two_are_refused_before_learning(mo_gym, tmp_path, capsys):
    from mopg.cli import main

    code = main(["run", "gym:mo-mountaincarcontinuous-v0", "pmga", "--set", "front_points=1",
                 "p_U=0,0", "p_AU=-200,-200", "--out", str(tmp_path / "r")])  # fmt: skip
    err = capsys.readouterr().err.strip().splitlines()
    assert code != 0 and err == ["mopg: error: a front needs at least 2 points, got 1"]
    assert not (tmp_path / "r").exists()


def test_parameter_exploration_budget_stops_with_a_defined_fisher(mo_gym):
    """Once the budget is spent the parameter-space oracle returns zero gradients and, for
    natural steps, the hyper-policy's Fisher (not a singular zero matrix)."""
    from mopg.domains.gym import Budget, GymPGPEOracle, make_gym_domain
    from mopg.pgpe import HyperPolicy

    dom = make_gym_domain("gym:mo-mountaincarcontinuous-v0")
    try:
        pol = dom.policy(variance="fixed")
        hyper = HyperPolicy(pol.d_mean, sigma=0.5)
        one_call = 2 * 2 * 2 * dom.horizon  # 2 rows x 2 pairs x 2 episodes x the horizon
        oracle = GymPGPEOracle(dom, pol, hyper, pairs=2, horizon=dom.horizon, fisher=True,
                               budget=Budget(max_steps=one_call + 1))  # fmt: skip
        xi = np.tile(hyper.xi0(np.zeros(3)), (2, 1))
        first = oracle(xi, rng=np.random.default_rng(0))
        assert 0 < first.samples <= one_call and not oracle.budget.affords(one_call)
        spent = oracle(xi, rng=np.random.default_rng(1))
        assert spent.samples == 0 and not spent.DJ.any()
        assert np.array_equal(spent.F, hyper.fisher(xi))
    finally:
        dom.close()


def test_archived_controllers_keep_their_actions_when_the_statistics_move(mo_gym):
    """RA's archive on a gym domain with running observation normalisation: a controller frozen
    on the raw observations under one set of statistics and thawed under later ones acts as it
    did when it was kept (exactly, away from the ±10σ clip); identity features are untouched."""
    from mopg.domains.gym import make_gym_domain

    rng = np.random.default_rng(3)
    dom = make_gym_domain("gym:mo-mountaincarcontinuous-v0", obs_norm="running")
    try:
        m, f = 1, 3  # one force; features [1, position, velocity]
        theta = rng.normal(size=(4, f * m))
        s = np.column_stack([rng.uniform(-1.2, 0.6, 50), rng.uniform(-0.07, 0.07, 50)])

        def actions(th):  # a = M φ(s), M[a, j] = θ[j·m + a]
            return np.einsum("nj,pja->pna", dom.phi(s), th.reshape(len(th), f, m))

        dom._norm.record(s[:20] * 0.5 + 0.1)  # first statistics
        dom._norm.fold()
        before = actions(theta)
        raw = dom.raw_controllers(theta)
        np.testing.assert_allclose(dom.raw_controllers(raw, inverse=True), theta, atol=1e-12)
        dom._norm.record(s * 2.0 - 0.3)  # the statistics move on
        dom._norm.fold()
        assert not np.allclose(actions(theta), before)  # the same θ is another controller now
        np.testing.assert_allclose(actions(dom.raw_controllers(raw, inverse=True)), before,
                                   rtol=1e-10, atol=1e-10)  # fmt: skip
    finally:
        dom.close()
    plain = make_gym_domain("gym:mo-mountaincarcontinuous-v0", obs_norm="running",
                            features="identity")  # fmt: skip
    try:
        th = rng.normal(size=(2, 2))
        assert np.array_equal(plain.raw_controllers(th), th)
    finally:
        plain.close()


def test_the_evaluation_does_not_depend_on_how_many_iterates_the_archive_keeps(mo_gym):
    """The algorithm's final ``J`` estimate of every returned policy must not feed the running
    observation statistics the evaluation then uses: with and without an archive, the chains'
    ends and the frozen statistics are the same, and so are the ends' returns by the protocol
    (its episodes are seeded alike for every policy)."""
    base = ["exploration=parameter", "directions=1", "max_iter=6", "episodes=4",
            "eval_episodes=2", "domain.obs_norm=running", "learn_param_sigma=false",
            "morl_eval=true"]  # fmt: skip
    plain = _run("gym:mo-mountaincarcontinuous-v0", "ra", base)
    kept = _run("gym:mo-mountaincarcontinuous-v0", "ra", [*base, "archive_every=1"])
    assert len(kept.result.theta) > len(plain.result.theta) == 2
    np.testing.assert_array_equal(kept.result.theta[:2], plain.result.theta)
    a, b = plain.summary["domain_state"], kept.summary["domain_state"]
    assert a["obs_count"] == b["obs_count"] and a["obs_mean"] == b["obs_mean"]
    ends = np.asarray(kept.summary["morl_eval"]["J"])[:2]
    np.testing.assert_array_equal(ends, plain.summary["morl_eval"]["J"])


def test_a_budget_below_one_estimate_is_refused_in_one_line(mo_gym, tmp_path, capsys):
    from mopg.cli import main

    code = main(["run", "gym:mo-mountaincarcontinuous-v0", "ra", "--set", "max_steps=100",
                 "directions=1", "episodes=4", "--out", str(tmp_path / "r")])  # fmt: skip
    err = capsys.readouterr().err.strip().splitlines()
    assert code != 0 and len(err) == 1
    assert err[0].startswith("mopg: error: max_steps=100 is below one estimate of up to 7,992")
    assert not (tmp_path / "r").exists()


def test_an_environments_deprecation_warning_is_shown_once_per_process(monkeypatch):
    """A run makes many environments of one id (Gymnasium notes that the v4 bodies are out of
    date on every construction): the note is shown on the first, not hundreds of times; another
    id shows its own, and any other warning is not hidden."""
    import types
    import warnings

    from mopg.domains.gym import envs

    monkeypatch.setattr(envs, "_WARNED", set())

    def make(env_id, **kwargs):
        warnings.warn(f"The environment {env_id} is out of date.", DeprecationWarning, 2)
        warnings.warn(f"{env_id}: a deprecated keyword", DeprecationWarning, 2)
        return env_id

    fake = types.SimpleNamespace(make=make)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        made = [envs._make_env(None, fake, env_id, {}) for env_id in ("a-v4",) * 5 + ("b-v4",)]
    assert made == ["a-v4"] * 5 + ["b-v4"]
    shown = [str(w.message) for w in caught if issubclass(w.category, DeprecationWarning)]
    assert [m for m in shown if "out of date" in m] == [
        "The environment a-v4 is out of date.",
        "The environment b-v4 is out of date.",
    ]
    # any other deprecation warning is shown on every construction
    assert [m for m in shown if "keyword" in m] == ["a-v4: a deprecated keyword"] * 5 + [
        "b-v4: a deprecated keyword"
    ]


_MUJOCO_SCRIPT = """
import sys
import mujoco
import gymnasium, mo_gymnasium
from mopg.domains.gym import envs
make = (lambda e: envs._make_env(gymnasium, mo_gymnasium, e, {})) if sys.argv[1] == "mopg" \\
    else mo_gymnasium.make
for _ in range(3):
    make("mo-halfcheetah-v5")
config = mujoco.MjLogConfig.get()
print("after:", config.logto_file, config.logto_console)
"""


def test_mujoco_compiler_warnings_once_and_no_log_file(tmp_path):
    """MuJoCo's default log handler prints each compiler warning (on every half-cheetah:
    settotalmass is deprecated in MuJoCo 4) and appends it to MUJOCO_LOG.TXT in the working
    directory; an environment mopg makes prints it on the id's first construction in a process
    only, writes no file, and leaves MuJoCo's log configuration as it found it."""
    mujoco = pytest.importorskip("mujoco")
    pytest.importorskip("mo_gymnasium")
    if not hasattr(mujoco, "MjLogConfig"):
        pytest.skip("MuJoCo < 3.10 has no log configuration")
    import subprocess

    def run(maker: str) -> str:
        where = tmp_path / maker
        where.mkdir()
        done = subprocess.run([sys.executable, "-W", "ignore", "-c", _MUJOCO_SCRIPT, maker],
                              cwd=where, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                              text=True, check=True, timeout=300)  # fmt: skip
        return done.stdout

    plain = run("plain")
    compiler = plain.count("settotalmass")
    if compiler == 0:
        pytest.skip("this MuJoCo does not warn on the half-cheetah's model")
    assert compiler == 3 and (tmp_path / "plain" / "MUJOCO_LOG.TXT").exists()  # the baseline
    ours = run("mopg")
    assert ours.count("settotalmass") == 1, ours
    assert not (tmp_path / "mopg" / "MUJOCO_LOG.TXT").exists()
    assert "after: True True" in ours  # the configuration restored
