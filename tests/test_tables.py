"""Paper tables as data: parallel runs give the same numbers as serial ones, and resume from cache."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest

from mopg.experiments.configs import apply_sets, default_config
from mopg.experiments.runner import run_config
from mopg.experiments.tables import (
    TABLES,
    Progress,
    config_key,
    format_table,
    reproduce,
    run_many,
)

KEYS = ("loss", "iterations", "solutions", "samples", "hypervolume")


class Seen:
    """A ``run_many`` progress recorder: the totals ``start`` was given, the seeds finished."""

    def __init__(self) -> None:
        self.total = self.cached = -1
        self.seen: list[int] = []

    def start(self, total: int, cached: int) -> None:
        self.total, self.cached = total, cached

    def __call__(self, summary: dict) -> None:
        self.seen.append(summary["seed"])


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


def test_fresh_recomputes_the_entries_other_code_made(tmp_path: Path, monkeypatch) -> None:
    """``fresh=True`` (``mopg reproduce --fresh``): the entries another version of the code made
    (another ``code_digest``) are computed again and replaced, with the same numbers at the same
    seed; the entries this code made are served, so a fresh reproduction resumes."""
    import mopg.experiments.runner as runner
    import mopg.experiments.tables as tables

    configs = small_configs()[:2]
    first = run_many(configs, cache_dir=tmp_path, workers=1)
    entry = tmp_path / config_key(configs[0]) / "result.json"
    assert json.loads(entry.read_text())["code_digest"] == tables.code_digest()

    same = Seen()
    run_many(configs, cache_dir=tmp_path, workers=1, progress=same, fresh=True)
    assert same.cached == 2 and same.seen == []  # this code made them: served
    for module in (runner, tables):  # an upgrade: another version of the code
        monkeypatch.setattr(module, "code_digest", lambda: "0123456789abcdef")
    plain = Seen()
    run_many(configs, cache_dir=tmp_path, workers=1, progress=plain)
    assert plain.cached == 2  # without fresh the cache serves what it holds
    upgraded = Seen()
    again = run_many(configs, cache_dir=tmp_path, workers=1, progress=upgraded, fresh=True)
    assert upgraded.cached == 0 and upgraded.seen == [0, 1]
    for a, b in zip(first, again, strict=True):
        assert {k: a[k] for k in KEYS} == {k: b[k] for k in KEYS}
    assert json.loads(entry.read_text())["code_digest"] == "0123456789abcdef"
    resumed = Seen()
    run_many(configs, cache_dir=tmp_path, workers=1, progress=resumed, fresh=True)
    assert resumed.cached == 2 and resumed.seen == []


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


def test_duplicate_configs_run_once_and_progress_counts(tmp_path: Path) -> None:
    configs = small_configs()
    progress = Seen()
    out = run_many([*configs, configs[0]], cache_dir=tmp_path, workers=1, progress=progress)
    assert progress.total == 3 and progress.cached == 0 and progress.seen == [0, 1, 2]
    assert out[3] == out[0]
    again = Seen()
    run_many(configs, cache_dir=tmp_path, workers=1, progress=again)
    assert again.total == 3 and again.cached == 3 and again.seen == []  # nothing recomputed


def test_progress_bar_and_plain_lines() -> None:
    import io

    summary = {"domain": "lqg2", "algorithm": "ra", "setting": "sampled", "seed": 1,
               "loss": 1e-4, "wall_seconds": 2.0}  # fmt: skip
    stream = io.StringIO()
    bar = Progress(bar=True, stream=stream, desc="table1")
    bar.start(4, 1)
    bar(summary)
    bar.close()
    text = stream.getvalue()
    assert "table1" in text and "2/4" in text and "run" in text  # done / total, with a rate
    stream = io.StringIO()
    plain = Progress(stream=stream)  # not a terminal: one plain line per run
    plain.start(4, 1)
    plain(summary)
    assert stream.getvalue().splitlines() == [
        "  1 of 4 runs already in the cache",
        "  done lqg2 ra sampled seed 1: loss 1.0000e-04, 2.0 s",
    ]
    stream = io.StringIO()
    quiet = Progress(quiet=True, stream=stream)
    quiet.start(4, 1)
    quiet(summary)
    assert stream.getvalue() == ""


@pytest.mark.ray
def test_ray_two_node_cluster_gives_the_local_numbers(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A two-node Ray cluster on 127.0.0.1 (``ray.cluster_utils.Cluster``, one CPU per node),
    joined by address; the driver writes the cache from the files the tasks return."""
    ray = pytest.importorskip("ray")
    from ray._private import ray_constants
    from ray.cluster_utils import Cluster

    # keep every node on the loopback address: Ray otherwise replaces 127.0.0.1 by the host's
    # outward address, which the nodes started on 127.0.0.1 do not listen on
    monkeypatch.setenv("RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER", "0")
    monkeypatch.setattr(ray_constants, "ENABLE_RAY_CLUSTER", False)
    monkeypatch.delenv("RAY_ADDRESS", raising=False)
    configs = small_configs()
    local = run_many(configs, cache_dir=tmp_path / "local", workers=1)
    cluster = Cluster(
        initialize_head=True,
        head_node_args={"num_cpus": 1, "node_ip_address": "127.0.0.1", "include_dashboard": False},
    )
    try:
        cluster.add_node(num_cpus=1, node_ip_address="127.0.0.1")
        cluster.wait_for_nodes()
        finished: list[int] = []
        remote = run_many(configs, cache_dir=tmp_path / "ray", backend="ray",
                          address=cluster.address, progress=lambda s: finished.append(s["seed"]))  # fmt: skip
    finally:
        ray.shutdown()
        cluster.shutdown()
    assert sorted(finished) == [0, 1, 2]
    for a, b in zip(local, remote, strict=True):
        assert {k: v for k, v in a.items() if k != "wall_seconds"} == {
            k: v for k, v in b.items() if k != "wall_seconds"
        }
    for c in configs:  # the fronts, bit for bit
        key = config_key(c)
        assert (tmp_path / "ray" / key / "front.csv").read_bytes() == (
            tmp_path / "local" / key / "front.csv"
        ).read_bytes()


