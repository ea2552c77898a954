"""Tests of the ``mopg`` command line (``mopg.cli``): evaluate, run, and its error contract.

Most calls are in-process (``mopg.cli.main([...])`` with ``capsys``); two run the installed
``mopg`` console script in a subprocess to check the real exit status and stderr. Every ``run`` writes
into ``tmp_path`` (the working directory is moved there too, so the default ``runs/`` directory
never lands in the repository).
"""

from __future__ import annotations

import csv
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from mopg.cli import main
from mopg.domains.lqg import LQG

J_HALF = -185.806  # docs/methods.md §1: J(K = -0.5 I) for 2 objectives, both components
RESULT_KEYS = {
    "domain",
    "algorithm",
    "setting",
    "seed",
    "loss",
    "hypervolume",
    "iterations",
    "samples",
    "solutions",
    "wall_seconds",
    "config",
}


@pytest.fixture(autouse=True)
def _clean_env(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    monkeypatch.delenv("MOPG_DEBUG", raising=False)
    monkeypatch.chdir(tmp_path)


def cli(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, str, str]:
    """Run ``mopg argv`` in-process; ``(exit status, stdout, stderr)``."""
    rc = main(list(argv))
    out, err = capsys.readouterr()
    return rc, out, err


def evaluate(capsys: pytest.CaptureFixture[str], *argv: str) -> dict:
    """``mopg evaluate argv``: must succeed silently on stderr with one JSON object on stdout."""
    rc, out, err = cli(capsys, "evaluate", *argv)
    assert rc == 0, err
    assert err == ""
    lines = out.splitlines()
    assert len(lines) == 1, out
    obj = json.loads(lines[0])
    assert isinstance(obj, dict)
    return obj


def assert_one_line_error(rc: int, out: str, err: str) -> str:
    assert rc == 2
    assert out == ""
    assert err.startswith("mopg: error: ")
    assert err.endswith("\n") and err.count("\n") == 1, repr(err)
    assert "Traceback" not in err
    return err


def read_front(path: Path) -> tuple[list[str], np.ndarray]:
    with open(path, newline="") as fh:
        rows = list(csv.reader(fh))
    return rows[0], np.array(rows[1:], dtype=float)


def read_result(path: Path) -> dict:
    return json.loads(path.read_text(encoding="utf-8"))


# --------------------------------------------------------------------------------- evaluate


@pytest.mark.parametrize(
    "theta_args",
    [
        ["--theta", "-0.5,-0.5"],
        ["--theta=-0.5,-0.5"],
        ["--theta", "-0.5,0,0,-0.5"],
        ["--theta=-0.5,0,0,-0.5"],
        ["--theta", " -0.5 , -0.5 "],
    ],
    ids=["diag-space", "diag-equals", "full-space", "full-equals", "diag-padded"],
)
def test_evaluate_exact_check_value(capsys, theta_args):
    obj = evaluate(capsys, "lqg2", *theta_args, "--exact")
    assert obj["domain"] == "lqg2"
    assert obj["setting"] == "exact"
    assert obj["structure"] == ("diagonal" if len(obj["theta"]) == 2 else "full")
    np.testing.assert_allclose(obj["J"], [J_HALF, J_HALF], atol=1e-3)
    assert "DJ" not in obj and "HJ" not in obj and "J_se" not in obj


def test_evaluate_exact_single_objective_optimum(capsys):
    # docs/methods.md §1: optimum of objective 1, k = (-0.89908, -0.24025), J = (-152.369, -306.503)
    obj = evaluate(capsys, "lqg2", "--theta", "-0.89908,-0.24025", "--exact")
    np.testing.assert_allclose(obj["J"], [-152.369, -306.503], atol=5e-3)


def test_evaluate_exact_lqg3_diagonal(capsys):
    obj = evaluate(capsys, "lqg3", "--theta", "-0.5,-0.5,-0.5", "--exact")
    assert obj["structure"] == "diagonal"
    expected = LQG(3).exact(np.full((1, 3), -0.5), "diagonal", order=0)[0][0]
    np.testing.assert_allclose(obj["J"], expected, rtol=1e-12)
    # docs/methods.md §1: optimum of objective 1 for 3 objectives
    obj = evaluate(capsys, "lqg3", "--theta", "-0.89908,-0.24025,-0.24025", "--exact")
    np.testing.assert_allclose(obj["J"], [-195.838, -349.972, -349.972], atol=5e-3)


def test_evaluate_exact_lqg3_full(capsys):
    k = -0.5 * np.eye(3)
    obj = evaluate(capsys, "lqg3", "--theta", ",".join(map(str, k.ravel(order="F"))), "--exact")
    assert obj["structure"] == "full"
    diag = evaluate(capsys, "lqg3", "--theta", "-0.5,-0.5,-0.5", "--exact")
    np.testing.assert_allclose(obj["J"], diag["J"], rtol=1e-10)


def test_evaluate_exact_grad_diagonal(capsys):
    obj = evaluate(capsys, "lqg2", "--theta", "-0.5,-0.5", "--exact", "--grad")
    J, DJ, HJ = LQG(2).exact(np.array([[-0.5, -0.5]]), "diagonal", order=2)
    np.testing.assert_allclose(obj["J"], J[0], rtol=1e-12)
    assert np.shape(obj["DJ"]) == (2, 2)
    assert np.shape(obj["HJ"]) == (2, 2, 2)
    np.testing.assert_allclose(obj["DJ"], DJ[0], rtol=1e-12)
    np.testing.assert_allclose(obj["HJ"], HJ[0], rtol=1e-12)


def test_evaluate_exact_grad_full_matches_diagonal(capsys):
    full = evaluate(capsys, "lqg2", "--theta", "-0.5,0,0,-0.5", "--exact", "--grad")
    diag = evaluate(capsys, "lqg2", "--theta", "-0.5,-0.5", "--exact", "--grad")
    assert np.shape(full["DJ"]) == (2, 4)
    assert np.shape(full["HJ"]) == (2, 4, 4)
    DJf, HJf = np.array(full["DJ"]), np.array(full["HJ"])
    on_diag = [0, 3]  # column-major vec(K): K[0,0] -> 0, K[1,1] -> 3
    np.testing.assert_allclose(DJf[:, on_diag], diag["DJ"], rtol=1e-9)
    np.testing.assert_allclose(HJf[:, on_diag][:, :, on_diag], diag["HJ"], rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(HJf, HJf.transpose(0, 2, 1), atol=1e-9)


SAMPLED = ("lqg2", "--theta", "-0.5,-0.5", "--episodes", "2000", "--seed", "3")


def test_evaluate_sampled_reproducible_and_unbiased(capsys):
    rc1, out1, err1 = cli(capsys, "evaluate", *SAMPLED)
    rc2, out2, err2 = cli(capsys, "evaluate", *SAMPLED)
    assert rc1 == rc2 == 0 and err1 == err2 == ""
    assert out1 == out2
    obj = json.loads(out1)
    assert obj["setting"] == "sampled"
    assert obj["episodes"] == 2000 and obj["seed"] == 3 and obj["horizon"] == 50
    assert obj["samples"] == 2000 * 50
    J, se = np.array(obj["J"]), np.array(obj["J_se"])
    assert J.shape == se.shape == (2,)
    assert np.all(se > 0) and np.all(se < 2.0)
    theta = np.array([[-0.5, -0.5]])
    dom = LQG(2)
    J_inf = dom.exact(theta, "diagonal", order=0)[0][0]
    J_50 = dom.finite_horizon(theta, "diagonal", horizon=50)[0]
    bias = np.abs(J_inf - J_50)
    assert np.all(bias < 0.05 * np.abs(J_inf))  # truncation at H = 50 is small
    assert np.all(np.abs(J - J_inf) <= 4.0 * se + bias), (J, se, J_inf, bias)
    assert np.all(np.abs(J - J_50) <= 4.0 * se), (J, se, J_50)


def test_evaluate_sampled_seed_horizon_and_grad(capsys):
    base = evaluate(capsys, *SAMPLED)
    other = evaluate(capsys, "lqg2", "--theta", "-0.5,-0.5", "--episodes", "2000", "--seed", "4")
    assert other["J"] != base["J"]
    short = evaluate(capsys, *SAMPLED, "--horizon", "5")
    assert short["horizon"] == 5 and short["samples"] == 2000 * 5
    J_5 = LQG(2).finite_horizon(np.array([[-0.5, -0.5]]), "diagonal", horizon=5)[0]
    assert np.all(np.abs(np.array(short["J"]) - J_5) <= 4.0 * np.array(short["J_se"]))
    grad = evaluate(capsys, *SAMPLED, "--grad")
    assert grad["J"] == base["J"]  # same seed, same returns with or without scores
    assert np.shape(grad["DJ"]) == (2, 2)
    assert "HJ" not in grad
    DJ = LQG(2).exact(np.array([[-0.5, -0.5]]), "diagonal", order=1)[1][0]
    np.testing.assert_allclose(grad["DJ"], DJ, rtol=0.1)


# --------------------------------------------------------------------------------- bad input


BAD_INPUT = [
    (["evaluate", "lqgx", "--theta", "1", "--exact"], ["unknown domain", "lqg2"]),
    (["evaluate", "lqg1", "--theta", "1", "--exact"], ["unknown domain", "Q >= 2"]),
    (["run", "nodomain", "ws"], ["unknown domain", "lqg2"]),
    (["evaluate", "lqg2", "--theta", "-0.5,-0.5,-0.5", "--exact"], ["3 values", "2", "4"]),
    (["evaluate", "lqg3", "--theta", "-0.5,-0.5", "--exact"], ["takes 3", "9"]),
    (["evaluate", "lqg2", "--theta", "nan,-0.5", "--exact"], ["non-finite"]),
    (["evaluate", "lqg2", "--theta", "-0.5,inf", "--exact"], ["non-finite"]),
    (["evaluate", "lqg2", "--theta", "a,b", "--exact"], ["malformed", "comma-separated"]),
    (["evaluate", "lqg2", "--theta", "-0.5;-0.5", "--exact"], ["malformed", "comma-separated"]),
    (["evaluate", "lqg2", "--theta", "-0.5,,-0.5", "--exact"], ["malformed"]),
    (["evaluate", "lqg2", "--theta", "1,1", "--exact"], ["unstable", "1/sqrt(gamma)"]),
    (["evaluate", "lqg2", "--theta", "1,0,0,1", "--exact"], ["unstable"]),
    (["evaluate", "lqg2", "--theta", "-0.5,-0.5"], ["--exact", "--episodes"]),
    (["evaluate", "lqg2", "--exact"], ["--theta"]),
    (["evaluate", "lqg2", "--theta", "-0.5,-0.5", "--episodes", "0"], ["positive integer"]),
    (["evaluate", "lqg2", "--theta", "-0.5,-0.5", "--exact", "--seed", "-1"], ["non-negative"]),
    (["run", "lqg2", "nosuchalgo"], ["unknown algorithm", "ws"]),
    (["run", "lqg2", "ws", "--set", "nosuchkey=1"], ["unknown config key", "divisions"]),
    (["run", "lqg2", "ws", "--set", "divisions=abc"], ["malformed", "divisions", "int"]),
    (["run", "lqg2", "ws", "--set", "divisions"], ["key=value"]),
    (["run", "lqg2", "ws", "--set", "gamma=nan"], ["malformed", "gamma", "a number"]),
    (["run", "lqg2", "ws", "--setting", "sampled"], ["--setting", "exact"]),
    (["run", "lqg2", "ws", "--setting", "bogus"], ["unknown setting", "exact", "sampled"]),
    (["run", "lqg2", "ws", "--seed", "x"], ["non-negative integer"]),
    (["run", "dam2", "sdp", "--set", "s0_low=-5"], ["0 <= s0_low <= s0_high", "-5.0"]),
    ([], ["COMMAND"]),
    (["frobnicate"], ["evaluate", "run"]),
    # issue 14: budgets, divergence and values that used to slip through
    (["evaluate", "lqg2", "--theta", "-0.5,-0.5", "--episodes", "1000000000000"],
     ["--episodes 1000000000000", "needs at least", "TiB", "memory"]),
    (["evaluate", "lqg2", "--theta", "1e308,-0.5", "--episodes", "10"], ["unstable LQG gain"]),
    (["run", "lqg2", "ra", "--setting", "sampled", "--set", "episodes=1000000000000"],
     ["episodes=1000000000000", "needs at least", "memory"]),
    (["run", "lqg2", "ra", "--setting", "sampled", "--set", "theta0=5,0,0,5"],
     ["unstable LQG gain", "spectral radius"]),
    (["run", "lqg2", "pmga", "--set", 'p_U={"a":1}'], ["p_U", "a list of numbers"]),
    (["run", "lqg2", "ra", "--set", "max_iter=-1"], ["max_iter", ">= 1"]),
    (["run", "lqg2", "ra", "--set", "alpha=-0_5"], ["malformed", "-0_5", "alpha"]),
    (["reproduce", "table1", "--address", "auto"], ["--address", "--backend ray"]),
]  # fmt: skip


@pytest.mark.parametrize(
    ("argv", "needles"), BAD_INPUT, ids=[" ".join(a) or "<no arguments>" for a, _ in BAD_INPUT]
)
def test_bad_input_one_line_exit_2(capsys, tmp_path, argv, needles):
    out_dir = tmp_path / "out"
    if argv[:1] == ["run"]:
        argv = [*argv, "--out", str(out_dir)]
    rc, out, err = cli(capsys, *argv)
    err = assert_one_line_error(rc, out, err)
    for needle in needles:
        assert needle in err, (needle, err)
    assert not out_dir.exists()
    assert not (tmp_path / "runs").exists()


def test_bad_config_files(capsys, tmp_path):
    out_dir = tmp_path / "out"
    missing = tmp_path / "missing.json"
    rc, out, err = cli(capsys, "run", "lqg2", "ws", "--config", str(missing), "--out", str(out_dir))
    err = assert_one_line_error(rc, out, err)
    assert "cannot read config file" in err and "missing.json" in err

    bad_json = tmp_path / "bad.json"
    bad_json.write_text('{"algorithm": {"divisions": 5,,}}\n', encoding="utf-8")
    rc, out, err = cli(
        capsys, "run", "lqg2", "ws", "--config", str(bad_json), "--out", str(out_dir)
    )
    err = assert_one_line_error(rc, out, err)
    assert "not valid JSON" in err and "bad.json" in err

    bad_toml = tmp_path / "bad.toml"
    bad_toml.write_text("[algorithm\ndivisions = \n", encoding="utf-8")
    rc, out, err = cli(
        capsys, "run", "lqg2", "ws", "--config", str(bad_toml), "--out", str(out_dir)
    )
    assert "not valid TOML" in assert_one_line_error(rc, out, err)

    not_mapping = tmp_path / "list.json"
    not_mapping.write_text("[1, 2]\n", encoding="utf-8")
    rc, out, err = cli(capsys, "run", "lqg2", "ws", "--config", str(not_mapping))
    assert "mapping" in assert_one_line_error(rc, out, err)

    bad_key = tmp_path / "key.json"
    bad_key.write_text('{"algorithm": {"nosuch": 1}}\n', encoding="utf-8")
    rc, out, err = cli(capsys, "run", "lqg2", "ws", "--config", str(bad_key))
    assert "algorithm.divisions" in assert_one_line_error(rc, out, err)

    bad_type = tmp_path / "type.toml"
    bad_type.write_text('[algorithm]\ndivisions = "ten"\n', encoding="utf-8")
    rc, out, err = cli(
        capsys, "run", "lqg2", "ws", "--config", str(bad_type), "--out", str(out_dir)
    )
    assert "expected an integer" in assert_one_line_error(rc, out, err)

    assert not out_dir.exists()
    assert not (tmp_path / "runs").exists()


def test_config_file_non_finite_and_dict_values(capsys, tmp_path):
    cases = [
        ("inf.json", '{"algorithm": {"alpha": Infinity}}', ["alpha", "finite"]),
        ("nan.json", '{"algorithm": {"alpha": NaN}}', ["alpha", "finite"]),
        ("inf.toml", "[algorithm]\nalpha = inf\n", ["alpha", "finite"]),
        ("dict.json", '{"algorithm": {"theta0": {"a": 1}}}', ["theta0", "a list of numbers"]),
    ]
    for name, text, needles in cases:
        path = tmp_path / name
        path.write_text(text, encoding="utf-8")
        rc, out, err = cli(capsys, "run", "lqg2", "ra", "--config", str(path), "--out", "o")
        err = assert_one_line_error(rc, out, err)
        assert all(n in err for n in needles), (name, err)
    assert not (tmp_path / "o").exists()


def test_out_must_not_be_empty(capsys, tmp_path):
    for argv in (["run", "lqg2", "ws"], ["reproduce", "table1", "--only", "RA ex. 2"]):
        rc, out, err = cli(capsys, *argv, "--out", "")
        assert "--out must name a directory" in assert_one_line_error(rc, out, err)
    assert list(tmp_path.iterdir()) == []


def test_out_is_written_whole_and_never_mixes_two_runs(capsys, tmp_path):
    # issue 14 defect 3: a ws run into a PMGA run's directory left its manifold.json behind
    d = tmp_path / "D"
    assert cli(capsys, "run", "lqg2", "pmga", "--out", str(d))[0] == 0
    assert (d / "manifold.json").is_file()
    assert cli(capsys, "run", "lqg3", "ws", "--out", str(d))[0] == 0
    assert sorted(p.name for p in d.iterdir()) == ["MANIFEST.json", "front.csv", "result.json"]
    rc, out, err = cli(capsys, "query", str(d), "--t", "0.5")
    assert "holds no manifold.json" in assert_one_line_error(rc, out, err)
    # a directory holding anything else is never replaced
    other = tmp_path / "other"
    other.mkdir()
    (other / "notes.txt").write_text("mine\n")
    rc, out, err = cli(capsys, "run", "lqg2", "ws", "--out", str(other))
    assert "not a mopg run directory" in assert_one_line_error(rc, out, err)
    assert [p.name for p in other.iterdir()] == ["notes.txt"]
    assert [p for p in tmp_path.rglob("*.tmp")] == []


def test_query_on_a_bad_manifold(capsys, tmp_path):
    d = tmp_path / "E"
    d.mkdir()
    for text, needle in [("{}", "has no 'manifold'"), ("[]", "not a PMGA manifold record"),
                         ('{"manifold": {}, "rho": [], "config": {}}', "not a valid PMGA"),
                         ("{", "cannot read")]:  # fmt: skip
        (d / "manifold.json").write_text(text)
        rc, out, err = cli(capsys, "query", str(d), "--t", "0.5")
        assert needle in assert_one_line_error(rc, out, err), (text, err)


def test_query_refuses_a_manifold_json_that_is_not_the_runs(capsys, tmp_path):
    pmga, ws = tmp_path / "pmga", tmp_path / "ws"
    assert cli(capsys, "run", "lqg2", "pmga", "--out", str(pmga))[0] == 0
    assert cli(capsys, "run", "lqg2", "ws", "--out", str(ws))[0] == 0
    shutil.copy(pmga / "manifold.json", ws / "manifold.json")  # by hand, after the run
    rc, out, err = cli(capsys, "query", str(ws), "--t", "0.5")
    assert "does not belong to the run" in assert_one_line_error(rc, out, err)


def test_ctrl_c_prints_one_line_and_exits_130(capsys, tmp_path, monkeypatch):
    import mopg.experiments.runner as runner

    def interrupted(rc):
        raise KeyboardInterrupt

    monkeypatch.setattr(runner, "run", interrupted)
    rc, out, err = cli(capsys, "run", "lqg2", "ws", "--out", "o")
    assert rc == 130 and out == "" and err == "mopg: interrupted\n"
    assert list(tmp_path.iterdir()) == []


def test_reproduce_progress_lines_and_quiet(capsys, tmp_path):
    argv = ["reproduce", "table1", "--only", "RA ex. 2", "PFA ex. 2", "--workers", "1"]
    rc, out, err = cli(capsys, *argv, "--out", "r")
    assert rc == 0 and "| RA ex. 2-obj |" in out
    assert [line.split(":")[0] for line in err.splitlines()] == [
        "  done lqg2 ra exact seed 0", "  done lqg2 pfa exact seed 0"]  # fmt: skip
    rc, out, err = cli(capsys, *argv, "--out", "r")  # now cached
    assert rc == 0 and err == "  2 of 2 runs already in the cache\n"
    rc, out, err = cli(capsys, *argv, "--out", "r", "--quiet")
    assert rc == 0 and err == "" and "| PFA ex. 2-obj |" in out
    rc, again, err = cli(capsys, *argv, "--out", "r", "--fresh")  # made by this code: served
    assert rc == 0 and err == "  2 of 2 runs already in the cache\n" and again == out


def test_error_during_run_writes_nothing(capsys, tmp_path):
    # divisions=0 passes parsing and fails inside the algorithm: still one line, no directory
    out_dir = tmp_path / "deep" / "out"
    rc, out, err = cli(capsys, "run", "lqg2", "ws", "--set", "divisions=0", "--out", str(out_dir))
    assert "divisions" in assert_one_line_error(rc, out, err)
    assert not out_dir.exists()


def _console_script() -> str:
    exe = Path(sys.executable).with_name("mopg")
    if exe.exists():
        return str(exe)
    found = shutil.which("mopg")
    if found is None:
        pytest.skip("the mopg console script is not installed")
    return found


def _run_script(*argv: str, cwd: Path) -> subprocess.CompletedProcess[str]:
    env = {k: v for k, v in os.environ.items() if k != "MOPG_DEBUG"}
    return subprocess.run(
        [_console_script(), *argv],
        capture_output=True,
        text=True,
        timeout=60,
        cwd=cwd,
        env=env,
        check=False,
    )


def test_console_script_error_exit_status(tmp_path):
    proc = _run_script("evaluate", "lqg2", "--theta", "1,1", "--exact", cwd=tmp_path)
    assert proc.returncode == 2
    assert proc.stdout == ""
    assert proc.stderr.startswith("mopg: error: ")
    assert proc.stderr.count("\n") == 1 and proc.stderr.endswith("\n"), proc.stderr
    assert "Traceback" not in proc.stderr
    assert "unstable" in proc.stderr


def test_console_script_run_and_evaluate(tmp_path):
    proc = _run_script(
        "run", "lqg2", "ws", "--set", "divisions=20", "--out", str(tmp_path / "o"), cwd=tmp_path
    )
    assert proc.returncode == 0, proc.stderr
    assert proc.stderr == ""
    assert (tmp_path / "o" / "result.json").is_file() and (tmp_path / "o" / "front.csv").is_file()
    proc = _run_script("evaluate", "lqg2", "--theta", "-0.5,-0.5", "--exact", cwd=tmp_path)
    assert proc.returncode == 0 and proc.stderr == ""
    np.testing.assert_allclose(json.loads(proc.stdout)["J"], [J_HALF, J_HALF], atol=1e-3)


# --------------------------------------------------------------------------------- run


def test_run_lqg2_ws_writes_result_and_front(capsys, tmp_path):
    out_dir = tmp_path / "lqg2-ws"
    rc, out, err = cli(capsys, "run", "lqg2", "ws", "--out", str(out_dir))
    assert rc == 0 and err == ""
    assert len(out.splitlines()) == 1 and str(out_dir) in out
    assert sorted(p.name for p in out_dir.iterdir()) == [
        "MANIFEST.json",
        "front.csv",
        "result.json",
    ]

    res = read_result(out_dir / "result.json")
    assert RESULT_KEYS <= set(res)
    assert res["domain"] == "lqg2" and res["algorithm"] == "ws" and res["setting"] == "exact"
    assert res["seed"] == 0
    assert res["loss"] == 0
    assert res["solutions"] == 1001
    assert 0.0 < res["hypervolume"] <= 1.0
    assert res["iterations"] == 0 and res["samples"] == 0
    assert res["wall_seconds"] >= 0
    assert res["config"]["domain"]["name"] == "lqg2"
    assert res["config"]["algorithm"] == {"name": "ws", "divisions": 1000}

    header, rows = read_front(out_dir / "front.csv")
    assert header == ["J1", "J2", "theta1", "theta2"]
    assert rows.shape == (1001, 4)
    assert np.all(np.isfinite(rows))
    # the rows are the exact weighted-sum front, and J is the exact return of theta
    _, k, J = LQG(2).weighted_sum_front()
    np.testing.assert_allclose(rows[:, :2], J, rtol=1e-15)
    np.testing.assert_allclose(rows[:, 2:], k, rtol=1e-15)
    J_theta = LQG(2).exact(rows[:, 2:], "diagonal", order=0)[0]
    np.testing.assert_allclose(rows[:, :2], J_theta, rtol=1e-12)
    # the extreme points of docs/methods.md §1 are on the front
    np.testing.assert_allclose(rows[:, :2].max(axis=0), [-152.369, -152.369], atol=1e-3)


def test_run_lqg3_ws(capsys, tmp_path):
    out_dir = tmp_path / "lqg3"
    rc, _, err = cli(capsys, "run", "lqg3", "ws", "--out", str(out_dir))
    assert rc == 0 and err == ""
    res = read_result(out_dir / "result.json")
    assert res["loss"] == 0 and res["solutions"] == 5151
    header, rows = read_front(out_dir / "front.csv")
    assert header == ["J1", "J2", "J3", "theta1", "theta2", "theta3"]
    assert rows.shape == (5151, 6)
    np.testing.assert_allclose(rows[:, :3].max(axis=0), [-195.838] * 3, atol=1e-3)


def test_run_default_out_dir(capsys, tmp_path):
    rc, out, err = cli(capsys, "run", "lqg2", "ws", "--set", "divisions=4", "--seed", "7")
    assert err == "" and "lqg2-ws-exact-s7" in out
    assert rc == 0
    out_dir = tmp_path / "runs" / "lqg2-ws-exact-s7"
    assert (out_dir / "result.json").is_file() and (out_dir / "front.csv").is_file()
    assert read_result(out_dir / "result.json")["seed"] == 7


def test_show_config_prints_defaults_and_writes_nothing(capsys, tmp_path):
    out_dir = tmp_path / "never"
    rc, out, err = cli(capsys, "run", "lqg2", "ws", "--show-config", "--out", str(out_dir))
    assert rc == 0 and err == ""
    cfg = json.loads(out)
    assert cfg["setting"] == "exact" and cfg["seed"] == 0
    assert cfg["algorithm"] == {"name": "ws", "divisions": 1000}
    dom = LQG(2)
    assert cfg["domain"] == {
        "name": "lqg2",
        "xi": dom.xi,
        "gamma": dom.gamma,
        "s0_value": dom.s0_value,
        "sigma": dom.sigma,
        "horizon": dom.horizon,
    }
    assert list(tmp_path.iterdir()) == []
    # lqg3 default grid, and overrides are shown
    rc, out, _ = cli(
        capsys, "run", "lqg3", "ws", "--show-config", "--set", "gamma=0.8", "--seed", "2"
    )
    cfg = json.loads(out)
    assert cfg["algorithm"]["divisions"] == 100
    assert cfg["domain"]["gamma"] == 0.8 and cfg["seed"] == 2
    assert list(tmp_path.iterdir()) == []


def test_run_set_divisions(capsys, tmp_path):
    out_dir = tmp_path / "d10"
    rc, _, _ = cli(capsys, "run", "lqg2", "ws", "--set", "divisions=10", "--out", str(out_dir))
    assert rc == 0
    _, rows = read_front(out_dir / "front.csv")
    assert rows.shape == (11, 4)
    res = read_result(out_dir / "result.json")
    assert res["solutions"] == 11
    assert res["config"]["algorithm"]["divisions"] == 10
    assert res["loss"] >= 0  # a subset of the reference front: never better than it
    # the section-qualified spelling is the same override
    out2 = tmp_path / "d10b"
    rc, _, _ = cli(
        capsys, "run", "lqg2", "ws", "--set", "algorithm.divisions=10", "--out", str(out2)
    )
    assert rc == 0
    assert (out2 / "front.csv").read_text() == (out_dir / "front.csv").read_text()


def test_run_config_files(capsys, tmp_path):
    cfg_json = tmp_path / "cfg.json"
    cfg_json.write_text(json.dumps({"algorithm": {"divisions": 5}, "seed": 4}), encoding="utf-8")
    out_j = tmp_path / "from-json"
    rc, _, err = cli(capsys, "run", "lqg2", "ws", "--config", str(cfg_json), "--out", str(out_j))
    assert rc == 0, err
    res = read_result(out_j / "result.json")
    assert res["seed"] == 4 and res["config"]["algorithm"]["divisions"] == 5
    assert read_front(out_j / "front.csv")[1].shape == (6, 4)

    cfg_toml = tmp_path / "cfg.toml"
    cfg_toml.write_text(
        'setting = "exact"\n[domain]\nname = "lqg2"\nhorizon = 20\n[algorithm]\ndivisions = 7\n',
        encoding="utf-8",
    )
    out_t = tmp_path / "from-toml"
    rc, _, err = cli(capsys, "run", "lqg2", "ws", "--config", str(cfg_toml), "--out", str(out_t))
    assert rc == 0, err
    res = read_result(out_t / "result.json")
    assert res["config"]["domain"]["horizon"] == 20
    assert res["config"]["algorithm"]["divisions"] == 7
    assert read_front(out_t / "front.csv")[1].shape == (8, 4)

    # command-line overrides win over the file
    rc, out, _ = cli(
        capsys,
        "run",
        "lqg2",
        "ws",
        "--config",
        str(cfg_json),
        "--set",
        "divisions=9",
        "--show-config",
    )
    cfg = json.loads(out)
    assert cfg["algorithm"]["divisions"] == 9 and cfg["seed"] == 4
    rc, out, _ = cli(
        capsys, "run", "lqg2", "ws", "--config", str(cfg_json), "--seed", "1", "--show-config"
    )
    assert json.loads(out)["seed"] == 1


def test_config_file_naming_another_domain_is_refused(capsys, tmp_path):
    cfg = tmp_path / "other.json"
    cfg.write_text(json.dumps({"domain": {"name": "lqg3"}}), encoding="utf-8")
    rc, out, err = cli(capsys, "run", "lqg2", "ws", "--config", str(cfg))
    err = assert_one_line_error(rc, out, err)
    assert "lqg3" in err and "lqg2" in err


@pytest.mark.parametrize("argv", [["--help"], ["evaluate", "--help"], ["run", "--help"]])
def test_help_exits_0(capsys, argv):
    with pytest.raises(SystemExit) as exc:
        main(argv)
    assert exc.value.code == 0
    out, err = capsys.readouterr()
    assert out.startswith("usage: mopg") and err == ""


def test_version(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["--version"])
    assert exc.value.code == 0
    assert capsys.readouterr().out.startswith("mopg ")
