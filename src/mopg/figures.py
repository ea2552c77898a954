"""The paper's Figures 6–8 as images (docs/methods.md §13): ``mopg reproduce figures``.

* fig6a–fig6d: RA (a: 2 objectives, b: 3) and PFA (c: 2, d: 3) on the LQG, exact setting, over
  the exact weighted-sum front — the runs of Table I's exact cells;
* fig7a–fig7d: PMGA on the LQG, exact setting: (a) the 2-objective front at a few iterations,
  each labelled with its number, ``end`` the final one, redrawn from the ρ history the run keeps;
  (b) the 3-objective front, its dominated points marked; (c) the antiutopia indicator from
  ``ρ0 = (1, 1)`` and (d) the utopia indicator from ``ρ0 = 0`` (the paper's Fig. 7 caption), by
  iteration as in (a);
* fig8: the 2-objective reservoir, one seed (0) of each of RA, PFA, PMGA, MOFQI and FQI, at the
  defaults of Table II, over the SDP front.

Every run goes through :func:`mopg.experiments.tables.run_many` with the tables' cache
(``DIR/cache``, keyed by the full configuration), so the runs of ``mopg reproduce table1`` and
``table2`` are reused and an interrupted reproduction resumes. The images go to
``DIR/figures/``.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from mopg import metrics
from mopg.experiments.configs import apply_sets, build_domain, default_config
from mopg.experiments.fronts import load_front, load_rho_history, rho_history
from mopg.experiments.references import reference_front
from mopg.experiments.runner import run_config
from mopg.experiments.tables import TABLES, cell_configs, config_key, run_many
from mopg.plotting import (
    REFERENCE_COLOR,
    Series,
    draw_series,
    load_run,
    objective_names,
    plot_fronts,
    reference_series,
    run_series,
    save_figure,
)

FIGURES = ("fig6a", "fig6b", "fig6c", "fig6d", "fig7a", "fig7b", "fig7c", "fig7d", "fig8")

#: runs of Fig. 7 (c) and (d) beyond Table I: indicator and ρ0 of the paper's caption
_PMGA_INDICATORS = {
    "pmga2_antiutopia": ["indicator=antiutopia", "rho0=[1,1]"],
    "pmga2_utopia": ["indicator=utopia", "rho0=[0,0]"],
}

#: the runs of each figure, by name (see :func:`figure_configs`)
_RUNS_OF = {
    "fig6a": ("ra2",), "fig6b": ("ra3",), "fig6c": ("pfa2",), "fig6d": ("pfa3",),
    "fig7a": ("pmga2",), "fig7b": ("pmga3",), "fig7c": ("pmga2_antiutopia",),
    "fig7d": ("pmga2_utopia",),
    "fig8": ("dam2_ra", "dam2_pfa", "dam2_pmga", "dam2_mofqi", "dam2_fqi"),
}  # fmt: skip


def _cell_config(table: str, label: str) -> dict[str, Any]:
    """The seed-0 configuration of a table cell: the very run the table caches."""
    (cell,) = [c for c in TABLES[table] if c.label == label]
    return cell_configs(cell, seeds=1)[0]


def figure_configs() -> dict[str, dict[str, Any]]:
    """The run configurations the figures draw, by name."""
    runs = {
        "ra2": _cell_config("table1", "RA ex. 2-obj"),
        "ra3": _cell_config("table1", "RA ex. 3-obj"),
        "pfa2": _cell_config("table1", "PFA ex. 2-obj"),
        "pfa3": _cell_config("table1", "PFA ex. 3-obj"),
        "pmga2": _cell_config("table1", "PMGA ex. 2-obj"),
        "pmga3": _cell_config("table1", "PMGA ex. 3-obj"),
    }
    for name, sets in _PMGA_INDICATORS.items():
        runs[name] = apply_sets(default_config("lqg2", "pmga", "exact"), sets)
    for alg in ("ra", "pfa", "pmga", "mofqi", "fqi"):
        runs[f"dam2_{alg}"] = _cell_config("table2", f"{alg.upper()} 2-obj")
    return runs


# ------------------------------------------------------------------------------ measures
def _nearest(points: np.ndarray, queries: np.ndarray) -> np.ndarray:
    """Index of the nearest row of ``points`` for each row of ``queries`` (Euclidean)."""
    from scipy.spatial import cKDTree

    if len(queries) == 0:
        return np.zeros(0, dtype=int)
    return np.asarray(cKDTree(points).query(queries)[1], dtype=int)


def arc_positions(J: np.ndarray, reference: np.ndarray) -> np.ndarray:
    """Where 2-objective points lie along a reference front: the arc-length fraction in
    ``[0, 1]`` (from the best ``J2`` end) of each point's nearest reference point, lengths
    measured in the reference's range-normalised objectives."""
    ref = reference[np.argsort(reference[:, 0])]
    lo, span = ref.min(axis=0), np.ptp(ref, axis=0)
    span = np.where(span > 0, span, 1.0)
    r, x = (ref - lo) / span, (np.asarray(J, dtype=float) - lo) / span
    arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(r, axis=0), axis=1))])
    return arc[_nearest(r, x)] / arc[-1]