def test_only_selects_by_substring_or_by_whole_label() -> None:
    """``--only``: a substring selects every cell containing it; a whole label selects that cell
    alone, so "FQI 3-obj" does not also run "MOFQI 3-obj" (an hour of runs)."""
    from mopg.experiments.tables import TABLES, _selects

    def chosen(text: str) -> list[str]:
        return [c.label for c in TABLES["table2"] if _selects(text, c, "table2")]

    assert chosen("FQI 3-obj") == ["FQI 3-obj"]
    assert chosen("fqi 3-obj") == ["FQI 3-obj"]
    assert set(chosen("FQI 3")) == {"FQI 3-obj", "MOFQI 3-obj"}
    assert set(chosen("RA")) >= {"RA 2-obj", "RA 3-obj"}


def test_format_mujoco_reports_the_protocols_block_beside_the_published_runs() -> None:
    """The MO-MuJoCo table: hypervolume, EUM and cardinality of each run's ``morl_eval`` block
    (mean ± std over seeds), the best undiscounted sum of objective 1 on each front (its mean),
    env steps and wall time, beside the published hypervolumes."""
    from mopg.experiments.tables import format_mujoco

    (cell,) = TABLES["mujoco"][:1]
    runs = [{"samples": 5e6, "wall_seconds": w,
             "morl_eval": {"hypervolume": hv, "eum": 200.0, "cardinality": 2,
                           "sum": {"J": [[900.0, 100.0], [best, 50.0]]}}}
            for hv, best, w in ((100_000.0, 1000.0, 10.0), (110_000.0, 1200.0, 30.0))]  # fmt: skip
    line = format_mujoco([cell], [runs]).splitlines()[-1]
    assert line.startswith(
        f"| {cell.label} | 2 | 105,000.0 ± 7,071.1 | {cell.paper['hypervolume']}"
    )
    assert "| 200.0 ± 0.0 | 2.0 ± 0.0 | 1,100.0 ± 141.4 | 5,000,000.0 ± 0.0 | 20.0 |" in line
    assert "CAPQL 78,863" in cell.paper["hypervolume"]


