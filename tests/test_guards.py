"""Tests of ``mopg.experiments.guards``: sizes that cannot fit are refused before a run starts.

Through the command line (``mopg.cli.main([...])``, in-process): a weight or preference grid of
more than :data:`~mopg.experiments.guards.MAX_GRID_POINTS` points or more memory than the machine
has, and an episode batch that cannot fit, each give exit status 2, one line naming the key and
nothing written to ``--out``. Then the pieces: :func:`grid_points` (exact, of any size),
:func:`grid_bytes` and :func:`rollout_bytes` (lower bounds of what is really allocated) and
:func:`check_memory`.
"""

from __future__ import annotations

import math
import tracemalloc
from pathlib import Path

import numpy as np
import pytest

from mopg.cli import main
from mopg.experiments import guards
from mopg.experiments.configs import resolve
from mopg.experiments.guards import (
    MAX_GRID_POINTS,
    BudgetError,
    check_budget,
    check_memory,
    grid_bytes,
    grid_points,
    rollout_bytes,
)
from mopg.simplex import simplex_grid

GiB = 2**30


@pytest.fixture(autouse=True)
def _clean_env(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    monkeypatch.delenv("MOPG_DEBUG", raising=False)
    monkeypatch.chdir(tmp_path)  # the default runs/ directory never lands in the repository


def refused(capsys: pytest.CaptureFixture[str], tmp_path: Path, *argv: str) -> str:
    """``mopg run argv --out DIR``: exit 2, one ``mopg: error:`` line on stderr, nothing on
    stdout and nothing written (neither ``DIR`` nor ``runs/``); returns the line."""
    out_dir = tmp_path / "out"
    rc = main(["run", *argv, "--out", str(out_dir)])
    out, err = capsys.readouterr()
    assert rc == 2, err
    assert out == ""
    assert err.startswith("mopg: error: ") and err.count("\n") == 1, repr(err)
    assert "Traceback" not in err
    assert not out_dir.exists() and not (tmp_path / "runs").exists()
    return err.removeprefix("mopg: error: ").rstrip("\n")


# ------------------------------------------------------------------------------ grids, CLI
GRIDS = [
    # the example: about 10^27 points, which used to hang in simplex_grid
    (["lqg7", "ws", "--set", "divisions=100000"],
     "divisions=100000 makes a weight grid of 1.4e+27 points on lqg7 (at most 1e+07); "
     "use a smaller divisions"),
    (["lqg2", "ws", "--set", "divisions=10000000"],  # 10^7 + 1 points: one above the cap
     "divisions=10000000 makes a weight grid of 1.0e+07 points on lqg2 (at most 1e+07); "
     "use a smaller divisions"),
    (["lqg3", "ra", "--set", "directions=100000"],
     "directions=100000 makes a preference grid of 5.0e+09 points on lqg3 (at most 1e+07); "
     "use fewer directions"),
    (["lqg2", "ra", "--setting", "sampled", "--set", "directions=100000000"],
     "directions=100000000 makes a preference grid of 1.0e+08 points on lqg2"),
    (["dam2", "sdp", "--set", "divisions=100000000"],
     "divisions=100000000 makes a weight grid of 1.0e+08 points on dam2"),
    (["dam3", "fqi", "--set", "weight_divisions=10000"],
     "weight_divisions=10000 makes a weight grid of 5.0e+07 points on dam3 (at most 1e+07); "
     "use a smaller weight_divisions"),
    (["dam2", "mofqi", "--set", "weight_divisions=100000000"],
     "weight_divisions=100000000 makes a weight grid of 1.0e+08 points on dam2"),
    (["lqg2", "pfa", "--set", "correction=weighted", "divisions=100000000", "max_points=100000000"],
     "divisions=100000000 with max_points=100000000 makes a weighted walk of 1.0e+08 points on "
     "lqg2 (at most 1e+07); use a smaller divisions or max_points"),
    # beyond every float: the count is an exact integer, printed through its logarithm
    (["lqg3", "ws", "--set", f"divisions={10**300}"], "makes a weight grid of 5.0e+599 points"),
]  # fmt: skip


@pytest.mark.parametrize(("argv", "message"), GRIDS, ids=[" ".join(a) for a, _ in GRIDS])
def test_grids_beyond_the_cap_are_refused(capsys, tmp_path, argv, message):
    err = refused(capsys, tmp_path, *argv)
    assert message in err, err


def test_grids_beyond_memory_are_refused(capsys, tmp_path, monkeypatch):
    # under the cap, but every weight's evaluation (10,000 episodes) is held at once
    monkeypatch.setattr(guards, "memory_limit", lambda: 4 * GiB)
    err = refused(capsys, tmp_path, "dam3", "fqi", "--set", "weight_divisions=300")
    assert err.startswith("weight_divisions=300 makes a weight grid of 45451 points on dam3, "
                          "which needs at least "), err  # fmt: skip
    assert "more than this machine has (4.0 GiB); use a smaller weight_divisions" in err
    # SDP: the Q-values of every weight over (storage, candidates) in each sweep
    err = refused(capsys, tmp_path, "dam2", "sdp", "--set", "divisions=1000000",
                  "storage_nodes=1000", "release_nodes=1000")  # fmt: skip
    assert "divisions=1000000 makes a weight grid of 1000001 points on dam2" in err
    assert err.endswith("use a smaller divisions"), err
    # sampled RA estimates all its chains in one batch of episodes each
    err = refused(capsys, tmp_path, "lqg2", "ra", "--setting", "sampled", "--set",
                  "directions=1000000", "episodes=1000")  # fmt: skip
    assert "directions=1000000 makes a preference grid of 1000001 points on lqg2" in err
    assert err.endswith("use fewer directions"), err


# ------------------------------------------------------------------------------ episodes, CLI
EPISODES = [
    (["lqg2", "pfa", "--setting", "sampled", "--set", "episodes=1000000000000"],
     "a gradient estimate of episodes=1000000000000 needs at least", "use fewer episodes"),
    (["dam2", "ra", "--set", "eval_episodes=1000000000000"],
     "an evaluation of eval_episodes=1000000000000 needs at least", "use fewer episodes"),
    (["dam2", "sdp", "--set", "eval_episodes=1000000000000"],
     "an evaluation of eval_episodes=1000000000000 needs at least", "use fewer episodes"),
    # used to start, then fail with numpy's out-of-memory error (exit 1)
    (["lqg2", "ra", "--setting", "sampled", "--set", "algorithm.horizon=100000000000"],
     "a rollout of horizon=100000000000 needs at least 1.5 TiB", "use a shorter horizon"),
    (["dam2", "ra", "--set", "domain.horizon=100000000000"],
     "a rollout of domain.horizon=100000000000 needs at least", "use a shorter horizon"),
]  # fmt: skip


@pytest.mark.parametrize(
    ("argv", "start", "end"), EPISODES, ids=[" ".join(a) for a, _, _ in EPISODES]
)
def test_episode_batches_beyond_memory_are_refused(capsys, tmp_path, argv, start, end):
    err = refused(capsys, tmp_path, *argv)
    assert err.startswith(start), err
    assert "of memory, more than this machine has" in err and err.endswith(end), err


# ------------------------------------------------------------------------------ check_budget
def budget(domain: str, algorithm: str, *sets: str, setting: str | None = None) -> None:
    rc = resolve(domain, algorithm, setting=setting, sets=sets)
    try:
        check_budget(rc.domain, rc.params, rc.algorithm)
    finally:
        rc.domain.close()


@pytest.mark.parametrize(
    ("domain", "algorithm", "setting"),
    [("lqg2", "ws", None), ("lqg3", "ws", None), ("lqg5", "ws", None), ("lqg2", "ra", "exact"),
     ("lqg3", "ra", "sampled"), ("lqg2", "pfa", "sampled"), ("lqg3", "pmga", "exact"),
     ("dam2", "sdp", None), ("dam3", "sdp", None), ("dam3", "ra", None), ("dam2", "pfa", None),
     ("dam3", "fqi", None), ("dam3", "mofqi", None), ("dam2", "limit", None),
     ("dam3", "pmga", None)],
)  # fmt: skip
def test_defaults_pass(domain, algorithm, setting):
    budget(domain, algorithm, setting=setting)


def test_the_cap_is_inclusive_and_unused_grids_are_not_checked():
    assert grid_points(2, MAX_GRID_POINTS - 1) == MAX_GRID_POINTS
    budget("lqg2", "ws", f"divisions={MAX_GRID_POINTS - 1}")  # exactly at the cap: accepted
    with pytest.raises(BudgetError, match="at most 1e"):
        budget("lqg2", "ws", f"divisions={MAX_GRID_POINTS}")
    # the min-norm correction has no weights: its divisions generates nothing
    budget("lqg7", "pfa", "correction=pareto", "divisions=100000")
    # the weighted walk stops at max_points: a huge grid is never visited beyond it
    budget("lqg7", "pfa", "correction=weighted", "divisions=100000", "max_points=1000")


# ------------------------------------------------------------------------------ the pieces
def test_grid_points_is_the_size_of_simplex_grid_and_exact():
    for q, n in ((1, 5), (2, 1), (2, 1000), (3, 100), (4, 7), (7, 3)):
        assert grid_points(q, n) == len(simplex_grid(q, n))
    assert grid_points(7, 100_000) == math.comb(100_006, 6)  # about 1.4e27, no overflow
    huge = grid_points(3, 10**400)
    assert isinstance(huge, int) and huge == (10**400 + 2) * (10**400 + 1) // 2


def test_grid_bytes_is_a_lower_bound_of_simplex_grid():
    for q, n in ((2, 5000), (3, 100), (7, 6)):
        tracemalloc.start()
        try:
            simplex_grid(q, n)
            _, peak = tracemalloc.get_traced_memory()
        finally:
            tracemalloc.stop()
        need = grid_bytes(q, grid_points(q, n))
        assert need >= 8 * q * grid_points(q, n)  # at least the grid's own floats
        assert peak >= need, (q, n, peak, need)


def test_sdp_evaluation_block_is_the_solvers():
    from mopg.algorithms import sdp

    assert guards._SDP_EVAL_BLOCK == sdp.EVAL_BLOCK


def test_rollout_bytes_formula():
    base = 8 * 3 * 5 * 2 * (2 + 4)  # P × N episodes × (returns and states, scores)
    assert rollout_bytes(3, 5, n_obj=2, dim=4) == base
    assert rollout_bytes(3, 5, n_obj=2, dim=4, hessian=True) == base + 8 * 3 * 5 * 2 * 16
    assert rollout_bytes(3, 5, n_obj=2, dim=4, contributions=True) == base + 8 * 3 * 5 * 8
    assert rollout_bytes(10**9, 10**12, n_obj=2, dim=1) == 8 * 10**21 * 6  # Python integers


@pytest.mark.parametrize(
    ("estimator", "orders"),
    # G(PO)MDP's first-order kernel compiles in seconds: REINFORCE covers order 1
    [("gpomdp", (0, 2)), ("reinforce", (0, 1, 2))],
)
def test_rollout_bytes_is_a_lower_bound_of_a_sampled_estimate(estimator, orders):
    from mopg.domains.lqg import LQG
    from mopg.domains.lqg_oracle import lqg_policy
    from mopg.oracles import SampledOracle

    dom = LQG(q=2)
    oracle = SampledOracle(dom, lqg_policy(dom, "full"), episodes=2000, horizon=50,
                           estimator=estimator)  # fmt: skip
    theta = np.tile([-0.5, 0.0, 0.0, -0.5], (3, 1))
    for order in orders:
        oracle(theta, order=order, rng=np.random.default_rng(0))  # compiled, untraced
        tracemalloc.start()
        try:
            oracle(theta, order=order, rng=np.random.default_rng(0))
            _, peak = tracemalloc.get_traced_memory()
        finally:
            tracemalloc.stop()
        need = rollout_bytes(3, 2000, n_obj=2, dim=4, hessian=order >= 2)
        assert peak >= need, (order, peak, need)


def test_check_memory(monkeypatch):
    monkeypatch.setattr(guards, "memory_limit", lambda: GiB)
    check_memory(GiB, "exactly the memory")  # not more than the machine has: accepted
    with pytest.raises(BudgetError) as info:
        check_memory(GiB + 1, "an estimate of 3 policies × 10 episodes")
    msg = str(info.value)
    assert msg == ("an estimate of 3 policies × 10 episodes needs at least 1.0 GiB of memory, "
                   "more than this machine has (1.0 GiB); use fewer episodes")  # fmt: skip
    with pytest.raises(BudgetError, match=r"needs at least 4\.0 TiB .*; use fewer directions$"):
        check_memory(4 * 1024 * GiB, "a grid", hint="use fewer directions")
    with pytest.raises(BudgetError, match=r"needs at least 1\.0e\+300 PiB"):
        check_memory(10**300 * 2**50, "a grid")  # beyond every float: still one line
    assert isinstance(BudgetError("x"), ValueError)  # the CLI's one-line errors
    monkeypatch.setattr(guards, "memory_limit", lambda: None)  # unknown: nothing is refused
    check_memory(10**30, "anything")


def test_memory_limit_is_positive_or_unknown():
    limit = guards.memory_limit()
    assert limit is None or (isinstance(limit, int) and limit > 0)


def test_the_sdp_evaluation_block_is_the_solvers():
    """guards keeps a copy of the SDP's evaluation block (importing it would load scipy.sparse
    at every run's start): the two must agree."""
    from mopg.algorithms.sdp import EVAL_BLOCK
    from mopg.experiments import guards

    assert guards._SDP_EVAL_BLOCK == EVAL_BLOCK
