"""benchmarks/peers.py: MORL-Baselines' CAPQL and PGMORL scored by mopg's protocol (issue 25).

Without the ``peers`` extra: bad input is one line, exit status 2, nothing written (also a
missing morl-baselines, simulated), the run directory is one ``mopg plot`` reads, and the best
forward return is the MuJoCo table's. With it (``pytest.importorskip("morl_baselines")``): a
tiny CAPQL run on ``mo-mountaincarcontinuous-v0`` whose scores are mopg's protocol on the same
policies, and a ``--wall`` run through ``main``.
"""

from __future__ import annotations

import importlib.util
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("mo_gymnasium")
pytest.importorskip("pymoo")

PEERS = Path(__file__).resolve().parents[1] / "benchmarks" / "peers.py"
CHEAP = "mo-mountaincarcontinuous-v0"  # classic control: no MuJoCo, and CAPQL takes it


@pytest.fixture(scope="module")
def peers():
    """benchmarks/peers.py as a module (registered, as its dataclasses need)."""
    spec = importlib.util.spec_from_file_location("mopg_benchmarks_peers", PEERS)
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    spec.loader.exec_module(module)
    yield module
    sys.modules.pop(spec.name, None)


def _fails(peers, capsys, argv: list[str], *needles: str) -> str:
    code = peers.main(argv)
    err = capsys.readouterr().err
    assert code == 2
    lines = err.splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith("peers.py: error: ")
    for needle in needles:
        assert needle in lines[0], lines[0]
    return lines[0]