def _mujoco_cell(label: str) -> tuple[Any, dict[str, Any]]:
    """The ``mopg reproduce mujoco`` cell whose label holds ``label``, and its seed-0
    algorithm config, after checking what every MuJoCo cell shares: seeds 0-4 on the domain
    options the presets were tuned with (discounted 300-step returns, running observation
    statistics)."""
    pytest.importorskip("mujoco")
    from mopg.experiments.tables import cell_configs

    (cell,) = [c for c in TABLES["mujoco"] if label in c.label]
    configs = cell_configs(cell)
    assert [c["seed"] for c in configs] == [0, 1, 2, 3, 4]
    dom, params = configs[0]["domain"], configs[0]["algorithm"]
    assert (dom["returns"], dom["horizon"], dom["obs_norm"]) == ("discounted", 300, "running")
    return cell, params


def test_the_mujoco_cells_run_their_presets_with_the_protocol() -> None:
    """``mopg reproduce mujoco``'s hopper cell: seeds 0-4 of RA's parameter-space preset on the
    domain options it was tuned with (discounted 300-step returns, running observation
    statistics), scored by MORL-Baselines' protocol."""
    _, params = _mujoco_cell("RA parameter, mo-hopper-2d")
    assert params["exploration"] == "parameter" and params["param_sigma"] == 0.025
    assert params["morl_eval"] is True and params["max_steps"] == 5_000_000


def test_the_hoppers_pfa_and_pmga_cells_run_their_presets() -> None:
    """PFA's and PMGA's 2-objective hopper cells: their parameter-space presets (natural KL
    steps, σ 0.025 fixed) on the same domain options, scored by the protocol."""
    _, pfa = _mujoco_cell("PFA parameter, mo-hopper-2d")
    assert pfa["max_points"] == 300 and pfa["max_steps"] == 5_000_000 and pfa["alpha"] == 2.0
    _, pmga = _mujoco_cell("PMGA parameter, mo-hopper-2d")
    assert pmga["indicator"] == "weighted_sum" and pmga["front_points"] == 21
    assert pmga["max_steps"] == 3_000_000
    for params in (pfa, pmga):
        assert params["exploration"] == "parameter" and params["param_sigma"] == 0.025
        assert params["morl_eval"] is True and params["gradient"] == "natural"


def test_the_half_cheetahs_pfa_and_pmga_cells_run_their_presets() -> None:
    """PFA's and PMGA's half-cheetah cells: their parameter-space presets on the cell's domain
    options, scored by the protocol beside the published runs."""
    cell, pmga = _mujoco_cell("PMGA parameter, mo-halfcheetah-v4")
    assert "CAPQL 46,368" in cell.paper["hypervolume"]
    assert pmga["indicator"] == "weighted_sum" and pmga["front_points"] == 81
    assert pmga["max_steps"] == 6_000_000
    _, pfa = _mujoco_cell("PFA parameter, mo-halfcheetah-v4")
    assert (pfa["max_opt_iter"], pfa["alpha"], pfa["max_steps"]) == (600, 0.5, 10_000_000)
    for params in (pfa, pmga):
        assert params["exploration"] == "parameter" and params["param_sigma"] == 0.05
        assert params["morl_eval"] is True and params["episodes"] == 32


@pytest.mark.parametrize("env", ["mo-halfcheetah-v4", "mo-halfcheetah-v5"])
def test_the_half_cheetah_pfa_preset_gives_phase_one_most_of_the_budget(env: str) -> None:
    """PFA's half-cheetah preset: RA's half-cheetah controllers (σ 0.05 fixed, 16 pairs), phase 1
    on the forward objective for 600 estimates (over half of the 10⁷ steps), then unit steps of
    α = 0.5 in the Fisher metric (KL 0.125) along the front with 3 corrections a point; a value
    set beside it wins."""
    pytest.importorskip("mujoco")
    from mopg.experiments.configs import resolve

    sets = ("exploration=parameter", "domain.horizon=300")  # the cell's episodes
    rc = resolve(f"gym:{env}", "pfa", setting="sampled", sets=sets)
    rc.domain.close()
    p = rc.params
    assert (p.gradient, p.step, p.unit_gradients, p.unit_step) == ("natural", "kl", False, True)
    assert (p.alpha_opt, p.alpha_corr, p.alpha) == (4.0, 4.0, 0.5)
    assert (p.param_sigma, p.learn_param_sigma, p.episodes) == (0.05, False, 32)
    assert (p.max_opt_iter, p.max_corr_iter, p.max_points) == (600, 3, 300)
    # phase 1 (the forward objective, the first) takes more than half of the budget and leaves
    # room for the walk
    assert p.first == 1
    phase1 = p.max_opt_iter * p.episodes * rc.domain.horizon
    assert p.max_steps / 2 < phase1 < p.max_steps
    assert p.max_steps == 10_000_000 and p.eval_episodes == 10
    rc = resolve(f"gym:{env}", "pfa", setting="sampled",
                 sets=("exploration=parameter", "alpha=2"))  # fmt: skip
    rc.domain.close()
    assert rc.params.alpha == 2.0 and rc.params.max_opt_iter == 600


