"""MORL-Baselines' evaluation protocol (:mod:`mopg.domains.gym.evaluation`), ``mopg.load_policies``
and ``mopg evaluate RUN_DIR --protocol morl`` (issue 25, item 3).

* The protocol against a hand-stepped Gymnasium loop on ``mo-mountaincarcontinuous-v0``:
  discounted sums ``Σ_t 0.99^t r_t`` (the powers written out) and undiscounted sums, episodes
  ending where the environment ends them (a goal-reaching policy terminates, doing nothing is
  truncated at the time limit), 5 seeded episodes per policy; on ``mo-hopper-2d-v4`` (when
  MuJoCo imports) MORL-Baselines' reference point and a hopper that falls.
* The indicators on fixed fronts against values computed by hand (hypervolume by inclusion and
  exclusion, expected utility in closed form, cardinality after the non-dominated filter), and
  against MORL-Baselines' own functions (``morl_baselines.common``: ``performance_indicators``,
  ``weights``, ``pareto``) when those import; MORL-Baselines is not a dependency of mopg, so
  that comparison is skipped without it.
* A tiny mountain-car RA run (running observation normalisation, mean-action evaluation,
  ``morl_eval=true``, about a second): ``load_policies`` callables stepped by hand reproduce both
  its ``front.csv`` returns and its ``morl_eval`` block, and ``mopg evaluate RUN_DIR --protocol
  morl`` repeats the block; bad values are one-line errors naming the accepted ones.
"""

from __future__ import annotations

import json
import warnings

import numpy as np
import pytest

mo_gymnasium = pytest.importorskip("mo_gymnasium")
pytest.importorskip("pymoo")

from mopg.domains.gym import REF_POINTS, make_gym_domain  # noqa: E402
from mopg.domains.gym.evaluation import (  # noqa: E402
    episode_returns,
    equally_spaced_weights,
    front_indicators,
    morl_evaluate,
    morl_protocol,
)

MC = "mo-mountaincarcontinuous-v0"
GAMMA = 0.99


def _make(env_id: str = MC, **kwargs):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return mo_gymnasium.make(env_id, **kwargs)


def _pump(obs) -> np.ndarray:
    """Push along the velocity: reaches the goal (the episode terminates)."""
    return np.array([np.clip(40.0 * obs[1], -1.0, 1.0)], dtype=np.float32)


def _rest(obs) -> np.ndarray:
    """Do nothing: the episode runs to the time limit (truncated)."""
    return np.zeros(1, dtype=np.float32)


def _hand_episode(env, policy, seed: int, horizon: int | None = None):
    """One episode, every reward kept: (Σ γ^t r_t with γ^t as a power, Σ r_t, steps, ended)."""
    obs, _ = env.reset(seed=int(seed))
    rewards, terminated, truncated = [], False, False
    while not (terminated or truncated) and (horizon is None or len(rewards) < horizon):
        obs, r, terminated, truncated, _ = env.step(policy(obs))
        rewards.append(np.asarray(r, dtype=float))
    R = np.array(rewards)
    disc = sum(GAMMA**t * R[t] for t in range(len(R)))
    return disc, R.sum(0), len(R), ("terminated" if terminated else
                                    "truncated" if truncated else "horizon")  # fmt: skip


