"""The paper's tables as data: each row a :class:`Cell`, the tables :data:`TABLES` of cells,
and the run configurations of a cell (:func:`cell_configs`; docs/methods.md §13)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from mopg.experiments.configs import apply_sets, default_config


@dataclass(frozen=True)
class Cell:
    """One row of a paper table: an algorithm on a domain in a setting, over ``seeds`` runs."""

    label: str
    domain: str
    algorithm: str
    setting: str
    seeds: int
    paper: dict[str, str]
    sets: tuple[str, ...] = ()
    #: when set, the cell is not run and this is printed instead (e.g. an impossible setting)
    skip: str = ""
    #: a reference row (e.g. the policy-class limit): its ``seeds`` runs whatever ``--seeds`` says
    reference: bool = False


def table1_cell(alg: str, setting: str, q: int, paper: dict[str, str]) -> Cell:
    seeds = 1 if setting == "exact" else 10
    short = "ex." if setting == "exact" else "apx."
    return Cell(f"{alg.upper()} {short} {q}-obj", f"lqg{q}", alg, setting, seeds, paper)


def table2_cell(alg: str, q: int, loss: str, iterations: str = "-", solutions: str = "-") -> Cell:
    paper = {"loss": loss, "iterations": iterations, "solutions": solutions}
    return Cell(f"{alg.upper()} {q}-obj", f"dam{q}", alg, "sampled", 10, paper)


#: Table III (paper §VI-C): sampled PMGA on the 2-objective LQG until the loss against the exact
#: weighted-sum front is below 5e-4, at most 1,000 iterations; one of #t (random points per
#: iteration), #episodes, #steps varied, the other two at 30. Preset chosen on seeds 100-102:
#: Monte-Carlo points, constant unit steps α = 0.1 (docs/methods.md §13).
_T3_VALUES = (1, 5, 10, 20, 30, 40, 50)
_T3_SETS = ("integration=monte_carlo", "quadrature=", "alpha=0.1", "alpha_decay=0",
            "target_loss=5e-4", "iterations=1000")  # fmt: skip
_T3_PAPER = {
    "#t": (("390.6 ± 50.0", "3.5 ± 0.5"), ("307.8 ± 37.9", "13.9 ± 1.7"),
           ("221.3 ± 32.9", "19.9 ± 3.0"), ("158.8 ± 9.4", "28.6 ± 1.7"),
           ("157.0 ± 20.4", "42.4 ± 5.5"), ("149.2 ± 21.9", "53.7 ± 7.9"),
           ("111.5 ± 9.7", "50.2 ± 4.4")),
    "#episodes": (("⊥", "⊥"),) * 4 + (("127.6 ± 11.0", "34.5 ± 3.0"), ("71.0 ± 4.5", "25.6 ± 1.6"),
                                      ("68.4 ± 5.0", "30.8 ± 2.2")),
    "#steps": (("⊥", "⊥"), ("155.2 ± 17.0", "7.0 ± 0.8"), ("185.9 ± 17.4", "16.7 ± 1.6"),
               ("135.3 ± 13.0", "24.4 ± 2.3"), ("139.1 ± 6.1", "37.6 ± 1.6"),
               ("157.2 ± 11.3", "56.6 ± 4.1"), ("162.5 ± 18.9", "73.1 ± 8.5")),
}  # fmt: skip
_T3_KEYS = {"#t": "n_points", "#episodes": "episodes", "#steps": "algorithm.horizon"}


def table3_cell(
    row: str, i: int, value: int, extra: tuple[str, ...] = (), prefix: str = ""
) -> Cell:
    sizes = {"n_points": 30, "episodes": 30, "algorithm.horizon": 30, _T3_KEYS[row]: value}
    paper = _T3_PAPER[row][i] if not prefix else ("-", "-")
    skip = "not run: the estimators need ≥ 2 episodes" if sizes["episodes"] < 2 else ""
    return Cell(
        f"{prefix}{row} = {value}", "lqg2", "pmga", "sampled", 10,
        {"iterations": paper[0], "samples": paper[1]},
        (*_T3_SETS, *extra, *(f"{k}={v}" for k, v in sizes.items())), skip,
    )  # fmt: skip


def table3_cells() -> list[Cell]:
    cells = [table3_cell(row, i, v) for row in _T3_PAPER for i, v in enumerate(_T3_VALUES)]
    reuse = ("reuse=importance", "reuse_iterations=6")
    # (#t ≤ 20: the weights cost O(#t² · #episodes · #steps · reuse_iterations) per iteration)
    cells += [
        table3_cell("#t", i, v, reuse, "reuse, ") for i, v in enumerate(_T3_VALUES) if v <= 20
    ]
    cells.append(Cell(
        "reuse, preset (10 trapezoid nodes × 5 episodes × 50 steps)", "lqg2", "pmga", "sampled",
        10, {"iterations": "-", "samples": "-"}, ("reuse=importance", "target_loss=5e-4",
                                                  "iterations=1000"),
    ))  # fmt: skip
    return cells


TABLES: dict[str, list[Cell]] = {
    "table1": [
        table1_cell("ra", "exact", 2, {"loss": "1.9888e-4", "iterations": "2,081",
                                       "solutions": "101"}),
        table1_cell("pfa", "exact", 2, {"loss": "5.6975e-5", "iterations": "288",
                                        "solutions": "161"}),
        table1_cell("ra", "sampled", 2, {"loss": "1.9868e-4 ± 3.75e-5", "iterations": "1,654 ± 125",
                                         "solutions": "94.6 ± 3.0"}),
        table1_cell("pfa", "sampled", 2, {"loss": "1.0202e-4 ± 2.61e-5", "iterations": "637 ± 56",
                                          "solutions": "406.3 ± 39.4"}),
        table1_cell("ra", "exact", 3, {"loss": "1.6921e-4", "iterations": "3,840",
                                       "solutions": "989"}),
        table1_cell("pfa", "exact", 3, {"loss": "4.0863e-4", "iterations": "2,317",
                                        "solutions": "943"}),
        table1_cell("ra", "sampled", 3, {"loss": "(not reported)", "iterations": "-",
                                         "solutions": "-"}),
        table1_cell("pfa", "sampled", 3, {"loss": "2.6447e-4 ± 3.15e-5",
                                          "iterations": "6,664 ± 140", "solutions": "2,302 ± 180"}),
        table1_cell("pmga", "exact", 2, {"loss": "4.2515e-4", "iterations": "46",
                                         "solutions": "∞"}),
        table1_cell("pmga", "sampled", 2, {"loss": "1.3178e-4 ± 7.92e-5", "iterations": "141",
                                           "solutions": "∞"}),
        table1_cell("pmga", "exact", 3, {"loss": "0.0045", "iterations": "141",
                                         "solutions": "∞"}),
        table1_cell("pmga", "sampled", 3, {"loss": "5.2849e-4 ± 3.39e-4", "iterations": "151",
                                           "solutions": "∞"}),
    ],
    "table2": [
        table2_cell("ra", 2, "0.1315 ± 0.0047", "974.5 ± 42.7", "12.1 ± 0.6"),
        table2_cell("pfa", 2, "0.1013 ± 0.0069", "347.5 ± 46.2", "55.1 ± 2.8"),
        table2_cell("ra", 3, "0.0218 ± 0.0010", "2,441 ± 125.9", "64.3 ± 0.4"),
        table2_cell("pfa", 3, "0.0224 ± 0.0018", "2,096 ± 330.2", "1126.7 ± 101.2"),
        table2_cell("mofqi", 2, "0.1870 ± 0.0090"),
        table2_cell("fqi", 2, "0.1910 ± 0.0100"),
        table2_cell("mofqi", 3, "0.0540 ± 0.0061"),
        table2_cell("fqi", 3, "0.0292 ± 0.0010"),
        table2_cell("pmga", 2, "0.0826 ± 0.0010", "401", "∞"),
        table2_cell("pmga", 3, "0.0216 ± 0.0005", "81", "∞"),
        *(Cell(f"policy-class limit {q}-obj", f"dam{q}", "limit", "sampled", 1,
               {"loss": "-", "iterations": "-", "solutions": "-"}, reference=True)
          for q in (2, 3)),
    ],
    "table3": table3_cells(),
}  # fmt: skip


def _selects(text: str, cell: Cell, table: str) -> bool:
    """``--only TEXT``: the cells whose label contains ``TEXT`` (any case); a ``TEXT`` that is a
    whole label of the table selects that cell alone ("FQI 3-obj" is not "MOFQI 3-obj")."""
    t = text.lower()
    if any(t == c.label.lower() for c in TABLES[table]):
        return t == cell.label.lower()
    return t in cell.label.lower()


def cell_configs(cell: Cell, seeds: int | None = None) -> list[dict[str, Any]]:
    if cell.skip:
        return []
    n = cell.seeds if seeds is None or cell.setting == "exact" or cell.reference else seeds
    out = []
    for seed in range(n):
        cfg = default_config(cell.domain, cell.algorithm, cell.setting, seed=seed)
        out.append(apply_sets(cfg, list(cell.sets)))
    return out
