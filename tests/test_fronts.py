"""A PMGA front reloaded from disk gives the same θ and J for the same t as the run that wrote it."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from mopg.algorithms.pmga import front_nodes
from mopg.cli import main
from mopg.experiments.configs import default_config
from mopg.experiments.fronts import load_front
from mopg.experiments.runner import run_config, write_run


@pytest.fixture(scope="module", params=["lqg2", "lqg3"])
def saved(request: pytest.FixtureRequest, tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = run_config(default_config(request.param, "pmga", "exact"))
    return write_run(tmp_path_factory.mktemp(request.param), out)


def test_reloaded_front_reproduces_the_written_front(saved: Path) -> None:
    front = load_front(saved)
    rows = np.loadtxt(saved / "front.csv", delimiter=",", skiprows=1)
    q = front.b + 1
    t = front_nodes(front.b)
    np.testing.assert_array_equal(front.theta(t), rows[:, q:])
    np.testing.assert_array_equal(front.J(t), rows[:, :q])


def test_query_cli_matches_python(saved: Path, capsys: pytest.CaptureFixture[str]) -> None:
    front = load_front(saved)
    t = "0.25" if front.b == 1 else "0.2,0.3"
    assert main(["query", str(saved), "--t", t]) == 0
    out = json.loads(capsys.readouterr().out)
    point = np.array([[float(x) for x in t.split(",")]])
    np.testing.assert_array_equal(out["theta"], front.theta(point))
    np.testing.assert_array_equal(out["J"], front.J(point))


def test_query_bad_input(saved: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["query", str(saved), "--t", "1.5"]) == 2
    assert main(["query", str(tmp_path), "--t", "0.5"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 2 and all(line.startswith("mopg: error:") for line in err)
    assert "manifold.json" in err[1]