# ----------------------------------------------------------------------------- the episodes
def test_protocol_equals_a_hand_stepped_loop():
    env = _make(max_episode_steps=300)
    seeds = np.random.default_rng([7, 2]).integers(0, 2**31 - 1, size=5)
    hand = {name: [_hand_episode(env, pol, s) for s in seeds]
            for name, pol in (("pump", _pump), ("rest", _rest))}  # fmt: skip
    env.close()
    assert {e[3] for e in hand["pump"]} == {"terminated"} and max(e[2] for e in hand["pump"]) < 300
    assert {e[3] for e in hand["rest"]} == {"truncated"} and {e[2] for e in hand["rest"]} == {300}
    out = morl_protocol([_pump, _rest], lambda: _make(max_episode_steps=300), ref_point=None,
                        seed=7)  # fmt: skip
    assert out["episode_seeds"] == seeds.tolist() and out["episodes"] == 5 and out["gamma"] == GAMMA
    for i, name in enumerate(("pump", "rest")):
        disc = np.mean([e[0] for e in hand[name]], axis=0)
        sums = np.mean([e[1] for e in hand[name]], axis=0)
        assert np.allclose(out["J"][i], disc, rtol=1e-12, atol=1e-12)
        assert np.allclose(out["sum"]["J"][i], sums, rtol=1e-12, atol=1e-12)
    assert out["steps"] == sum(e[2] for e in hand["pump"] + hand["rest"])
    # doing nothing: time −1 a step for 300 steps, no fuel; the discount is γ^t from t = 0
    assert out["sum"]["J"][1] == [-300.0, 0.0]
    assert out["J"][1][0] == pytest.approx(-(1 - GAMMA**300) / (1 - GAMMA), rel=1e-12)
    assert out["J"][0][0] > out["J"][1][0]  # reaching the goal ends the time penalty
    assert out["hypervolume"] is None and out["cardinality"] == 2


def test_episode_ends_at_the_given_horizon_and_discounts_each_step():
    env = _make(max_episode_steps=300)
    disc, sums, steps = episode_returns(env, _rest, [3, 3], gamma=0.5, horizon=4)
    env.close()
    assert steps.tolist() == [4, 4]
    assert np.array_equal(sums, [[-4.0, 0.0]] * 2)
    assert np.array_equal(disc, [[-(1 + 0.5 + 0.25 + 0.125), 0.0]] * 2)


# ----------------------------------------------------------------------------- the indicators
STAIRS = np.array([[1.0, 3.0], [2.0, 2.0], [3.0, 1.0], [0.5, 0.5], [2.0, 2.0]])


def test_indicators_on_a_fixed_front_by_hand():
    W = np.array([[1.0, 0.0], [0.5, 0.5], [0.0, 1.0]])
    out = front_indicators(STAIRS, (0.0, 0.0), W)
    assert out["nondominated"] == [0, 1, 2] and out["cardinality"] == 3  # dominated, duplicate
    assert out["hypervolume"] == pytest.approx(3 + 2 + 1)  # the stairs' three columns
    assert out["eum"] == pytest.approx((3 + 2 + 3) / 3)
    assert front_indicators(STAIRS, (2.5, 0.0), W)["hypervolume"] == pytest.approx(0.5)
    assert front_indicators(STAIRS, (5.0, 5.0), W)["hypervolume"] == 0.0
    # with the protocol's weights: max_J wᵀJ = max(3 − 2 w1, 2, 1 + 2 w1) = 2 + |w1 − w2|
    W50 = equally_spaced_weights(2)
    expected = 2 + np.abs(W50[:, 0] - W50[:, 1]).mean()
    assert front_indicators(STAIRS, None, W50)["eum"] == pytest.approx(expected, rel=1e-12)
    # three objectives: three unit boxes of volume 2 over (−1, −1, −1), pairwise overlaps of 1,
    # a common part of 1: 3·2 − 3·1 + 1 = 4; utility of the best vertex max_i w_i
    E = np.eye(3)
    W3 = equally_spaced_weights(3)
    out3 = front_indicators(E, (-1.0, -1.0, -1.0), W3)
    assert out3["hypervolume"] == pytest.approx(4.0) and out3["cardinality"] == 3
    assert out3["eum"] == pytest.approx(W3.max(1).mean(), rel=1e-12)
    empty = front_indicators(np.zeros((0, 2)), (0.0, 0.0), W50)
    assert empty == {"hypervolume": 0.0, "eum": None, "cardinality": 0, "nondominated": []}


