"""Paper tables as data: parallel runs give the same numbers as serial ones, and resume from cache."""

from __future__ import annotations

from pathlib import Path

from mopg.experiments.configs import apply_sets, default_config
from mopg.experiments.runner import run_config
from mopg.experiments.tables import TABLES, config_key, format_table, reproduce, run_many

KEYS = ("loss", "iterations", "solutions", "samples", "hypervolume")


def small_configs() -> list[dict]:
    base = ["episodes=20", "directions=4", "max_iter=15"]
    return [apply_sets(default_config("lqg2", "ra", "sampled", seed=s), base) for s in range(3)]


def test_parallel_equals_serial_and_is_cached(tmp_path: Path) -> None:
    configs = small_configs()
    serial = run_many(configs, cache_dir=tmp_path / "a", workers=1)
    parallel = run_many(configs, cache_dir=tmp_path / "b", workers=2)
    for s, p in zip(serial, parallel, strict=True):
        assert {k: s[k] for k in KEYS} == {k: p[k] for k in KEYS}
    assert len({r["loss"] for r in serial}) == 3  # the seeds differ
    # a second call reads every run from the cache (same summaries, nothing recomputed)
    cached = run_many(configs, cache_dir=tmp_path / "a", workers=1)
    assert [c["wall_seconds"] for c in cached] == [s["wall_seconds"] for s in serial]
    assert all((tmp_path / "a" / config_key(c) / "front.csv").exists() for c in configs)


def test_config_key_changes_with_any_setting() -> None:
    a, b = small_configs()[:2]
    assert config_key(a) != config_key(b)
    c = apply_sets(a, ["alpha=0.001"])
    assert config_key(c) != config_key(a)


def test_reproduce_exact_rows_beside_the_paper(tmp_path: Path) -> None:
    text = reproduce("table1", out_dir=tmp_path, only=["RA ex. 2-obj"], workers=1)
    (cell,) = [c for c in TABLES["table1"] if c.label == "RA ex. 2-obj"]
    row = [line for line in text.splitlines() if line.startswith("| RA ex. 2-obj |")]
    assert len(row) == 1 and cell.paper["loss"] in row[0]
    # the row's numbers are those of the same run made on its own
    summary = run_config(default_config("lqg2", "ra", "exact")).summary
    assert f"{summary['loss']:.4e}" in row[0] and f"{summary['iterations']:,.1f}" in row[0]
    assert (tmp_path / "table1.md").read_text().strip() == text.strip()


def test_format_table_mean_and_std() -> None:
    cell = TABLES["table1"][2]
    runs = [{"loss": x, "iterations": 10 * x, "solutions": 5, "samples": 1, "wall_seconds": 1.0}
            for x in (1.0, 3.0)]  # fmt: skip
    line = format_table([cell], [runs]).splitlines()[-1]
    assert "2.0000e+00 ± 1.41e+00" in line and "20.0 ± 14.1" in line
