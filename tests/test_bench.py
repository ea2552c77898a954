"""``mopg bench`` (mopg.bench): the command is registered, its sections produce the documented
keys, the per-episode LQG loop agrees with the batched rollout, and slopes are fitted right.
Sizes are tiny; the full ``mopg bench --quick`` run is marked slow."""

from __future__ import annotations

import json

import numpy as np
import pytest

from mopg import bench
from mopg.cli import build_parser


def test_cli_registers_bench():
    args = build_parser().parse_args(["bench", "--quick", "--json"])
    assert args.command == "bench" and args.quick and args.json


def test_slope_of_a_power_law():
    x = [1.0, 2.0, 4.0, 8.0]
    assert bench._slope(x, [3 * v**1.5 for v in x]) == pytest.approx(1.5)


def test_reservoir_section_has_the_headline_ratios():
    out = bench.bench_reservoir(True, episodes=200, repeats=1, gym_steps=200)
    assert out["episodes"] == 200 and out["horizon"] == 100
    for key in ("rng_floor", "evaluation", "rollout_sampling", "rollout_scores"):
        assert out["steps_per_s"][key] > 0
    assert 0 < out["reservoir_vs_rng_floor"] < 10
    if out["reservoir_vs_mogym"] is not None:  # MO-Gymnasium installed
        assert out["reservoir_vs_mogym"] > 1 and out["steps_per_s"]["mogym_loop"] > 0


def test_plain_loop_agrees_with_the_batched_rollout():
    from mopg.domains.lqg import LQG

    dom = LQG(q=2, horizon=20)
    theta = bench.lqg_policy_batch(dom, 2)
    R_l, G_l = bench.plain_loop(dom, "diagonal", theta, 300, 20, 1)
    R_b, G_b = bench.lqg_batched(dom, "diagonal", theta, 300, 20, 2)
    se = np.sqrt(R_l.var(1, ddof=1) / 300 + R_b.var(1, ddof=1) / 300)
    assert np.abs((R_l.mean(1) - R_b.mean(1)) / se).max() < 4
    exact = dom.finite_horizon(theta, "diagonal", horizon=20)
    assert np.abs((R_l.mean(1) - exact) / (R_l.std(1, ddof=1) / np.sqrt(300))).max() < 4
    assert G_l.shape == G_b.shape == (2, 300, 2)


def test_mujoco_section_reports_mujoco_vs_loop():
    out = bench.bench_mujoco(True, episodes=4, loop_steps=200, repeats=1, workers=2)
    if out["mujoco_vs_loop"] is None:  # MuJoCo not installed: a note instead
        assert "MuJoCo is not importable" in out["note"]
        return
    rate = out["steps_per_s"]
    assert out["env"] == "mo-hopper-2d-v4" and out["workers"] == 2
    assert min(rate["loop"], rate["rollout_serial"], rate["rollout_parallel"], rate["loops"]) > 0
    assert out["mujoco_vs_loop"] == pytest.approx(rate["rollout_parallel"] / rate["loop"])
    assert out["per_core_vs_loop"] == pytest.approx(out["mujoco_vs_loop"] / 2)
    assert out["loops_vs_loop"] == pytest.approx(rate["loops"] / rate["loop"])
    assert len(out["rounds"]["rollout_parallel"]) == 1
    r = {key: np.asarray(values) for key, values in out["rounds"].items()}
    pr = out["paired"]  # one round: the round's own ratios are the headline ones
    assert pr["mujoco_vs_loop"] == pytest.approx(out["mujoco_vs_loop"])
    assert pr["of_ceiling"] == pytest.approx(float(r["rollout_parallel"][0] / r["loops"][0]))
    assert pr["loop_spread"] == 1.0


def test_mujoco_paired_ratios_are_round_by_round_medians(monkeypatch):
    """The paired figures divide each round's rates by that round's loop (and loops), then take
    the median: a round where the whole machine was slow moves them less than the maxima."""
    pytest.importorskip("mujoco")
    pytest.importorskip("mo_gymnasium")
    # the warm-up's loop and two rollouts first, then three rounds (the second slow all through)
    loops = iter([1.0, 100.0, 50.0, 80.0])
    rollouts = iter([(1, 1.0), (1, 1.0), (90, 1.0), (180, 1.0), (45, 1.0), (90, 1.0), (72, 1.0),
                     (150, 1.0)])  # fmt: skip
    monkeypatch.setattr(bench, "run_gym_loop", lambda env, steps, seed: next(loops))
    monkeypatch.setattr(bench, "run_gym_rollout", lambda domain, n, seed: next(rollouts))
    monkeypatch.setattr(bench, "run_gym_loops", lambda env, steps, count, seed: 190.0)
    out = bench.bench_mujoco(False, episodes=2, loop_steps=10, repeats=3, workers=1)
    assert out["rounds"]["loop"] == [100.0, 50.0, 80.0]
    assert out["mujoco_vs_loop"] == pytest.approx(180 / 100)
    assert out["paired"]["mujoco_vs_loop"] == pytest.approx(np.median([1.8, 1.8, 150 / 80]))
    assert out["paired"]["of_ceiling"] == pytest.approx(np.median([180, 90, 150]) / 190)
    assert out["paired"]["loop_spread"] == pytest.approx(2.0)