def middle_share(J: np.ndarray, reference: np.ndarray) -> float:
    """Fraction of 2-objective points in the middle third of the front's arc length (the knee
    of the LQG's symmetric front); points spread evenly along the front give 1/3."""
    s = arc_positions(J, reference)
    return float(np.mean((s >= 1 / 3) & (s <= 2 / 3))) if len(s) else float("nan")


def central_share(J: np.ndarray, weights: np.ndarray, reference: np.ndarray) -> tuple[float, float]:
    """3-objective analogue of :func:`middle_share`: ``(share of the points, share of the front's
    area)`` in the central part of the front, the points whose nearest reference point has all
    weights ``≥ 0.2``. The area comes from a triangulation of the reference grid in range-
    normalised objectives; points spread evenly over the front give equal shares."""
    from scipy.spatial import Delaunay

    lo, span = reference.min(axis=0), np.ptp(reference, axis=0)
    span = np.where(span > 0, span, 1.0)
    r, x = (reference - lo) / span, (np.asarray(J, dtype=float) - lo) / span
    central = weights.min(axis=1) >= 0.2 - 1e-12
    tri = Delaunay(weights[:, :2]).simplices
    a, b, c = r[tri[:, 0]], r[tri[:, 1]], r[tri[:, 2]]
    area = 0.5 * np.linalg.norm(np.cross(b - a, c - a), axis=1)
    area_central = area[central[tri].all(axis=1)].sum() / area.sum()
    share = float(np.mean(central[_nearest(r, x)])) if len(x) else float("nan")
    return share, float(area_central)


def pick_iterations(last: int) -> list[int]:
    """The iterations drawn for a PMGA run of ``last`` accepted updates: the first few, then a
    sparse tail, and the last (labelled ``end``)."""
    picks = [j for j in (0, 1, 2, 5, 10, 20, 50, 100, 200) if j < last]
    return [*picks[:5], last]


# ------------------------------------------------------------------------------ drawing
def _reference(config: dict[str, Any], q: int) -> Any:

    return reference_series(config, q)


def _draw(series: list[Any], q: int, run: Any, title: str, caption: str) -> Any:
    """The fronts of ``series`` over the objectives of ``run``'s domain."""

    return plot_fronts(series, q=q, names=objective_names(run.domain, q), title=title,
                       caption=caption)  # fmt: skip


def _fig6(fig: str, run: Any) -> tuple[Any, str]:

    alg = run.algorithm.upper()
    q = run.q
    weights, Jref = reference_front(build_domain(run.config))
    if q == 2:
        share = middle_share(run.J, Jref)
        density = (f"{100 * share:.0f} % of the points lie in the middle third of the front's "
                   "arc length (evenly spread: 33 %).")  # fmt: skip
    else:
        share, area = central_share(run.J, weights, Jref)
        density = (f"{100 * share:.0f} % of the points lie in the central part of the front "
                   f"(weights all >= 0.2), which is {100 * area:.0f} % of its area.")  # fmt: skip
    theta0 = run.config["algorithm"]["theta0"]
    start = "vec(-0.5 I)" if np.allclose(theta0, -0.5 * np.eye(q).ravel()) else str(theta0)
    letter = fig[-1]
    title = f"Fig. 6({letter}): {alg}, exact gradients, {q}-objective LQG"
    caption = (f"{len(run.J)} points from theta0 = {start}; loss {run.summary['loss']:.3g}. "
               f"{density} Grey: the exact weighted-sum front.")  # fmt: skip
    series = [_reference(run.config, q), run_series(run)]
    series[1] = dataclasses.replace(series[1], size=7.0 if q == 3 else 10.0)
    out = _draw(series, q, run, title, caption)
    if q == 2:
        _density_inset(out.axes[0], arc_positions(run.J, Jref), series[1].color)
    return out, f"{alg} {q}-obj: {len(run.J)} points, loss {run.summary['loss']:.4g}; {density}"


