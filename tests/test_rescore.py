"""Cached runs measured against an earlier reference front (docs/results.md, Table II): a
reproduction measures their saved fronts against the current reference instead of reusing the
stored loss, without rerunning the algorithm; a run whose algorithm used the reference itself
(the policy-class limit) is recomputed."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from mopg import metrics
from mopg.domains.lqg import LQG
from mopg.experiments.configs import apply_sets, default_config
from mopg.experiments.runner import reference_key, rescore
from mopg.experiments.tables import _reference_domain, config_key, read_entry, run_many

TINY = ["episodes=20", "directions=4", "max_iter=15"]


def _run(tmp_path: Path) -> tuple[dict, Path, str]:
    cfg = apply_sets(default_config("lqg2", "ra", "sampled", seed=0), TINY)
    cache = tmp_path / "cache"
    (summary,) = run_many([cfg], cache_dir=cache)
    return summary, cache, config_key(cfg)


def test_a_run_records_its_reference_and_an_unchanged_reference_keeps_its_numbers(tmp_path):
    summary, cache, key = _run(tmp_path)
    assert summary["reference_key"] == reference_key(LQG(2).reference_front())
    assert read_entry(cache / key, key)[0] == summary
    # a run written before the key existed is measured again: the same numbers, bit for bit
    old = {k: v for k, v in summary.items() if k != "reference_key"}
    from mopg.plotting import load_run

    again = rescore(old, load_run(cache / key).J)
    for k in ("loss", "igd", "hypervolume", "solutions", "reference_points"):
        assert again[k] == summary[k], k
    assert again["rescored_from"] is None


def test_a_changed_reference_rescores_the_saved_front(tmp_path, monkeypatch):
    summary, cache, key = _run(tmp_path)
    w, J = LQG(2).reference_front()
    shifted = (w, J + 0.05)  # a different (here: better) reference front
    domain = _reference_domain.__wrapped__('{"name": "lqg2"}')
    monkeypatch.setattr(type(domain), "reference_front", lambda self: shifted)
    _reference_domain.cache_clear()
    got, why = read_entry(cache / key, key)
    assert why is None and got is not None
    from mopg.plotting import load_run

    front = metrics.nondominated(load_run(cache / key).J)
    assert got["loss"] == metrics.loss(front, shifted[1], w) != summary["loss"]
    assert got["reference_key"] == reference_key(shifted) != summary["reference_key"]
    assert got["rescored_from"] == summary["reference_key"]
    assert got["iterations"] == summary["iterations"]  # the run itself is the cached one
    _reference_domain.cache_clear()


def test_a_run_that_used_the_reference_is_stale_when_it_changes(tmp_path, monkeypatch):
    import mopg.experiments.tables as tables

    summary, cache, key = _run(tmp_path)
    monkeypatch.setattr(tables.cache, "REFERENCE_ALGORITHMS", frozenset({"ra"}))
    w, J = LQG(2).reference_front()
    domain = _reference_domain('{"name": "lqg2"}')
    assert read_entry(cache / key, key)[0] == summary  # unchanged reference: usable
    monkeypatch.setattr(type(domain), "reference_front", lambda self: (w, np.flipud(J) + 1.0))
    _reference_domain.cache_clear()
    got, why = read_entry(cache / key, key)
    assert got is None and "earlier reference front" in why
    _reference_domain.cache_clear()
