"""Pictures of Pareto fronts: ``mopg plot`` and the building blocks of the paper's figures.

Everything is drawn with matplotlib's object interface on an Agg canvas
(:class:`matplotlib.figure.Figure`, never :mod:`matplotlib.pyplot`), so it works headless and
leaves no global figure state behind. The image format follows the file suffix: ``.png``,
``.svg`` or ``.pdf``. Axes are returns ``J`` (rewards, maximised: up and right is better; both
paper domains have rewards ≤ 0, so ``J ≤ 0``).

Two objectives: one panel, fronts as points, PMGA's continuous fronts as curves in the order of
``t``. Three: a 3-D scatter plus the three pairwise projections. More: the pairwise projections.
"""

from __future__ import annotations

import argparse
import dataclasses
import io
import itertools
import re
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from mopg.experiments.configs import build_domain
from mopg.experiments.references import reference_front
from mopg.experiments.rundirs import RunFront, load_run
from mopg.io import write_bytes_atomically
from mopg.simulator import Named

__all__ = ["RunFront", "Series", "load_run", "plot_fronts", "plot_runs", "save_figure"]

IMAGE_SUFFIXES = (".png", ".svg", ".pdf")

#: the sign convention, printed under every plot
SIGN_NOTE = "Axes: returns J (rewards, maximised: higher is better)."

#: objective names by domain family (a domain may also define ``objective_names``)
_OBJECTIVE_NAMES: tuple[tuple[str, tuple[str, ...]], ...] = (
    (r"dam\d+", ("flooding", "irrigation", "hydropower", "downstream flooding")),
)

#: colour and marker per algorithm, so one algorithm looks the same in every figure
_STYLE = {
    "ra": ("tab:blue", "o"),
    "pfa": ("tab:orange", "s"),
    "pmga": ("tab:green", "o"),
    "mofqi": ("tab:red", "^"),
    "fqi": ("tab:purple", "v"),
    "ws": ("0.45", "."),
    "sdp": ("0.45", "D"),
}
_PALETTE = ("tab:blue", "tab:orange", "tab:green", "tab:red", "tab:purple", "tab:brown",
            "tab:pink", "tab:olive", "tab:cyan", "tab:gray")  # fmt: skip
#: colours of algorithms mopg does not style (e.g. benchmarks/peers.py's CAPQL), none of _STYLE's
_OTHER = ("tab:brown", "tab:pink", "tab:olive", "tab:cyan", "black")
REFERENCE_COLOR = "0.6"


@dataclass(frozen=True)
class Series:
    """One set of points ``J[n, q]`` in objective space and how to draw it.

    ``curve`` joins the points in their order (2 objectives; PMGA's fronts in the order of ``t``),
    with a marker every ``markevery`` points when set. ``text`` is written beside the point at
    fraction ``text_at`` of the series (e.g. the iteration number of a PMGA front).
    """

    J: np.ndarray
    label: str | None = None
    curve: bool = False
    color: str | None = None
    marker: str = "o"
    size: float = 16.0
    markevery: int | None = None
    linewidth: float = 1.6
    alpha: float = 1.0
    text: str | None = None
    text_at: float = 0.5
    zorder: float = 3.0


def check_image_path(path: str | Path) -> Path:
    """``path`` as a :class:`Path` if its suffix is an image format we write, else a ValueError."""
    p = Path(path)
    if p.suffix.lower() not in IMAGE_SUFFIXES:
        got = repr(p.suffix) if p.suffix else "no suffix"
        raise ValueError(
            f"cannot write an image to {str(p)!r} ({got}); use a file name ending in "
            f"{', '.join(IMAGE_SUFFIXES)}"
        )
    return p


def objective_names(domain_name: str, q: int, domain: Any = None) -> list[str]:
    """Axis labels ``J1 (name)`` for the ``q`` objectives of a domain (generic names when none
    are known: ``J1 (objective 1)``)."""
    names = domain.objective_names if isinstance(domain, Named) else None
    if names is None:
        for pattern, known in _OBJECTIVE_NAMES:
            if re.fullmatch(pattern, domain_name):
                names = known
                break
    names = list(names or [])
    return [
        f"J{i + 1} ({names[i]})" if i < len(names) else f"J{i + 1} (objective {i + 1})"
        for i in range(q)
    ]