def _density_inset(ax: Any, positions: np.ndarray, color: str | None) -> None:
    """A bar chart of the points per tenth of the front's arc length, in the empty corner."""
    counts = np.histogram(positions, bins=10, range=(0.0, 1.0))[0]
    ins = ax.inset_axes((0.1, 0.42, 0.36, 0.3))
    ins.bar(np.arange(10) + 0.5, counts, width=0.85, color=color)
    ins.axhline(len(positions) / 10, color="0.3", linewidth=0.8, linestyle="--")
    ins.set_xlim(0, 10)
    ins.set_xticks([0, 5, 10], ["J2 best", "knee", "J1 best"], fontsize=6)
    ins.tick_params(labelsize=6)
    ins.set_title("points per tenth of the front's arc length (dashed: even)", fontsize=6.5)


def _fig7_iterations(fig: str, run: Any, rhos: np.ndarray) -> tuple[Any, str]:
    """A 2-objective PMGA run redrawn at a few iterations from its ρ history."""

    base = load_front(run.path)
    t = np.linspace(0.0, 1.0, 201)[:, None]
    last = len(rhos) - 1
    picks = pick_iterations(last)
    cmap = ["#9ecae1", "#6baed6", "#4292c6", "#2171b5", "#08519c", "#08306b"]
    series = [_reference(run.config, 2)]
    for k, j in enumerate(picks):
        J = dataclasses.replace(base, rho=rhos[j]).J(t)
        end = j == last
        series.append(Series(
            J, f"iteration {j}" + (" (end)" if end else ""), curve=True,
            color="tab:green" if end else cmap[k % len(cmap)], marker="o",
            markevery=10 if end else None, size=14.0, linewidth=2.0 if end else 1.2,
            text="end" if end else str(j), text_at=0.12 + 0.76 * k / max(1, len(picks) - 1),
            zorder=4.0 if end else 3.0,
        ))  # fmt: skip
    cfg = run.config["algorithm"]
    rho0 = ", ".join(f"{v:g}" for v in cfg["rho0"])
    ind = {"mixed": "mixed indicator (paper V-B)", "antiutopia": "antiutopia indicator",
           "utopia": "utopia indicator"}.get(cfg["indicator"], cfg["indicator"])  # fmt: skip
    final = series[-1].J
    share = middle_share(final, series[0].J)
    title = f"Fig. 7({fig[-1]}): PMGA, {ind}, rho0 = ({rho0}), 2-objective LQG"
    caption = (f"Fronts after the labelled numbers of accepted updates of rho; 'end' = "
               f"{last}, loss {run.summary['loss']:.3g}, markers every 0.05 of t: "
               f"{100 * share:.0f} % of them in the middle third of the arc length (even: "
               "33 %). Grey: the exact weighted-sum front.")  # fmt: skip
    fig_obj = _draw(series, 2, run, title, caption)
    _zoom_inset(fig_obj.axes[0], series)
    note = (
        f"PMGA 2-obj, {cfg['indicator']} from rho0 = ({rho0}): iterations "
        f"{', '.join(map(str, picks[:-1]))} and end = {last}, loss "
        f"{run.summary['loss']:.4g}; {100 * share:.0f} % of the t-grid in the middle third"
    )
    return fig_obj, note