def test_equally_spaced_weights_are_pymoos_energy_directions():
    from pymoo.util.ref_dirs import get_reference_directions

    W = equally_spaced_weights(2)
    assert W.shape == (50, 2) and np.allclose(W.sum(1), 1.0, atol=1e-12) and W.min() >= 0
    assert np.array_equal(W, get_reference_directions("energy", 2, 50, seed=42))
    gaps = np.diff(np.sort(W[:, 0]))  # evenly spread, ends included
    assert np.sort(W[:, 0])[[0, -1]].tolist() == [0.0, 1.0]
    assert gaps.max() < 1.05 / 49 and gaps.min() > 0.95 / 49
    W3 = equally_spaced_weights(3)
    assert W3.shape == (50, 3) and {tuple(r) for r in W3[W3.max(1) == 1.0]} == {
        (1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0)}  # fmt: skip
    W[0] = 9.0  # a copy: the cached weights stay
    assert equally_spaced_weights(2)[0, 0] != 9.0
    with pytest.raises(ValueError, match="q >= 2"):
        equally_spaced_weights(1)
    # pymoo's directions start from the q vertices: fewer weights are refused, not a traceback
    for q, n in ((2, 1), (3, 2), (2, 0)):
        with pytest.raises(ValueError, match=f"integer >= q = {q}"):
            equally_spaced_weights(q, n)
    assert equally_spaced_weights(3, 3).shape == (3, 3)


@pytest.mark.parametrize("q", [2, 3])
def test_indicators_equal_morl_baselines(q):
    """The indicators on fixed random fronts equal MORL-Baselines' own functions."""
    pi = pytest.importorskip("morl_baselines.common.performance_indicators")
    mw = pytest.importorskip("morl_baselines.common.weights")
    pareto = pytest.importorskip("morl_baselines.common.pareto")
    rng = np.random.default_rng(q)
    F = np.round(rng.normal(0.0, 50.0, size=(40, q)), 1)  # rounding: ties and a duplicate
    F[7] = F[3]
    ref = np.full(q, -100.0)
    W = equally_spaced_weights(q)
    assert np.array_equal(W, np.array(mw.equally_spaced_weights(q, 50)))
    theirs = pareto.filter_pareto_dominated(F)
    ours = front_indicators(F, ref, W)
    assert {tuple(r) for r in theirs} == {tuple(r) for r in F[ours["nondominated"]]}
    assert ours["cardinality"] == pi.cardinality(list(theirs))
    assert ours["hypervolume"] == pytest.approx(pi.hypervolume(ref, list(theirs)), rel=1e-12)
    assert ours["eum"] == pytest.approx(
        pi.expected_utility(list(theirs), weights_set=mw.equally_spaced_weights(q, 50)), rel=1e-12
    )


# ----------------------------------------------------------------------------- a run
SEED = 3
RUN_SETS = ["directions=2", "episodes=4", "max_iter=2", "max_steps=6000", "eval_episodes=2",
            "eval_deterministic=true", "morl_eval=true", "domain.obs_norm=running",
            "domain.horizon=400", "theta0=[0,0,3,0]"]  # fmt: skip


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    from mopg.experiments.configs import apply_sets, default_config
    from mopg.experiments.runner import run_config, write_run

    config = apply_sets(default_config(f"gym:{MC}", "ra", seed=SEED), RUN_SETS)
    output = run_config(config)
    return write_run(tmp_path_factory.mktemp("morl") / "run", output)


def _summary(path):
    return json.loads((path / "result.json").read_text())