def test_the_half_cheetah_cell_runs_its_preset_with_the_protocol() -> None:
    """The half-cheetah cell: the same domain options, 5 chains of 16 pairs on the preset's
    weights, 10^7 steps."""
    from mopg.experiments.defaults import HALFCHEETAH_WEIGHTS

    cell, params = _mujoco_cell("RA parameter, mo-halfcheetah-v4")
    assert "CAPQL 46,368" in cell.paper["hypervolume"]
    assert params["episodes"] == 32 and params["max_steps"] == 10_000_000
    assert params["param_sigma"] == 0.05 and params["learn_param_sigma"] is False
    assert params["archive_every"] == 1 and params["eval_episodes"] == 10
    assert params["weights"] == [list(w) for w in HALFCHEETAH_WEIGHTS]
    assert HALFCHEETAH_WEIGHTS == ((0.5, 0.5), (0.375, 0.625), (0.25, 0.75), (1 / 6, 5 / 6),
                                   (0.0625, 0.9375))  # fmt: skip
    assert params["morl_eval"] is True and params["preferences"] == "uniform"


def test_the_three_objective_hopper_cell_runs_its_preset() -> None:
    """The 3-objective hopper cell (forward, height, energy): the hopper's preset on 6 chains,
    6·10⁶ steps, no published run to stand beside."""
    cell, params = _mujoco_cell("RA parameter, mo-hopper-v4")
    assert "none re-scored" in cell.paper["hypervolume"]
    # the grid of 2 divisions on 3 objectives: 6 chains
    assert params["directions"] == 2 and params["max_steps"] == 6_000_000
    assert params["morl_eval"] is True and params["param_sigma"] == 0.025


def test_every_v4_mujoco_cell_has_a_v5_twin_with_the_same_options() -> None:
    """The v5 twins: each v4 cell's algorithm and sets on the twin id, no published run beside
    them, and one cell per (algorithm, id)."""
    from mopg.experiments.tables import _selects
    from mopg.experiments.tables.cells import MUJOCO_V5

    cells = TABLES["mujoco"]
    labels = [c.label for c in cells]
    assert len(set(labels)) == len(labels)
    v4 = [c for c in cells if c.domain.endswith("-v4")]
    v5 = {c.label: c for c in cells if c.domain.endswith("-v5")}
    assert len(v4) == len(v5) == len(cells) / 2 and len(v4) == 9
    for c in v4:
        twin_id = MUJOCO_V5[c.domain.removeprefix("gym:")]
        twin = v5[f"{c.algorithm.upper()} parameter, {twin_id}"]
        assert (twin.domain, twin.algorithm, twin.sets) == (f"gym:{twin_id}", c.algorithm, c.sets)
        assert twin.seeds == c.seeds == 5
        assert "none published" in twin.paper["hypervolume"]
        assert "none published" not in c.paper["hypervolume"]
    # `--only v5` selects the twins, `--only v4` the published runs' ids
    assert [c.label for c in cells if _selects("v5", c, "mujoco")] == list(v5)
    assert [c.label for c in cells if _selects("v4", c, "mujoco")] == [c.label for c in v4]