def _zoom_inset(ax: Any, series: Sequence[Any]) -> None:
    """An inset around the knee of a 2-objective front, where the iterations differ most."""

    ref = series[0].J
    mid = ref[len(ref) // 2]
    span = np.ptp(ref, axis=0) * 0.09
    ins = ax.inset_axes((0.1, 0.4, 0.36, 0.33))  # the empty antiutopia side, above the legend
    for s in series:
        draw_series(ins, dataclasses.replace(s, label=None, text=None), (0, 1))
    ins.set_xlim(mid[0] - span[0], mid[0] + span[0])
    ins.set_ylim(mid[1] - span[1], mid[1] + span[1])
    ins.tick_params(labelsize=6)
    ins.set_title("near the knee", fontsize=7)
    ax.indicate_inset_zoom(ins, edgecolor="0.4")


def dominance_margins(J: np.ndarray, reference: np.ndarray) -> np.ndarray:
    """By how much each point is dominated by the reference front: ``max_r min_i (r_i − J_i)``
    (positive: some reference point is better in every objective by at least that much)."""
    return np.array([np.max(np.min(reference - x, axis=1)) for x in np.asarray(J, float)])


def uncovered(J: np.ndarray, reference: np.ndarray, radius: float = 0.05) -> np.ndarray:
    """Mask of the reference points farther than ``radius`` (in range-normalised objectives)
    from every point of ``J``: the part of the front a learned front does not reach."""
    lo, span = reference.min(axis=0), np.ptp(reference, axis=0)
    span = np.where(span > 0, span, 1.0)
    r, x = (reference - lo) / span, (np.asarray(J, float) - lo) / span
    if len(x) == 0:
        return np.ones(len(r), dtype=bool)
    from scipy.spatial import cKDTree

    return cKDTree(x).query(r)[0] > radius


def _fig7b(run: Any) -> tuple[Any, str]:

    _, Jref = reference_front(build_domain(run.config))
    tol = 1e-3 * float(np.ptp(Jref, axis=0).max())
    dominated = dominance_margins(run.J, Jref) > tol
    missed = uncovered(run.J, Jref)
    n_dom, n_missed = int(dominated.sum()), int(missed.sum())
    rho0 = "0" if not np.any(run.config["algorithm"]["rho0"]) else "rho0"
    series = [
        Series(Jref[~missed][:: max(1, len(Jref) // 1500)], "exact weighted-sum front (reached)",
               color=REFERENCE_COLOR, marker=".", size=2.0, alpha=0.5, zorder=1.0),
        Series(Jref[missed], f"weighted-sum front not reached ({n_missed} of {len(Jref)})",
               color="tab:pink", marker=".", size=5.0, alpha=0.7, zorder=1.5),
        Series(run.J[~dominated], f"PMGA, not dominated by the front ({len(run.J) - n_dom})",
               color="tab:green", size=6.0),
        Series(run.J[dominated], f"PMGA, dominated by the front ({n_dom})", color="tab:red",
               marker="x", size=12.0, zorder=4.0),
    ]  # fmt: skip
    title = f"Fig. 7(b): PMGA, mixed indicator, rho0 = {rho0}, 3-objective LQG"
    caption = " ".join([
        f"The manifold on the {len(run.J)}-point grid of t after",
        f"{run.summary['iterations']} updates; loss {run.summary['loss']:.3g}.",
        f"Dominated: some front point better by > {tol:.2g} in every objective.",
        "Not reached: farther than 0.05 (range-normalised) from every PMGA point.",
    ])  # fmt: skip
    fig = _draw(series, 3, run, title, caption)
    note = (
        f"PMGA 3-obj: {len(run.J)} points, {n_dom} dominated by the WS front, "
        f"{n_missed} of {len(Jref)} front points not reached, loss {run.summary['loss']:.4g}"
    )
    return fig, note


def _fig8(runs: Sequence[Any]) -> tuple[Any, str]:

    ref = _reference(runs[0].config, 2)
    lo, hi = ref.J.min(axis=0), ref.J.max(axis=0)
    pad = 0.15 * (hi - lo)
    lo, hi = lo - pad, hi + pad
    series, faint, outside, outside_nd = [ref], [], 0, 0
    for i, r in enumerate(runs):
        s = run_series(r, i)
        out = np.any((r.J < lo) | (r.J > hi), axis=1)
        nd = metrics.nondominated_mask(r.J)
        outside, outside_nd = outside + int(out.sum()), outside_nd + int((out & nd).sum())
        if not r.continuous:  # discrete fronts: the non-dominated points, the rest faint
            label = f"{s.label} ({int(nd.sum())} of {len(r.J)} non-dominated)"
            faint.append(dataclasses.replace(s, J=r.J[~nd], label=None, alpha=0.3, size=9.0,
                                             zorder=2.0))  # fmt: skip
            s = dataclasses.replace(s, J=r.J[nd], label=label, size=22.0)
        series.append(s)
    title = "Fig. 8: 2-objective water reservoir, one run (seed 0) of each algorithm"
    caption = (
        "Table II's defaults; every policy evaluated with the 10,000-episode protocol "
        "(per-step averages). Faint: dominated points of a run; PMGA as a curve in the order of "
        f"t. {outside} points lie outside the drawn box ({outside_nd} of them non-dominated "
        "in their run). Grey: the SDP front."
    )
    fig = plot_fronts(faint + series, q=2, names=objective_names(runs[0].domain, 2),
                      title=title, caption=caption, size=(7.2, 6.0))  # fmt: skip
    ax = fig.axes[0]
    ax.set_xlim(lo[0], hi[0])
    ax.set_ylim(lo[1], hi[1])
    note = "; ".join(f"{r.algorithm.upper()} loss {r.summary['loss']:.4g}" for r in runs)
    return fig, f"dam2 seed 0: {note}; {outside} points outside the box"


# ------------------------------------------------------------------------------ driver
def _rho_history(run_dir: Path, config: dict[str, Any]) -> np.ndarray:
    """The ρ history of a cached PMGA run, rerun in-process when the entry predates it."""

    try:
        return load_rho_history(run_dir)
    except ValueError:
        return np.asarray(rho_history(run_config(config).result.history), dtype=float)


def reproduce_figures(table: str = "figures", **options: Any) -> str:
    """Run (or reuse from ``out_dir/cache``) every run the figures need and write
    ``out_dir/figures/FIG.png``; returns one line per figure saying what it shows.

    Called like :func:`mopg.experiments.tables.reproduce` (``table`` must be ``"figures"``);
    ``seeds`` is ignored, each figure draws one run (seed 0) per algorithm. ``only``: the
    figures whose name contains one of the strings (e.g. ``fig7``). ``workers``, ``backend``,
    ``address``, ``progress`` and ``fresh`` go to :func:`~mopg.experiments.tables.run_many`."""

    out_dir = options.get("out_dir", "runs")
    only: Sequence[str] = options.get("only", ())
    address = options.get("address")
    run_options = {k: options[k] for k in ("workers", "backend", "progress", "fresh")
                   if k in options}  # fmt: skip
    if table != "figures":
        raise ValueError(f"reproduce_figures draws 'figures', not {table!r}")

    figs = [f for f in FIGURES if not only or any(o.lower() in f for o in only)]
    if not figs:
        raise ValueError(f"--only matches no figure; figures: {', '.join(FIGURES)}")
    configs = figure_configs()
    names = list(dict.fromkeys(n for f in figs for n in _RUNS_OF[f]))
    cache = Path(out_dir) / "cache"
    joins = {} if address is None else {"address": address}  # an existing Ray cluster
    summaries = run_many([configs[n] for n in names], cache_dir=cache, **run_options, **joins)
    # the summaries run_many returns are measured against the current reference front (a cached
    # run measured against an earlier one is measured again); the saved fronts are the runs'
    runs = {
        n: dataclasses.replace(load_run(cache / config_key(configs[n])), summary=summary)
        for n, summary in zip(names, summaries, strict=True)
    }
    lines = []
    for f in figs:
        if f.startswith("fig6"):
            fig, note = _fig6(f, runs[_RUNS_OF[f][0]])
        elif f == "fig7b":
            fig, note = _fig7b(runs["pmga3"])
        elif f.startswith("fig7"):
            name = _RUNS_OF[f][0]
            run = runs[name]
            fig, note = _fig7_iterations(f, run, _rho_history(run.path, configs[name]))
        else:
            fig, note = _fig8([runs[n] for n in _RUNS_OF[f]])
        path = save_figure(fig, Path(out_dir) / "figures" / f"{f}.png")
        lines.append(f"{path}: {note}")
    return "\n".join(lines)