def test_load_policies_reproduce_the_runs_returns_by_hand(run_dir):
    import mopg
    from mopg.experiments.rundirs import load_run

    saved = load_run(run_dir)
    s = saved.summary
    assert s["domain_state"]["obs_count"] > 0  # running statistics: frozen with the run
    policies = mopg.load_policies(run_dir)
    assert len(policies) == len(saved.theta) >= 2
    assert policies[0].env_id == MC and policies[0].env_kwargs == {"max_episode_steps": 400}
    env = _make(MC, **policies[0].env_kwargs)
    # front.csv: 2 mean-action episodes per distinct policy, seeds from the stream [seed, 1]
    unique, inverse = np.unique(saved.theta, axis=0, return_inverse=True)
    seeds = np.random.default_rng([SEED, 1]).integers(0, 2**31 - 1, size=(len(unique), 2))
    ends = set()
    for i, policy in enumerate(policies):
        runs = [_hand_episode(env, policy, sd) for sd in seeds[np.ravel(inverse)[i]]]
        ends |= {e[3] for e in runs}
        assert np.allclose(np.mean([e[1] for e in runs], axis=0), saved.J[i], rtol=0, atol=1e-6)
    assert "terminated" in ends  # the pumping policies reach the goal
    # morl_eval: 5 episodes on its own seeds, discounted and summed
    block = s["morl_eval"]
    for i, policy in enumerate(policies):
        runs = [_hand_episode(env, policy, sd) for sd in block["episode_seeds"]]
        assert np.allclose(np.mean([e[0] for e in runs], axis=0), block["J"][i], atol=1e-9)
        assert np.allclose(np.mean([e[1] for e in runs], axis=0), block["sum"]["J"][i], atol=1e-9)
    env.close()
    a = policies[0](np.array([-0.5, 0.01], dtype=np.float32))
    assert a.shape == (1,) and a.dtype == np.float32 and -1.0 <= a[0] <= 1.0


def test_run_block_and_its_reference_points(run_dir):
    s = _summary(run_dir)
    block = s["morl_eval"]
    assert s["config"]["algorithm"]["morl_eval"] is True
    assert block["policy"] == "mean_action" and block["protocol"] == "morl-baselines"
    assert block["episodes"] == 5 and block["gamma"] == GAMMA and block["seed"] == SEED
    assert block["eum_weights"] == 50 and block["policies"] == len(block["J"])
    # no MORL-Baselines point for mountain car: the per-step antiutopia (−1, −1) over 400 steps
    assert block["ref_point_source"] == "antiutopia"
    assert block["sum"]["ref_point"] == [-400.0, -400.0]
    disc = sum(GAMMA**t for t in range(400))
    assert np.allclose(block["ref_point"], [-disc, -disc], rtol=1e-12)
    J = np.array(block["J"])
    assert block["cardinality"] == len(block["nondominated"]) >= 1
    assert block["eum"] == pytest.approx(
        (equally_spaced_weights(2) @ J[block["nondominated"]].T).max(1).mean()
    )


def test_evaluate_run_dir_with_the_protocol(run_dir, tmp_path, capsys):
    from mopg.cli import main

    out_file = tmp_path / "morl.json"
    assert main(["evaluate", str(run_dir), "--protocol", "morl", "--out", str(out_file)]) == 0
    printed = json.loads(capsys.readouterr().out)
    assert json.loads(out_file.read_text()) == printed
    saved = _summary(run_dir)["morl_eval"]
    for key, value in saved.items():  # the run's own block, repeated (its seed by default)
        if key != "wall_seconds":
            assert printed[key] == value, key
    assert printed["J_saved"] and printed["run"] == str(run_dir)
    assert main(["evaluate", str(run_dir), "--protocol", "morl", "--episodes", "2",
                 "--seed", "0"]) == 0  # fmt: skip
    other = json.loads(capsys.readouterr().out)
    assert other["episodes"] == 2 and other["seed"] == 0 and len(other["episode_seeds"]) == 2
    # the default protocol is unchanged: the run's own evaluation, seed 0
    assert main(["evaluate", str(run_dir)]) == 0
    mopg_out = json.loads(capsys.readouterr().out)
    assert mopg_out["seed"] == 0 and "hypervolume" not in mopg_out


def _one_error_line(capsys) -> str:
    captured = capsys.readouterr()
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("mopg: error: "), captured.err
    assert "Traceback" not in captured.err
    return lines[0]