@pytest.mark.parametrize("env", ["mo-hopper-v4", "mo-hopper-v5"])
def test_the_three_objective_hopper_pfa_and_pmga_presets(env: str) -> None:
    """PFA and PMGA on (forward, height, energy): the 2-objective hopper's presets with RA's
    3-objective budget (PFA's moves twice as long); PMGA's quadratic on the triangle by the
    weighted-sum indicator on the raw objectives at the 6 nodes of the grid of 2 divisions, its
    front at the grid's 28."""
    pytest.importorskip("mujoco")
    import numpy as np

    from mopg.algorithms.pmga import front_nodes, integration_nodes
    from mopg.experiments.configs import resolve

    rc = resolve(f"gym:{env}", "pfa", setting="sampled", sets=("exploration=parameter",))
    rc.domain.close()
    p = rc.params
    # moves of KL 4 along the front, twice the 2-objective hopper's (seed 100: 15.8e6 vs 14.8e6)
    assert (p.gradient, p.step, p.alpha_opt, p.alpha_corr, p.alpha) == (
        "natural", "kl", 4.0, 4.0, 4.0)  # fmt: skip
    assert (p.param_sigma, p.episodes, p.max_points, p.first) == (0.025, 16, 300, 1)
    assert p.max_steps == 6_000_000
    rc = resolve(f"gym:{env}", "pmga", setting="sampled", sets=("exploration=parameter",))
    rc.domain.close()
    p = rc.params
    _assert_pinned_quadratic_by_natural_kl_steps(p)
    assert tuple(p.p_U) == (1.0, 1.0, 1.0) and tuple(p.p_AU) == (0.0, 0.0, 0.0)
    assert (p.integration, p.quadrature, p.n_points, p.node_weights) == (
        "quadrature", "grid", 6, "equal")  # fmt: skip
    assert (p.vertex_iters, p.vertex_alpha, p.param_sigma) == (200, 0.05, 0.025)
    assert p.max_steps == 4_000_000 and len(front_nodes(2, p.front_points)) == 28
    # the 6 nodes: the triangle's vertices and its edges' midpoints
    t, _ = integration_nodes(2, p.integration, p.n_points, p.quadrature,
                             np.random.default_rng(0))()  # fmt: skip
    grid = {tuple(x) for x in np.round(t * 2).astype(int).tolist()}
    assert grid == {(0, 0), (1, 0), (2, 0), (0, 1), (1, 1), (0, 2)}


def test_the_half_cheetah_v5_preset_rescales_the_energy_weight() -> None:
    """v5 scores the energy without v4's factor 0.1: its chains weigh it a tenth as much, so
    that they are v4's chains (the same ratios of forward to v4's energy)."""
    pytest.importorskip("mujoco")
    import numpy as np

    from mopg.experiments.configs import resolve
    from mopg.experiments.defaults import HALFCHEETAH_WEIGHTS

    rc = resolve("gym:mo-halfcheetah-v5", "ra", setting="sampled", sets=("exploration=parameter",))
    rc.domain.close()
    v5 = rc.params.weights
    assert rc.params.param_sigma == 0.05
    v4 = np.array(HALFCHEETAH_WEIGHTS)
    ratio = np.array(v5)[:, 1] / np.array(v5)[:, 0]
    np.testing.assert_allclose(ratio, v4[:, 1] / v4[:, 0] / 10)
    np.testing.assert_allclose(np.array(v5).sum(1), 1.0)


@pytest.mark.parametrize("env", ["mo-hopper-2d-v4", "mo-hopper-2obj-v5"])
def test_the_hopper_pfa_preset_walks_with_the_ra_presets_steps(env: str) -> None:
    """PFA's 2-objective hopper preset: RA's controllers and KL steps (σ 0.025 fixed, 8 pairs)
    for phase 1 and the corrections, 5·10⁶ steps, 10 evaluation episodes a point; a value set
    beside it wins."""
    pytest.importorskip("mujoco")
    from mopg.experiments.configs import resolve

    rc = resolve(f"gym:{env}", "pfa", setting="sampled", sets=("exploration=parameter",))
    rc.domain.close()
    p = rc.params
    assert (p.gradient, p.step, p.unit_gradients) == ("natural", "kl", False)
    assert (p.alpha_opt, p.alpha_corr, p.alpha) == (4.0, 4.0, 2.0)
    assert (p.param_sigma, p.learn_param_sigma, p.episodes) == (0.025, False, 16)
    assert (p.max_opt_iter, p.max_corr_iter, p.max_points) == (400, 3, 300)
    assert p.max_steps == 5_000_000 and p.eval_episodes == 10
    rc = resolve(f"gym:{env}", "pfa", setting="sampled",
                 sets=("exploration=parameter", "max_points=20"))  # fmt: skip
    rc.domain.close()
    assert rc.params.max_points == 20 and rc.params.alpha_opt == 4.0


