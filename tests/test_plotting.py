"""Plots of run directories (``mopg plot``) and the figure helpers, rendered headless (Agg).

Every image is read back: a valid file of the right format, not blank. Runs are tiny (a few
weighted-sum points, two PMGA updates), so the module takes a few seconds.
"""

from __future__ import annotations

import dataclasses
import json
import shutil
from pathlib import Path

import matplotlib.image as mpimg
import numpy as np
import pytest

from mopg.cli import main
from mopg.experiments.configs import apply_sets, default_config
from mopg.experiments.fronts import load_front, load_rho_history, manifold_record, rho_history
from mopg.experiments.runner import run_config, write_run
from mopg.plotting import load_run, plot_runs

RUNS = {
    "ws2": ("lqg2", "ws", ["divisions=20"]),
    "ws3": ("lqg3", "ws", ["divisions=5"]),
    "ra2": ("lqg2", "ra", ["directions=7", "max_iter=300"]),
    "pmga2": ("lqg2", "pmga", ["iterations=2"]),
    "pmga3": ("lqg3", "pmga", ["iterations=0"]),
}


@pytest.fixture(scope="module")
def runs(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """Small run directories; the PMGA ones keep their ρ history in manifold.json."""
    root = tmp_path_factory.mktemp("runs")
    out: dict[str, Path] = {}
    for name, (domain, algorithm, sets) in RUNS.items():
        config = apply_sets(default_config(domain, algorithm, "exact"), sets)
        output = run_config(config)
        res = output.result
        if "manifold" in res.extra:  # what manifold_record reads besides the result's history
            extra = {**res.extra, "rho_history": rho_history(res.history)}
            output = dataclasses.replace(output, result=dataclasses.replace(res, extra=extra))
        out[name] = write_run(root / name, output)
    return out


def assert_image(path: Path) -> np.ndarray:
    """A PNG that reads back as a non-blank image; its pixels."""
    pixels = mpimg.imread(path)
    assert pixels.ndim == 3 and pixels.shape[0] > 200 and pixels.shape[1] > 200
    rgb = pixels[..., :3].reshape(-1, 3)
    assert np.ptp(rgb, axis=0).max() > 0.5  # not one colour
    assert len(np.unique(rgb, axis=0)) > 10  # axes, text, points
    return pixels


@pytest.mark.parametrize(
    ("names", "reference"),
    [(["ws2"], False), (["ra2", "pmga2"], True), (["ws3"], True)],  # 3-obj PMGA: fig7b below
)
def test_plot_kinds_render(runs: dict[str, Path], tmp_path: Path, names, reference) -> None:
    out = plot_runs([runs[n] for n in names], out=tmp_path / "f.png", reference=reference)
    assert out == tmp_path / "f.png"
    assert_image(out)


def test_reference_is_drawn_underneath(runs: dict[str, Path], tmp_path: Path) -> None:
    bare = assert_image(plot_runs([runs["ra2"]], out=tmp_path / "a.png"))
    ref = assert_image(plot_runs([runs["ra2"]], out=tmp_path / "b.png", reference=True))
    assert bare.shape == ref.shape and not np.array_equal(bare, ref)


def test_pmga_front_is_a_curve_in_order_of_t(runs: dict[str, Path]) -> None:
    run = load_run(runs["pmga2"])
    assert run.continuous and run.q == 2 and len(run.J) == 1001
    # the rows are the front at t = 0, 0.001, ..., 1: from the optimum of J1 to that of J2
    assert run.J[0, 0] > run.J[-1, 0] and run.J[0, 1] < run.J[-1, 1]


@pytest.mark.parametrize(("suffix", "magic"), [(".svg", b"<svg"), (".pdf", b"%PDF")])
def test_format_follows_suffix(runs: dict[str, Path], tmp_path: Path, suffix, magic) -> None:
    out = plot_runs([runs["ws2"]], out=tmp_path / f"f{suffix}")
    data = out.read_bytes()
    assert magic in data[:400] and len(data) > 2000


def test_cli_plot_writes_default_file(runs: dict[str, Path], capsys) -> None:
    assert main(["plot", str(runs["ws2"]), "--reference"]) == 0
    written = Path(capsys.readouterr().out.strip())
    assert written == runs["ws2"] / "front.png"
    assert_image(written)


@pytest.mark.parametrize(
    ("case", "message"),
    [
        ("missing", "no such run directory"),
        ("foreign", "no result.json"),
        ("mixed", "different numbers of objectives"),
        ("suffix", ".png, .svg, .pdf"),
    ],
)
def test_cli_plot_bad_input_one_line(runs, tmp_path: Path, capsys, case, message) -> None:
    foreign = tmp_path / "foreign"
    foreign.mkdir()
    (foreign / "notes.txt").write_text("not a run\n")
    argv = {
        "missing": [str(tmp_path / "nope")],
        "foreign": [str(foreign)],
        "mixed": [str(runs["ws2"]), str(runs["ws3"])],
        "suffix": [str(runs["ws2"]), "--out", str(tmp_path / "f.jpg")],
    }[case]
    assert main(["plot", *argv, "--out", str(tmp_path / "x.png")] if case != "suffix"
                else ["plot", *argv]) == 2  # fmt: skip
    out, err = capsys.readouterr()
    lines = err.strip().splitlines()
    assert out == "" and len(lines) == 1 and lines[0].startswith("mopg: error:")
    assert message in lines[0]
    assert not (tmp_path / "x.png").exists() and not (tmp_path / "f.jpg").exists()


def test_rho_history_is_saved_and_reloaded(runs: dict[str, Path]) -> None:
    record = json.loads((runs["pmga2"] / "manifold.json").read_text())
    rhos = load_rho_history(runs["pmga2"])
    assert rhos.shape == (3, 2)  # ρ0 and the ρ after each of the 2 updates
    np.testing.assert_array_equal(rhos[0], record["config"]["algorithm"]["rho0"])
    np.testing.assert_array_equal(rhos[-1], record["rho"])
    np.testing.assert_array_equal(load_front(runs["pmga2"], iteration=0).rho, rhos[0])
    np.testing.assert_array_equal(load_front(runs["pmga2"], iteration=-1).rho, record["rho"])
    with pytest.raises(ValueError, match="out of range"):
        load_front(runs["pmga2"], iteration=3)


def test_rho_history_helpers(tmp_path: Path) -> None:
    history = [{"L": 1.0, "rho": [1, 2]}, {"L": 2.0}, {"L": 3.0, "rho": [3, 4]}]
    assert rho_history(history) == [[1.0, 2.0], [3.0, 4.0]]
    extra = {"manifold": {}, "rho": [3, 4]}
    assert manifold_record(extra, {}, history)["rho_history"] == [[1.0, 2.0], [3.0, 4.0]]
    assert "rho_history" not in manifold_record(extra, {})
    (tmp_path / "manifold.json").write_text(json.dumps(manifold_record(extra, {})))
    with pytest.raises(ValueError, match="no rho_history"):
        load_rho_history(tmp_path)


def test_figure_helpers_on_small_runs(runs: dict[str, Path], tmp_path: Path) -> None:
    from mopg import figures
    from mopg.plotting import save_figure

    ra, pmga2, pmga3 = (load_run(runs[n]) for n in ("ra2", "pmga2", "pmga3"))
    for fig, _ in (
        figures._fig6("fig6a", ra),
        figures._fig7_iterations("fig7a", pmga2, load_rho_history(runs["pmga2"])),
        figures._fig7b(pmga3),
    ):
        assert_image(save_figure(fig, tmp_path / "fig.png"))
    assert figures.pick_iterations(15) == [0, 1, 2, 5, 10, 15]
    assert figures.pick_iterations(1) == [0, 1]


def test_front_measures() -> None:
    from mopg import figures
    from mopg.domains.lqg import LQG

    _, _, J = LQG(q=2).weighted_sum_front()
    s = figures.arc_positions(J, J)
    assert s.min() == 0 and s.max() == 1
    even = np.searchsorted(s, np.linspace(0, 1, 31))  # points evenly spread along the front
    assert abs(figures.middle_share(J[even], J) - 1 / 3) < 0.05
    assert figures.middle_share(J[::10], J) > 0.45  # uniform weights crowd the knee
    assert np.all(figures.dominance_margins(J[::50], J) <= 0)
    assert np.all(figures.dominance_margins(J[::50] - 5.0, J) >= 5.0 - 1e-9)
    assert not figures.uncovered(J, J).any() and figures.uncovered(J[:1], J).mean() > 0.9


def test_reproduce_figures_only_matches_nothing(capsys) -> None:
    assert main(["reproduce", "figures", "--only", "fig99", "--out", "/nonexistent/x"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "fig6a" in err[0]


def test_morl_plots_the_protocol_returns_and_refuses_runs_without_them(
    runs: dict[str, Path], tmp_path: Path
) -> None:
    from mopg.plotting import morl_front

    run = tmp_path / "morl"
    shutil.copytree(runs["ra2"], run)
    summary = json.loads((run / "result.json").read_text())
    protocol_J = [[-1.0, -2.0], [-1.5, -1.2], [-3.0, -0.5]]
    summary["morl_eval"] = {"J": protocol_J, "hypervolume": 1.0}
    (run / "result.json").write_text(json.dumps(summary))
    np.testing.assert_array_equal(morl_front(load_run(run)).J, protocol_J)
    assert_image(plot_runs([run], out=tmp_path / "m.png", morl=True))
    with pytest.raises(ValueError, match="has no morl_eval block to plot"):
        plot_runs([runs["ra2"]], out=tmp_path / "n.png", morl=True)
    assert not (tmp_path / "n.png").exists()
    for bad in ([[1.0, 2.0, 3.0]], [], [[1.0, "x"]], [[1.0, float("nan")]], "J"):
        summary["morl_eval"] = {"J": bad}
        (run / "result.json").write_text(json.dumps(summary))
        with pytest.raises(ValueError, match=r"morl_eval block's J must be a non-empty list of "
                                             r"rows of 2 finite returns"):  # fmt: skip
            plot_runs([run], out=tmp_path / "b.png", morl=True)
    assert not (tmp_path / "b.png").exists()


def test_an_algorithm_mopg_does_not_style_gets_a_colour_no_known_one_has() -> None:
    from mopg.plotting import _STYLE, algorithm_style

    known = {colour for colour, _ in _STYLE.values()}
    for index in range(8):
        colour, marker = algorithm_style("capql", index)
        assert colour not in known and marker == "X"
    assert algorithm_style("ra") == _STYLE["ra"]