# ------------------------------------------------------------------ without the extra
def test_unknown_algo_from_the_command_line(tmp_path):
    out = tmp_path / "run"
    proc = subprocess.run(
        [sys.executable, str(PEERS), "--algo", "sac", "--env", CHEAP, "--steps", "10",
         "--out", str(out)],
        capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert proc.returncode == 2
    assert proc.stderr.count("\n") == 1 and "Traceback" not in proc.stderr
    assert "invalid choice" in proc.stderr and "capql" in proc.stderr and "pgmorl" in proc.stderr
    assert not out.exists()


@pytest.mark.parametrize(
    ("argv", "needles"),
    [
        (["--algo", "dqn", "--env", CHEAP, "--steps", "10"], ("invalid choice", "capql", "pgmorl")),
        (["--algo", "capql", "--env", "mo-no-such-env-v0", "--steps", "10"],
         ("unknown Gymnasium environment id 'mo-no-such-env-v0'",)),
        (["--algo", "capql", "--env", CHEAP], ("one of the arguments --steps --wall is required",)),
        (["--algo", "capql", "--env", CHEAP, "--steps", "10", "--wall", "5"],
         ("not allowed with argument",)),
        (["--algo", "capql", "--env", CHEAP, "--steps", "0"], ("--steps must be >= 1",)),
        (["--algo", "capql", "--env", CHEAP, "--wall", "nan"], ("positive finite",)),
        (["--algo", "capql", "--env", CHEAP, "--steps", "10", "--threads", "0"],
         ("--threads must be >= 1",)),
        (["--algo", "pgmorl", "--env", CHEAP, "--steps", "10"], ("multiple of 4",)),
        (["--algo", "pgmorl", "--env", CHEAP, "--steps", "8", "--front-weights", "3"],
         ("--front-weights applies to --algo capql only",)),
        (["--algo", "capql", "--env", CHEAP, "--steps", "10", "--front-weights", "1"],
         ("--front-weights must be at least the 2 objectives",)),
        (["--algo", "capql", "--env", "deep-sea-treasure-v0", "--steps", "10"],
         ("1-D continuous Box action space",)),
    ],
)  # fmt: skip
def test_bad_input_is_one_line_and_writes_nothing(peers, capsys, tmp_path, argv, needles):
    out = tmp_path / "run"
    _fails(peers, capsys, [*argv, "--out", str(out)], *needles)
    assert not out.exists()


def test_an_out_that_is_a_file_is_refused(peers, capsys, tmp_path):
    out = tmp_path / "file"
    out.write_text("x")
    _fails(peers, capsys, ["--algo", "capql", "--env", CHEAP, "--steps", "10", "--out", str(out)],
           "exists and is not a directory")  # fmt: skip
    assert out.read_text() == "x"


def test_missing_morl_baselines_is_one_line(peers, capsys, tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "morl_baselines", None)  # import fails, as when absent
    out = tmp_path / "run"
    _fails(peers, capsys, ["--algo", "capql", "--env", CHEAP, "--steps", "10", "--out", str(out)],
           "morl-baselines is not installed", "morl-baselines>=1.3,<1.4", "torch==2.13.0")  # fmt: skip
    assert not out.exists()


def test_the_run_directory_is_one_mopg_plot_reads(peers, tmp_path):
    from mopg.experiments.rundirs import load_run
    from mopg.plotting import plot_runs

    J = [[165.9, 137.2], [120.0, 150.5], [90.0, 90.0]]
    summary = {"method": "capql", "env": CHEAP, "seed": 3, "J": J, "domain": f"gym:{CHEAP}",
               "algorithm": "capql", "setting": "morl-baselines",
               "config": {"domain": {"name": f"gym:{CHEAP}"}, "algorithm": {"name": "capql"}}}  # fmt: skip
    out = peers.write_run(tmp_path / "run", summary)
    run = load_run(out)
    assert np.array_equal(run.J, np.array(J)) and run.theta.shape == (3, 0)
    assert run.label() == "CAPQL (morl-baselines, seed 3)"
    assert json.loads((out / "result.json").read_text())["J"] == J
    assert plot_runs([out], out=tmp_path / "front.png").stat().st_size > 0


def test_best_forward_return_is_the_mujoco_tables(peers):
    from mopg.experiments.tables.cells import Cell
    from mopg.experiments.tables.formatting import format_mujoco

    block = {"hypervolume": 1.0, "eum": 1.0, "cardinality": 2,
             "sum": {"J": [[900.25, 1.0], [1234.56, -5.0], [10.0, 10.0]]}}  # fmt: skip
    cell = Cell("c", "gym:x", "capql", "sampled", 1, {"hypervolume": "-"})
    row = format_mujoco([cell], [[{"morl_eval": block, "samples": 1, "wall_seconds": 1.0}]])
    best = row.splitlines()[-1].split("|")[7].strip()
    assert best == f"{peers.best_forward_return(block):,.1f}" == "1,234.6"
    assert peers.best_forward_return({}) is None


# ------------------------------------------------------------------ with the extra
def test_capql_smoke_scores_are_mopgs_protocol(peers, tmp_path):
    pytest.importorskip("morl_baselines")
    pytest.importorskip("torch")
    from mopg.domains.gym import morl_protocol

    out = tmp_path / "run"
    req, domain = peers.check_request(["--algo", "capql", "--env", CHEAP, "--seed", "1",
                                       "--steps", "300", "--front-weights", "2",
                                       "--out", str(out)])  # fmt: skip
    try:
        run = peers.run_peer(req, domain)
        s = run.summary
        assert (s["method"], s["env"], s["seed"], s["env_steps"]) == ("capql", CHEAP, 1, 300)
        assert s["stopped_by"] == "steps" and s["policies"] == len(run.policies) == 2
        for key in (
            "train_wall_seconds",
            "eval_wall_seconds",
            "hypervolume",
            "eum",
            "cardinality",
            "best_forward_return",
            "front",
            "weights",
        ):
            assert s[key] is not None, key
        assert s["versions"]["morl_baselines"].startswith("1.3")
        assert s["versions"]["torch"].startswith("2.13.0")
        # the same policies through mopg's protocol, as morl_evaluate calls it
        ref, _ = domain.protocol_ref_point(0.99)
        sum_ref, _ = domain.protocol_ref_point(None)
        again = morl_protocol(run.policies, domain.make_env, ref_point=ref, sum_ref_point=sum_ref,
                              seed=1, horizon=domain.horizon)  # fmt: skip
    finally:
        domain.close()
    assert again["J"] == s["J"] and again["sum"]["J"] == s["sum_J"]
    for key in ("hypervolume", "eum", "cardinality"):
        assert again[key] == s[key], key
    assert s["front"] == [s["J"][i] for i in again["nondominated"]]
    assert s["best_forward_return"] == max(row[0] for row in again["sum"]["J"])
    peers.write_run(out, s)
    saved = json.loads((out / "result.json").read_text())
    assert saved["hypervolume"] == s["hypervolume"] and saved["env_steps"] == 300
    rows = (out / "front.csv").read_text().splitlines()
    assert rows[0] == "J1,J2" and len(rows) == 3


def test_capql_wall_budget_through_main(peers, tmp_path, capsys):
    pytest.importorskip("morl_baselines")
    pytest.importorskip("torch")
    out = tmp_path / "run"
    code = peers.main(["--algo", "capql", "--env", CHEAP, "--wall", "1.5", "--front-weights",
                       "2", "--out", str(out)])  # fmt: skip
    assert code == 0, capsys.readouterr().err
    s = json.loads((out / "result.json").read_text())
    assert s["stopped_by"] == "wall" and s["budget"] == {"steps": None, "wall_seconds": 1.5}
    assert s["env_steps"] > 0 and s["train_loop_seconds"] >= 1.5
    assert s["threads"] == 1 and s["policies"] == 2