def _assert_pinned_quadratic_by_natural_kl_steps(p: Any) -> None:
    """What PMGA's MuJoCo presets share: a quadratic pinned at its vertices, learned by the
    weighted-sum indicator with natural KL steps of 2."""
    assert (p.indicator, p.degree, p.pin_vertices) == ("weighted_sum", 2, True)
    assert (p.gradient, p.step, p.alpha) == ("natural", "kl", 2.0)


@pytest.mark.parametrize("env", ["mo-hopper-2d-v4", "mo-hopper-2obj-v5"])
def test_the_hopper_pmga_preset_pins_a_quadratic_at_parameter_space_vertices(env: str) -> None:
    """PMGA's 2-objective hopper preset: vertices by 200 unit steps of 2σ (σ 0.025 fixed), the
    pinned quadratic by the weighted-sum indicator with natural KL steps, 3·10⁶ steps, 21 front
    points."""
    pytest.importorskip("mujoco")
    from mopg.experiments.configs import resolve

    rc = resolve(f"gym:{env}", "pmga", setting="sampled", sets=("exploration=parameter",))
    rc.domain.close()
    p = rc.params
    _assert_pinned_quadratic_by_natural_kl_steps(p)
    assert (p.vertex_iters, p.vertex_alpha, p.param_sigma) == (200, 0.05, 0.025)
    assert p.learn_param_sigma is False and p.front_points == 21 and p.max_steps == 3_000_000
    assert tuple(p.p_U) == (1.0, 1.0) and tuple(p.p_AU) == (0.0, 0.0)


@pytest.mark.parametrize(("env", "energy"), [("mo-halfcheetah-v4", 1 / 3),
                                             ("mo-halfcheetah-v5", 10 / 3)])  # fmt: skip
def test_the_half_cheetah_pmga_preset_weighs_the_energy_like_ras_chains(
    env: str, energy: float
) -> None:
    """PMGA's half-cheetah preset: RA's half-cheetah controllers (σ 0.05 fixed, 16 pairs), the
    pinned quadratic by the weighted-sum indicator with the energy scored 3× on v4 (10× that on
    v5, which drops v4's factor 0.1), vertices and curve within 10⁷ steps, 81 front points."""
    pytest.importorskip("mujoco")
    import numpy as np

    from mopg.experiments.algorithms import make_indicator
    from mopg.experiments.configs import resolve

    sets = ("exploration=parameter", "domain.horizon=300")  # the cell's episodes
    rc = resolve(f"gym:{env}", "pmga", setting="sampled", sets=sets)
    rc.domain.close()
    p = rc.params
    _assert_pinned_quadratic_by_natural_kl_steps(p)
    assert (p.param_sigma, p.learn_param_sigma, p.episodes) == (0.05, False, 32)
    assert (p.vertex_iters, p.vertex_alpha) == (200, 0.1)
    # the vertices' steps (2 objectives x vertex_iters estimates of `episodes` episodes; the
    # half-cheetah never ends early) and the curve's budget stay within the acceptance's 10^7
    horizon = rc.domain.horizon
    assert horizon == 300
    assert 2 * p.vertex_iters * p.episodes * horizon + p.max_steps <= 10_000_000
    assert tuple(p.p_U) == pytest.approx((1.0, energy)) and tuple(p.p_AU) == (0.0, 0.0)
    assert p.front_points == 81 and (p.front_points - 1) % 20 == 0  # holds the 21 points'
    # what the indicator weighs: at node t the raw (forward, energy) weights are (1 - t, 3t) in
    # v4's units (v5's energy is 10x v4's, so 0.3t on v5's), the forward share (1 - t)/(1 + 2t)
    t = np.linspace(0.05, 0.95, 7)[:, None]
    _, grad = make_indicator(p, 2).value_and_grad(np.zeros((7, 2)), t, np.ones(7))
    v4_units = 3.0 if env.endswith("v4") else 0.3
    np.testing.assert_allclose(grad[:, 1] / grad[:, 0], v4_units * t[:, 0] / (1 - t[:, 0]))