def test_bad_values_are_one_line_errors(run_dir, tmp_path, capsys):
    from mopg.cli import main

    assert main(["evaluate", str(run_dir), "--protocol", "morll"]) == 2
    line = _one_error_line(capsys)
    assert "'mopg'" in line and "'morl'" in line
    assert main(["run", f"gym:{MC}", "ra", "--set", "morl_eval=maybe", "--show-config"]) == 2
    assert "expected true or false" in _one_error_line(capsys)
    assert main(["evaluate", str(run_dir), "--protocol", "morl", "--deterministic"]) == 2
    assert "mean actions" in _one_error_line(capsys)
    assert main(["evaluate", f"gym:{MC}", "--theta", "0,0,0,0", "--episodes", "2",
                 "--protocol", "morl"]) == 2  # fmt: skip
    assert "run directory" in _one_error_line(capsys)
    assert main(["evaluate", str(run_dir), "--out", str(tmp_path)]) == 2
    assert "is a directory" in _one_error_line(capsys)
    lqg = tmp_path / "lqg"
    assert main(["run", "lqg2", "ws", "--out", str(lqg)]) == 0
    capsys.readouterr()
    assert main(["evaluate", str(lqg), "--protocol", "morl"]) == 2
    assert "gym:ENV_ID" in _one_error_line(capsys)


def test_load_policies_refuses_what_is_not_a_gym_run(tmp_path, capsys):
    import mopg
    from mopg.cli import main

    with pytest.raises(ValueError, match="not a run directory") as excinfo:
        mopg.load_policies(tmp_path)
    assert "\n" not in str(excinfo.value)
    assert main(["run", "lqg2", "ws", "--out", str(tmp_path / "lqg")]) == 0
    with pytest.raises(ValueError, match="gym runs only") as excinfo:
        mopg.load_policies(tmp_path / "lqg")
    assert "\n" not in str(excinfo.value) and "lqg2" in str(excinfo.value)
    assert "load_policies" in mopg.__all__
    with pytest.raises(AttributeError):
        _ = mopg.no_such_name


def test_default_gym_runs_have_no_block():
    from mopg.experiments.configs import default_config

    config = default_config(f"gym:{MC}", "ra")
    assert config["algorithm"]["morl_eval"] is False


# ----------------------------------------------------------------------------- MuJoCo
def test_hopper_uses_morl_baselines_reference_point():
    pytest.importorskip("mujoco")
    assert REF_POINTS["mo-hopper-2d-v4"] == REF_POINTS["mo-hopper-2obj-v5"] == (-100.0, -100.0)
    dom = make_gym_domain("mo-hopper-2d-v4")
    try:
        assert dom.ref_point == (-100.0, -100.0)  # now also for mopg's own hypervolume_ref
        theta = np.zeros((1, dom.policy().d))
        block = morl_evaluate(dom, theta, seed=0)
    finally:
        dom.close()
    assert block["ref_point"] == [-100.0, -100.0] and block["ref_point_source"] == "morl-baselines"
    env = _make("mo-hopper-2d-v4")
    runs = [_hand_episode(env, lambda o: np.zeros(3, dtype=np.float32), sd)
            for sd in block["episode_seeds"]]  # fmt: skip
    env.close()
    assert {e[3] for e in runs} == {"terminated"} and max(e[2] for e in runs) < 1000  # it falls
    assert np.allclose(block["J"][0], np.mean([e[0] for e in runs], axis=0), atol=1e-9)
    assert np.allclose(block["sum"]["J"][0], np.mean([e[1] for e in runs], axis=0), atol=1e-9)
    J = np.array(block["J"][0])
    assert block["hypervolume"] == pytest.approx(np.prod(J + 100.0))  # one point's box


def test_the_cli_lists_the_runners_protocols():
    """cli.py keeps its own copy of the protocol names (its start-up does not import the
    runner): the two must agree."""
    from mopg import cli
    from mopg.experiments import runner

    assert cli.PROTOCOLS == runner.PROTOCOLS
