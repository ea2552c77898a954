"""A run measured, written and read back (:mod:`mopg.experiments.runner`, docs/methods.md §12).

* :func:`evaluate_front`: the LQG's own reference front has loss 0 and carries the reference's
  :func:`reference_key`; a dominated front has a positive loss; dominated points do not count;
* :func:`reference_key` is a fingerprint of the front (values, shape, weights), ``None`` without one;
* :func:`rescore` hands back an unchanged summary when the reference did not change, and
  measures the saved front again (``rescored_from``) when it did;
* :func:`run_config` → :func:`write_run`: ``result.json``, ``front.csv`` and ``MANIFEST.json``,
  whose summary holds the configuration given, bit for bit; a directory holding anything else is
  refused (:func:`replaceable_run_directory`); :func:`reevaluate_run` of an LQG run gives back
  the saved ``J`` exactly.

Only exact LQG runs (no compiled kernels): each runs in well under a second.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from mopg import metrics
from mopg.domains import LQG, DomainBase, Reservoir
from mopg.experiments import references
from mopg.experiments.configs import apply_sets, default_config
from mopg.experiments.rundirs import load_run
from mopg.experiments.runner import (
    RUN_FILES,
    cannot_move_flags,
    evaluate_front,
    reevaluate_run,
    reference_changed,
    reference_key,
    replaceable_run_directory,
    rescore,
    run_config,
    write_run,
)
from mopg.io import MANIFEST_FILE, OutputError, check_manifest
from mopg.results import Result

WS = ["divisions=10"]
RA = ["directions=4", "max_iter=15"]


@dataclass(frozen=True)
class NoReference(DomainBase):
    """A domain with a box but no reference front of its own."""

    name: str = field(default="noref", compare=False)
    n_obj = 2
    discount = 1.0
    averaged = False
    horizon = 1
    utopia = np.array([0.0, 0.0])
    antiutopia = np.array([-10.0, -10.0])

    def reset(self, n: int, rng: np.random.Generator) -> np.ndarray:
        return np.zeros((n, 1))

    def step(self, s: np.ndarray, a: np.ndarray, rng: np.random.Generator):
        return s, np.zeros((len(s), 2))


@pytest.fixture(scope="module")
def lqg2_reference() -> tuple[np.ndarray, np.ndarray]:
    return LQG(2).reference_front()


@pytest.fixture(scope="module")
def ra_run(tmp_path_factory) -> tuple[dict, Any, Path]:
    """A tiny exact RA run on lqg2, written: ``(config, output, directory)``."""
    config = apply_sets(default_config("lqg2", "ra", "exact", seed=3), RA)
    out = run_config(config)
    path = write_run(tmp_path_factory.mktemp("runs") / "ra", out)
    return config, out, path


# ------------------------------------------------------------------------------ evaluate_front
def test_the_reference_front_measured_against_itself_has_loss_zero(lqg2_reference) -> None:
    dom = LQG(2)
    w, Jref = lqg2_reference
    m = evaluate_front(dom, Jref)
    assert m["loss"] == 0.0 and m["igd"] == 0.0
    assert m["reference_key"] == reference_key((w, Jref)) is not None
    assert m["reference_points"] == len(Jref)
    assert m["solutions"] == len(metrics.nondominated(Jref))
    assert 0.0 < m["hypervolume"] <= 1.0 and m["hypervolume_kind"] == "normalised_box"
    assert m["utopia"] == dom.utopia.tolist() and m["antiutopia"] == dom.antiutopia.tolist()
    # dominated points added to a front are not solutions and change nothing
    more = evaluate_front(dom, np.vstack([Jref, Jref[::7] - 3.0]))
    for key in ("loss", "igd", "hypervolume", "solutions", "reference_key"):
        assert more[key] == m[key], key


def test_a_dominated_front_has_a_positive_loss(lqg2_reference) -> None:
    dom = LQG(2)
    _, Jref = lqg2_reference
    best = evaluate_front(dom, Jref)
    for shift in (0.5, 5.0):
        worse = evaluate_front(dom, Jref[::20] - shift)
        assert worse["loss"] > 0.0 and worse["igd"] > 0.0, shift
        assert worse["hypervolume"] < best["hypervolume"]
        assert worse["reference_key"] == best["reference_key"]  # the same reference
    # and the further from the front, the larger the loss
    assert evaluate_front(dom, Jref - 5.0)["loss"] > evaluate_front(dom, Jref - 0.5)["loss"]


def test_reference_key_is_a_fingerprint_of_the_front(lqg2_reference) -> None:
    w, J = lqg2_reference
    key = reference_key((w, J))
    assert isinstance(key, str) and len(key) == 16
    assert reference_key((w.copy(), J.copy())) == key  # the values, not the objects
    assert reference_key((w.tolist(), J.tolist())) == key  # nor their container
    one_ulp = J.copy()
    one_ulp[500, 1] = np.nextafter(one_ulp[500, 1], 0.0)
    assert reference_key((w, one_ulp)) != key
    assert reference_key((w[::-1], J)) != key  # the weights count
    assert reference_key((w, J[:-1])) != key
    flat = J.reshape(2, -1)  # the same bytes in another shape
    assert reference_key((w, flat)) != key
    assert reference_key(None) is None


def test_a_front_without_reference_has_no_key_and_no_loss() -> None:
    m = evaluate_front(NoReference(), np.array([[-1.0, -2.0], [-2.0, -1.0], [-3.0, -3.0]]))
    assert m["reference_key"] is None and m["loss"] is None and m["igd"] is None
    assert m["solutions"] == 2 and m["hypervolume"] > 0.0  # the box still measures it
    assert not reference_changed({"reference_key": "0123456789abcdef"}, NoReference())


# ------------------------------------------------------------------------------ rescore
def test_rescore_keeps_a_summary_measured_against_the_current_reference(ra_run) -> None:
    _, out, path = ra_run
    summary = json.loads((path / "result.json").read_text())
    assert summary["reference_key"] == reference_key(LQG(2).reference_front())
    assert not reference_changed(summary, LQG(2))
    assert rescore(summary, out.result.J) is summary
    assert rescore(summary, out.result.J, LQG(2)) is summary


def test_rescore_measures_again_against_a_changed_reference(ra_run, monkeypatch) -> None:
    path = ra_run[2]
    saved = load_run(path)
    summary = saved.summary
    w, J = LQG(2).reference_front()
    shifted = (w, J + 0.25)  # a better reference: every loss grows
    monkeypatch.setattr(LQG, "reference_front", lambda self: shifted)
    assert reference_changed(summary, LQG(2))
    for domain in (None, LQG(2)):  # the run's own domain, built from its config, or the given one
        got = rescore(summary, saved.J, domain)
        assert got is not summary and got["rescored_from"] == summary["reference_key"]
        assert got["reference_key"] == reference_key(shifted) != summary["reference_key"]
        front = metrics.nondominated(saved.J)
        assert got["loss"] == metrics.loss(front, shifted[1], w) > summary["loss"]
        assert got["igd"] == metrics.igd(front, shifted[1])
        for key in ("iterations", "samples", "config", "wall_seconds", "seed", "solutions"):
            assert got[key] == summary[key], key  # the run itself is unchanged
    assert "rescored_from" not in summary  # the summary given is not modified


def test_rescore_follows_the_reference_the_runner_measures_with() -> None:
    """A reservoir run's key is that of the bound (SDP) reference: when that reference
    changes, the run is stale. The SDP front is replaced by a small stand-in here."""
    dispatch = references.reference_front
    original = dispatch.dispatch(Reservoir)
    w = np.array([[1.0, 0.0], [0.5, 0.5], [0.0, 1.0]])
    front = np.array([[-0.5, -3.0], [-1.0, -1.0], [-3.0, -0.1]])
    dispatch.register(Reservoir, lambda domain: (w, front))
    try:
        dom = Reservoir(2)
        measured = evaluate_front(dom, front - 0.1)
        assert measured["reference_key"] == reference_key((w, front))
        stale = {**measured, "reference_key": reference_key((w, front + 1.0))}
        assert reference_changed(stale, dom)
    finally:
        dispatch.register(Reservoir, original)


# ------------------------------------------------------------------------------ run directories
@pytest.mark.parametrize(
    ("algorithm", "setting", "sets"), [("ws", "exact", WS), ("ra", "exact", RA)]
)
def test_run_config_writes_a_run_directory_that_holds_its_config(
    tmp_path: Path, algorithm: str, setting: str, sets: list[str]
) -> None:
    config = apply_sets(default_config("lqg2", algorithm, setting, seed=7), sets)
    out = run_config(config)
    assert out.config == config
    path = write_run(tmp_path / "run", out)
    assert sorted(p.name for p in path.iterdir()) == sorted(["result.json", "front.csv",
                                                             MANIFEST_FILE])  # fmt: skip
    summary = json.loads((path / "result.json").read_text(encoding="utf-8"))
    assert summary["config"] == config
    assert (summary["domain"], summary["algorithm"], summary["setting"], summary["seed"]) == (
        "lqg2", algorithm, setting, 7,
    )  # fmt: skip
    assert summary["loss"] == out.summary["loss"] and summary["samples"] == 0
    # the front is written exactly and the manifest holds the files as written
    saved = load_run(path)
    np.testing.assert_array_equal(saved.J, out.result.J)
    np.testing.assert_array_equal(saved.theta, out.result.theta)
    assert check_manifest(path, required=("result.json", "front.csv")) is None
    manifest = json.loads((path / MANIFEST_FILE).read_text())
    assert sorted(manifest["files"]) == ["front.csv", "result.json"]
    # the config a run keeps runs again to the same front
    again = run_config(summary["config"])
    np.testing.assert_array_equal(again.result.J, out.result.J)
    assert again.summary["loss"] == summary["loss"]


def test_a_run_directory_is_replaced_whole_with_its_plots(tmp_path: Path, ra_run) -> None:
    _, out, _ = ra_run
    path = write_run(tmp_path / "run", out)
    (path / "front.png").write_bytes(b"png")
    (path / ".run.old.tmp").write_text("left over")
    assert replaceable_run_directory(path) is None
    write_run(path, out)
    assert sorted(p.name for p in path.iterdir()) == sorted(["result.json", "front.csv",
                                                             MANIFEST_FILE])  # fmt: skip


@pytest.mark.parametrize("foreign", ["notes.txt", "front.csv.bak", "fronts.jpg", "data"])
def test_a_directory_holding_a_foreign_file_is_refused(tmp_path: Path, ra_run, foreign) -> None:
    _, out, _ = ra_run
    path = tmp_path / "mine"
    path.mkdir()
    assert replaceable_run_directory(path) is None  # empty: may be written
    (path / "result.json").write_text("{}")
    if foreign == "data":
        (path / foreign).mkdir()
    else:
        (path / foreign).write_text("keep me")
    why = replaceable_run_directory(path)
    assert why is not None and repr(foreign) in why and "\n" not in why
    with pytest.raises(OutputError) as excinfo:
        write_run(path, out)
    assert repr(foreign) in str(excinfo.value) and "\n" not in str(excinfo.value)
    # nothing was written, nothing removed
    assert sorted(p.name for p in path.iterdir()) == sorted(["result.json", foreign])
    assert (path / "result.json").read_text() == "{}"


def test_a_file_is_not_a_replaceable_run_directory(tmp_path: Path) -> None:
    path = tmp_path / "file"
    path.write_text("x")
    why = replaceable_run_directory(path)
    assert why is not None and why.startswith("cannot be read")
    assert set(RUN_FILES) >= {"result.json", "front.csv", MANIFEST_FILE}


def test_reevaluating_an_lqg_run_gives_back_its_saved_j_exactly(ra_run, tmp_path: Path) -> None:
    _, out, path = ra_run
    got = reevaluate_run(path, seed=5)
    assert got["policies"] == len(out.result.J) and got["domain"] == "lqg2"
    assert got["J"] == got["J_saved"] == out.result.J.tolist()
    assert "eval_episodes" not in got  # evaluated exactly
    # a run written before result.json kept its structure: the LQG's gains by their size
    old = tmp_path / "old"
    old.mkdir()
    for name in ("front.csv", "result.json"):
        (old / name).write_bytes((path / name).read_bytes())
    summary = json.loads((old / "result.json").read_text())
    assert summary.pop("structure") == "full"
    (old / "result.json").write_text(json.dumps(summary))
    assert reevaluate_run(old)["J"] == out.result.J.tolist()
    with pytest.raises(ValueError, match="evaluated exactly; --episodes does not apply"):
        reevaluate_run(path, episodes=10)
    with pytest.raises(ValueError, match="gym:ENV_ID domains only"):
        reevaluate_run(path, deterministic=True)


def test_cannot_move_flags_name_what_did_not_move() -> None:
    theta, J = np.zeros((2, 4)), np.zeros((2, 2))
    stuck = Result("ra", theta, J, iterations=2, extra={"steps": np.array([0, 0])})
    moved = Result("ra", theta, J, iterations=9, extra={"steps": np.array([0, 3])})
    assert "converged_at_start" in cannot_move_flags(LQG(2), "ra", stuck)
    assert cannot_move_flags(LQG(2), "ra", moved) == {}
    assert "converged_at_start" in cannot_move_flags(LQG(2), "pmga", Result("pmga", theta, J))
    assert cannot_move_flags(LQG(2), "pmga", Result("pmga", theta, J, iterations=1)) == {}
    assert cannot_move_flags(LQG(2), "pfa", Result("pfa", theta, J)) == {}


def test_a_run_reads_the_code_digest_before_it_learns(monkeypatch) -> None:
    """``code_digest`` in a summary is the code the run started with: it is read before the
    algorithm runs, so a source edited during a long run (a reproduction's pool worker) does not
    label the run in flight with the edited code."""
    from mopg.experiments import runner

    calls: list[str] = []
    monkeypatch.setattr(runner, "code_digest", lambda: calls.append("digest") or "before")
    learn = runner.RUNNERS["ra"]

    def recorded(*args: Any, **kwargs: Any) -> Any:
        calls.append("learn")
        return learn(*args, **kwargs)

    monkeypatch.setitem(runner.RUNNERS, "ra", recorded)
    out = run_config(apply_sets(default_config("lqg2", "ra", "exact", seed=3), RA))
    assert calls == ["digest", "learn"]
    assert out.summary["code_digest"] == "before"


def test_a_summary_names_the_installed_versions_of_what_can_change_its_numbers(ra_run) -> None:
    """A run's summary records the installed versions of the packages its numbers depend on
    (the physics of a MuJoCo body among them), each as importlib.metadata reports it, and none
    that is not installed."""
    import importlib.metadata

    from mopg.experiments import runner

    summary = ra_run[1].summary
    assert summary["packages"] == runner.package_versions()
    assert summary["packages"]["scipy"] == importlib.metadata.version("scipy")
    for pkg in runner._RECORDED_PACKAGES:
        try:
            version = importlib.metadata.version(pkg)
        except importlib.metadata.PackageNotFoundError:
            assert pkg not in summary["packages"]
        else:
            assert summary["packages"][pkg] == version
    assert summary["cpu_paths"] == runner.cpu_paths()
    assert summary["cpu_paths"]["numpy_simd"]  # every x86-64 / arm64 build dispatches to some
