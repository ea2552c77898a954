"""Markdown of the paper's tables: ours (mean ± sample std over seeds) beside the paper's
numbers (:func:`format_table` for Tables I-II, :func:`format_table3` for Table III,
:func:`format_mujoco` for the MO-MuJoCo fronts beside MORL-Baselines' published runs)."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from mopg.experiments.tables.cells import Cell


def _fmt(values: Sequence[float], kind: str) -> str:
    x = np.asarray([v for v in values if v is not None], dtype=float)
    if x.size == 0:
        return "-"
    if kind == "loss":
        return f"{x.mean():.4e}" if x.size == 1 else f"{x.mean():.4e} ± {x.std(ddof=1):.2e}"
    return f"{x.mean():,.1f}" if x.size == 1 else f"{x.mean():,.1f} ± {x.std(ddof=1):,.1f}"


def format_table(cells: Sequence[Cell], summaries: Sequence[Sequence[dict[str, Any]]]) -> str:
    """Markdown: ours (mean ± sample std over seeds) beside the paper's values."""
    lines = [
        "| cell | seeds | loss (mopg) | loss (paper) | iterations (mopg) | iterations (paper) "
        "| solutions (mopg) | solutions (paper) | samples (mopg) | wall s / run |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for cell, runs in zip(cells, summaries, strict=True):

        def get(key: str, runs: Sequence[dict[str, Any]] = runs) -> list[Any]:
            return [r[key] for r in runs]

        lines.append(
            f"| {cell.label} | {len(runs)} | {_fmt(get('loss'), 'loss')} | {cell.paper['loss']} "
            f"| {_fmt(get('iterations'), 'n')} | {cell.paper['iterations']} "
            f"| {_fmt(get('solutions'), 'n')} | {cell.paper['solutions']} "
            f"| {_fmt(get('samples'), 'n')} | {np.mean(get('wall_seconds')):.1f} |"
        )
    return "\n".join(lines)


def _samples_e5(values: Sequence[float]) -> str:
    x = np.asarray(values, dtype=float) / 1e5
    if x.size == 0:
        return "⊥"
    return f"{x.mean():.2f}" if x.size == 1 else f"{x.mean():.2f} ± {x.std(ddof=1):.2f}"


def format_table3(cells: Sequence[Cell], summaries: Sequence[Sequence[dict[str, Any]]]) -> str:
    """Markdown of Table III: iterations and samples (×10⁵) to reach the target loss, mean ±
    sample std over the runs that reached it, beside the paper's; ``⊥`` when no run did."""
    lines = [
        "| cell | reached | iterations (mopg) | iterations (paper) | samples ×10⁵ (mopg) "
        "| samples ×10⁵ (paper) | final loss (mopg) | wall s / run |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for cell, runs in zip(cells, summaries, strict=True):
        if cell.skip:
            lines.append(f"| {cell.label} | - | ⊥ ({cell.skip}) | {cell.paper['iterations']} "
                         f"| ⊥ | {cell.paper['samples']} | - | - |")  # fmt: skip
            continue
        hit = [r for r in runs if r.get("reached_target")]
        its = _fmt([r["iterations_to_target"] for r in hit], "n") if hit else "⊥"
        lines.append(
            f"| {cell.label} | {len(hit)}/{len(runs)} | {its} | {cell.paper['iterations']} "
            f"| {_samples_e5([r['samples_to_target'] for r in hit])} | {cell.paper['samples']} "
            f"| {_fmt([r['loss'] for r in runs], 'loss')} "
            f"| {np.mean([r['wall_seconds'] for r in runs]) if runs else 0.0:.1f} |"
        )
    return "\n".join(lines)


def best_forward_return(block: dict[str, Any]) -> float | None:
    """The largest undiscounted sum of objective 1 among the policies a ``morl_eval`` block
    scored (its ``sum`` part: episodes run to their end, at most the environment's 1,000 steps
    on the MuJoCo bodies) — the "best forward return" of docs/results.md's MuJoCo tables;
    ``None`` without undiscounted sums."""
    return max(row[0] for row in block["sum"]["J"]) if block.get("sum") else None


def format_mujoco(cells: Sequence[Cell], summaries: Sequence[Sequence[dict[str, Any]]]) -> str:
    """Markdown of the MO-MuJoCo table: per cell the ``morl_eval`` block of its runs
    (MORL-Baselines' protocol: hypervolume and expected utility of the discounted returns,
    cardinality), the best undiscounted sum of objective 1 on the front (``sum``: 5 episodes run
    to their end), the environment steps learned with and the wall time, mean ± sample std over
    the seeds, beside the published hypervolumes."""
    lines = [
        "| cell | seeds | HV (mopg) | HV (MORL-Baselines, published) | EUM | cardinality "
        "| best Σ objective 1, undiscounted | env steps | wall s / run |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for cell, runs in zip(cells, summaries, strict=True):
        blocks = [r.get("morl_eval") or {} for r in runs]

        def get(key: str, blocks: Sequence[dict[str, Any]] = blocks) -> list[Any]:
            return [b.get(key) for b in blocks]

        best = [best_forward_return(b) for b in blocks]
        lines.append(
            f"| {cell.label} | {len(runs)} | {_fmt(get('hypervolume'), 'n')} "
            f"| {cell.paper['hypervolume']} | {_fmt(get('eum'), 'n')} "
            f"| {_fmt(get('cardinality'), 'n')} | {_fmt(best, 'n')} "
            f"| {_fmt([r['samples'] for r in runs], 'n')} "
            f"| {np.mean([r['wall_seconds'] for r in runs]) if runs else 0.0:.1f} |"
        )
    return "\n".join(lines)
