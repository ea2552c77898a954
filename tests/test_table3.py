"""Table III (paper §VI-C, docs/methods.md §13): its cells as configurations and its formatter."""

from __future__ import annotations

from mopg.experiments.tables import TABLES, cell_configs, format_table3


def test_table3_cells_vary_one_size_with_the_others_at_30() -> None:
    cells = TABLES["table3"]
    assert len(cells) == 3 * 7 + 4 + 2  # the paper's rows, reuse, the presets (action, parameter)
    for cell in cells:
        configs = cell_configs(cell)
        if cell.skip:
            assert "#episodes = 1" in cell.label and configs == []
            continue
        assert len(configs) == 10 and [c["seed"] for c in configs] == list(range(10))
        alg = configs[0]["algorithm"]
        assert alg["target_loss"] == 5e-4 and alg["iterations"] == 1000
        if "preset" in cell.label:
            continue
        sizes = (alg["n_points"], alg["episodes"], alg["horizon"])
        value = int(cell.label.rsplit("=", 1)[1])
        assert sorted(sizes).count(30) >= 2 and value in sizes
        assert alg["integration"] == "monte_carlo"
        assert (alg["reuse"] == "importance") == cell.label.startswith("reuse")


def test_format_table3_reports_reached_runs_and_bottom() -> None:
    cells = [c for c in TABLES["table3"] if c.label in ("#t = 1", "#episodes = 1", "#t = 5")]
    hit = {"reached_target": True, "iterations_to_target": 10, "samples_to_target": 2e5,
           "loss": 4e-4, "wall_seconds": 1.0}  # fmt: skip
    miss = {**hit, "reached_target": False, "iterations_to_target": None,
            "samples_to_target": None, "loss": 1e-3}  # fmt: skip
    assert [c.label for c in cells] == ["#t = 1", "#t = 5", "#episodes = 1"]
    text = format_table3(cells, [[hit, hit], [miss], []])
    rows = text.splitlines()[2:]
    assert "| 2/2 | 10.0 ± 0.0 | 390.6 ± 50.0 | 2.00 ± 0.00 | 3.5 ± 0.5 |" in rows[0]
    assert "| 0/1 | ⊥ |" in rows[1]
    assert "⊥ (not run" in rows[2]