def test_main_prints_one_json_object_and_a_report(monkeypatch, capsys):
    res = bench.bench_reservoir(True, episodes=100, repeats=1, gym_steps=100)
    scaling = {"base": {}}
    for name in ("q", "P", "N", "H"):
        scaling[name] = {"values": [1, 2], "seconds": [0.1, 0.2], "slope": 1.0}
    monkeypatch.setattr(bench, "bench_reservoir", lambda quick: res)
    monkeypatch.setattr(bench, "bench_lqg_sampling", lambda quick: {
        "policies": 1, "horizon": 5, "episodes_batched": 10, "episodes_loop": 2,
        "steps_per_s": {"batched": 10.0, "loop": 1.0}, "lqg_vs_loop": 10.0})  # fmt: skip
    monkeypatch.setattr(bench, "bench_exact", lambda quick: {
        "policies": 3, **{f"q{q}": {"J": 1.0, "DJ": 1.0, "HJ": 1.0} for q in (2, 3, 5)}})  # fmt: skip
    monkeypatch.setattr(bench, "bench_runs", lambda quick: {
        "table1_ra_exact_2obj": {"wall_seconds": 1.0, "loss": 1e-5, "iterations": 3},
        "pmga_exact_lqg3_seconds_per_iteration": 0.01,
        "pmga_sampled_lqg2_seconds_per_iteration": 0.01})  # fmt: skip
    monkeypatch.setattr(bench, "bench_scaling", lambda quick: scaling)
    mujoco = {"env": "mo-hopper-2d-v4", "episodes": 4, "workers": 2, "cpus": 2,
              "steps_per_s": {"loop": 10.0, "rollout_serial": 9.0, "rollout_parallel": 18.0,
                              "loops": 19.0},
              "mujoco_vs_loop": 1.8, "parallel_vs_serial": 2.0, "per_core_vs_loop": 0.9,
              "serial_vs_loop": 0.9, "loops_vs_loop": 1.9,
              "paired": {"mujoco_vs_loop": 1.75, "of_ceiling": 0.93, "loop_spread": 1.3}}  # fmt: skip
    monkeypatch.setattr(bench, "bench_mujoco", lambda quick: mujoco)
    assert bench.main(quick=True, as_json=True) == 0
    out = json.loads(capsys.readouterr().out)
    assert {"reservoir_vs_rng_floor", "reservoir_vs_mogym", "mujoco_vs_loop", "reservoir",
            "scaling", "mujoco"} <= set(out)  # fmt: skip
    assert out["reservoir_vs_rng_floor"] == res["reservoir_vs_rng_floor"]
    assert out["mujoco_vs_loop"] == 1.8
    assert bench.main(quick=True) == 0
    text = capsys.readouterr().out
    assert "of the floor" in text and "slope" in text and "Table I row" in text
    assert "1.80x the loop (mujoco_vs_loop)" in text and "the machine's ceiling" in text
    assert "round by round (medians): 1.75x the loop, 0.93 of the ceiling" in text
    note = "MuJoCo is not importable (no module named 'mujoco'; pip install 'mopg[mujoco]')"
    skipped = {"env": "mo-hopper-2d-v4", "mujoco_vs_loop": None, "note": note}
    monkeypatch.setattr(bench, "bench_mujoco", lambda quick: skipped)
    assert bench.main(quick=True, as_json=True) == 0
    assert json.loads(capsys.readouterr().out)["mujoco_vs_loop"] is None
    assert bench.main(quick=True) == 0
    assert "MuJoCo is not importable" in capsys.readouterr().out


@pytest.mark.slow
def test_quick_bench_end_to_end(capsys):
    from mopg.cli import main

    assert main(["bench", "--quick", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["quick"] and out["wall_seconds"] < 60
    assert out["scaling"]["N"]["slope"] > 0.3  # time grows with the episodes