def algorithm_style(algorithm: str, index: int = 0) -> tuple[str, str]:
    """``(colour, marker)`` of an algorithm (for unknown ones, e.g. a peer's, a colour by ``index``
    that no known algorithm has, and crosses)."""
    return _STYLE.get(algorithm, (_OTHER[index % len(_OTHER)], "X"))


# ------------------------------------------------------------------------------ drawing
def new_figure(width: float, height: float) -> Any:
    """A :class:`matplotlib.figure.Figure` on its own Agg canvas (no pyplot state)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width, height), layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def draw_series(ax: Any, s: Series, dims: Sequence[int]) -> None:
    """Draw one series on a 2-D (``dims`` of length 2) or 3-D axes."""
    J = np.atleast_2d(np.asarray(s.J, dtype=float))
    if J.shape[0] == 0:
        ax.plot([], [], label=s.label, color=s.color, marker=s.marker, linestyle="none")
        return
    cols = [J[:, d] for d in dims]
    if s.curve and len(dims) == 2:
        ax.plot(*cols, label=s.label, color=s.color, linewidth=s.linewidth, alpha=s.alpha,
                marker=s.marker if s.markevery else None, markevery=s.markevery,
                markersize=np.sqrt(s.size), zorder=s.zorder)  # fmt: skip
    else:
        ax.scatter(*cols, label=s.label, color=s.color, marker=s.marker, s=s.size,
                   alpha=s.alpha, zorder=s.zorder, linewidths=0,
                   **({"depthshade": False} if len(dims) == 3 else {}))  # fmt: skip
    if s.text and len(dims) == 2:
        i = round(s.text_at * (len(J) - 1))
        ax.annotate(
            s.text, (J[i, dims[0]], J[i, dims[1]]), xytext=(4, 4), textcoords="offset points",
            fontsize=8, color=s.color, zorder=s.zorder + 1,
            bbox={"boxstyle": "round,pad=0.15", "fc": "white", "ec": "none", "alpha": 0.8},
        )  # fmt: skip


def plot_fronts(
    series: Sequence[Series],
    *,
    q: int,
    names: Sequence[str],
    title: str,
    caption: str | None = None,
    size: tuple[float, float] | None = None,
    legend: bool = True,
) -> Any:
    """A figure of the ``series`` (drawn in order, so put the reference first): one panel for
    ``q = 2``, a 3-D scatter plus the pairwise projections for ``q = 3``, the pairwise
    projections for ``q > 3``. ``caption`` (with the sign convention) goes under the panels."""
    if q < 2:
        raise ValueError(f"fronts of {q} objective(s) cannot be plotted; need at least 2")
    pairs = list(itertools.combinations(range(q), 2))
    if q == 2:
        fig = new_figure(*(size or (6.6, 5.4)))
        axes = [fig.add_subplot(1, 1, 1)]
    elif q == 3:
        fig = new_figure(*(size or (10.5, 9.0)))
        grid = fig.add_gridspec(2, 2)
        ax3 = fig.add_subplot(grid[0, 0], projection="3d")
        axes = [ax3] + [fig.add_subplot(grid[r, c]) for r, c in ((0, 1), (1, 0), (1, 1))]
    else:
        ncols = 3
        nrows = -(-len(pairs) // ncols)
        fig = new_figure(*(size or (4.2 * ncols, 3.8 * nrows)))
        axes = [fig.add_subplot(nrows, ncols, i + 1) for i in range(len(pairs))]
    panels: list[tuple[Any, Sequence[int]]] = []
    if q == 3:
        panels.append((axes[0], (0, 1, 2)))
        panels += list(zip(axes[1:], pairs, strict=True))
    else:
        panels = list(zip(axes, pairs, strict=True)) if q > 2 else [(axes[0], (0, 1))]
    for ax, dims in panels:
        for s in series:
            draw_series(ax, s, dims)
        ax.set_xlabel(names[dims[0]], fontsize=9)
        ax.set_ylabel(names[dims[1]], fontsize=9)
        if len(dims) == 3:
            ax.set_zlabel(names[dims[2]], fontsize=9)
            ax.view_init(elev=22, azim=45)
        else:
            ax.grid(True, linewidth=0.4, alpha=0.5)
        ax.tick_params(labelsize=8)
    if legend and any(s.label for s in series):
        # the antiutopia corner (lower left) of a front of returns is empty
        axes[0 if q == 2 else 1].legend(fontsize=8, loc="lower left", framealpha=0.9,
                                        markerscale=1.3 if q == 2 else 2.0)  # fmt: skip
    fig.suptitle(title, fontsize=11)
    note = SIGN_NOTE if caption is None else f"{caption} {SIGN_NOTE}"
    fig.supxlabel(_wrap(note, 120 if q > 2 else 95), fontsize=8, color="0.25")
    return fig


def _wrap(text: str, width: int) -> str:
    import textwrap

    return "\n".join(textwrap.wrap(text, width))


def save_figure(fig: Any, path: str | Path, *, dpi: int = 100) -> Path:
    """Render ``fig`` to ``path`` (format from the suffix), atomically; the path written.

    Metadata that would change between runs (dates) is left out, so equal figures give equal
    files."""
    import matplotlib

    p = check_image_path(path)
    fmt = p.suffix.lower()[1:]
    metadata = {"png": {}, "svg": {"Date": None}, "pdf": {"CreationDate": None}}[fmt]
    buf = io.BytesIO()
    with matplotlib.rc_context({"svg.hashsalt": "mopg", "svg.fonttype": "none"}):
        fig.savefig(buf, format=fmt, dpi=dpi, metadata=metadata)
    data = _palette_png(buf.getvalue()) if fmt == "png" else buf.getvalue()
    try:
        return write_bytes_atomically(p, data)
    except OSError as exc:
        raise ValueError(f"cannot write {str(p)!r}: {exc.strerror or exc}") from None


def _palette_png(data: bytes) -> bytes:
    """The PNG re-encoded with a 256-colour palette (no dithering): plots have few colours, and
    this makes the files about three times smaller without a visible change."""
    from PIL import Image

    with Image.open(io.BytesIO(data)) as im:
        pal = im.convert("RGB").quantize(256, method=Image.Quantize.FASTOCTREE,
                                         dither=Image.Dither.NONE)  # fmt: skip
    out = io.BytesIO()
    pal.save(out, format="png")
    return out.getvalue()


def run_series(
    run: RunFront, index: int = 0, *, with_domain: bool = False, by_algorithm: bool = True
) -> Series:
    """How a run is drawn: its algorithm's colour and marker (``by_algorithm=False``: the
    ``index``-th palette colour, for several runs of one algorithm), PMGA's 2-objective front as
    a curve in the order of ``t`` (a marker every 1/20 of it)."""
    color, marker = algorithm_style(run.algorithm, index)
    if not by_algorithm:
        color = _PALETTE[index % len(_PALETTE)]
    curve = run.continuous and run.q == 2
    return Series(
        run.J, run.label(with_domain), curve=curve, color=color, marker=marker,
        size=6.0 if run.continuous and run.q > 2 else 16.0,
        markevery=max(1, len(run.J) // 20) if curve else None,
    )  # fmt: skip


def reference_series(config: dict[str, Any], q: int) -> Series | None:
    """The reference front of a run's domain (exact weighted sum on the LQG, SDP on the
    reservoir), drawn underneath in grey; ``None`` when the domain knows none."""
    name = str(config["domain"]["name"])
    try:
        domain = build_domain(config)
    except ImportError as exc:  # e.g. a gym: domain without mo-gymnasium installed
        raise ValueError(f"cannot build {name!r} for its reference front: {exc}") from None
    try:
        ref = reference_front(domain)
    finally:
        domain.close()
    if ref is None:
        return None
    J = np.asarray(ref[1], dtype=float)
    kind = {"lqg": "exact weighted-sum", "dam": "SDP"}.get(name[:3], "reference")
    label = f"{kind} front of {name} (reference)"
    if q == 2:
        order = np.argsort(J[:, 0])
        dense = len(J) > 60
        return Series(J[order], label, curve=True, color=REFERENCE_COLOR, marker="D",
                      markevery=None if dense else 1, size=12.0, linewidth=3.0 if dense else 1.2,
                      alpha=0.8, zorder=1.0)  # fmt: skip
    step = max(1, len(J) // 1500)  # a few thousand grey dots say nothing more, and weigh
    return Series(J[::step], label, color=REFERENCE_COLOR, marker=".", size=2.0, alpha=0.5,
                  zorder=1.0)  # fmt: skip


def morl_front(run: RunFront) -> RunFront:
    """``run`` with its returns under MORL-Baselines' protocol (the ``morl_eval`` block of its
    ``result.json``: every policy's discounted returns, docs/methods.md §15) in place of
    ``front.csv``'s, which for a gym run are its own evaluation's."""
    block = run.summary.get("morl_eval")
    if not isinstance(block, dict) or "J" not in block:
        raise ValueError(f"{str(run.path)!r} has no morl_eval block to plot; run it with "
                         "--set morl_eval=true")  # fmt: skip
    try:
        J = np.asarray(block["J"], dtype=float)
    except (TypeError, ValueError):
        J = np.empty(0)
    if J.ndim != 2 or J.shape[1] != run.q or not len(J) or not np.isfinite(J).all():
        raise ValueError(f"{str(run.path)!r}: its morl_eval block's J must be a non-empty list "
                         f"of rows of {run.q} finite returns; run it again with --set "
                         "morl_eval=true")  # fmt: skip
    return dataclasses.replace(run, J=J, theta=np.zeros((len(J), 0)))


def plot_runs(
    run_dirs: Sequence[str | Path],
    *,
    out: str | Path | None = None,
    reference: bool = False,
    morl: bool = False,
) -> Path:
    """Draw the fronts of run directories in one figure (``mopg plot``); the path written.

    The default ``out`` is ``RUN_DIR/front.png`` for one run, ``fronts.png`` for several.
    ``morl``: draw every run's returns under MORL-Baselines' protocol (:func:`morl_front`), the
    numbers a mopg gym run and a ``benchmarks/peers.py`` run are compared by.
    """
    if not run_dirs:
        raise ValueError("give at least one run directory")
    out_path = check_image_path(
        out if out is not None else (Path(run_dirs[0]) / "front.png" if len(run_dirs) == 1
                                     else Path("fronts.png"))
    )  # fmt: skip
    runs = [load_run(d) for d in run_dirs]
    if morl:
        runs = [morl_front(r) for r in runs]
    qs = {r.q for r in runs}
    if len(qs) > 1:
        listing = ", ".join(f"{str(r.path)!r} ({r.q})" for r in runs)
        raise ValueError(
            f"cannot plot fronts with different numbers of objectives together: {listing}"
        )
    q = qs.pop()
    domains = list(dict.fromkeys(r.domain for r in runs))
    series: list[Series] = []
    if reference:
        seen: list[dict[str, Any]] = []
        for r in runs:
            dom = r.config["domain"]
            if dom in seen:
                continue
            seen.append(dom)
            ref = reference_series(r.config, q)
            if ref is not None:
                series.append(ref)
    unique = len({r.algorithm for r in runs}) == len(runs)
    series += [
        run_series(r, i, with_domain=len(domains) > 1, by_algorithm=unique)
        for i, r in enumerate(runs)
    ]
    algos = ", ".join(dict.fromkeys(r.algorithm.upper() for r in runs))
    title = f"{', '.join(domains)}: {algos}"
    caption = None
    if reference and not any(s.zorder == 1.0 for s in series):
        caption = "No reference front is known for this domain."
    fig = plot_fronts(series, q=q, names=objective_names(domains[0], q), title=title,
                      caption=caption)  # fmt: skip
    return save_figure(fig, out_path)


# ------------------------------------------------------------------------------ command line
def add_plot_parser(sub: Any) -> argparse.ArgumentParser:
    """Register ``mopg plot`` on the command line's subparsers."""
    p = sub.add_parser(
        "plot",
        help="draw the fronts of run directories (PNG, SVG or PDF by suffix)",
        description="Draw the fronts of one or more run directories written by 'mopg run': "
        "2 objectives as points (PMGA's continuous fronts as curves), 3 as a 3-D scatter plus "
        "the pairwise projections. Axes are returns, maximised.",
    )
    p.add_argument("run_dirs", metavar="RUN_DIR", nargs="+", help="directories of 'mopg run'")
    p.add_argument(
        "--reference", action="store_true",
        help="draw the domain's reference front underneath (WS on the LQG, SDP on the reservoir)",
    )  # fmt: skip
    p.add_argument(
        "--out", metavar="FILE",
        help="image file, .png, .svg or .pdf (default RUN_DIR/front.png, or fronts.png)",
    )  # fmt: skip
    p.add_argument(
        "--morl", action="store_true",
        help="draw each run's returns under MORL-Baselines' protocol (its morl_eval block: "
        "discounted, 5 episodes) instead of front.csv; for gym runs beside benchmarks/peers.py's",
    )  # fmt: skip
    return p


def cmd_plot(args: argparse.Namespace) -> int:
    """``mopg plot``: write the image and print its path."""
    path = plot_runs(args.run_dirs, out=args.out, reference=args.reference, morl=args.morl)
    print(path)
    return 0
