"""The paper's tables as data: each row a :class:`Cell`, the tables :data:`TABLES` of cells,
and the run configurations of a cell (:func:`cell_configs`; docs/methods.md §13)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

from mopg.experiments.configs import resolve

try:
    import tomllib
except ModuleNotFoundError:  # Python 3.10
    import tomli as tomllib

#: The numbers the paper reports, as printed (``paper.toml`` beside this module).
PAPER: dict[str, Any] = tomllib.loads(
    (Path(__file__).with_name("paper.toml")).read_text(encoding="utf-8")
)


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
_T3_VALUES = tuple(int(v) for v in PAPER["table3"]["values"])
_T3_SETS = ("integration=monte_carlo", "quadrature=", "alpha=0.1", "alpha_decay=0",
            "target_loss=5e-4", "iterations=1000")  # fmt: skip
_T3_PAPER = {row: tuple(tuple(v) for v in values) for row, values in PAPER["table3"].items()
             if row != "values"}  # fmt: skip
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
    # beyond the paper: parameter-space exploration, its preset (docs/methods.md §17)
    cells.append(Cell(
        "parameter exploration, reuse, preset (10 nodes × 2 antithetic pairs × 50 steps)",
        "lqg2", "pmga", "sampled", 10, {"iterations": "-", "samples": "-"},
        ("exploration=parameter", "target_loss=5e-4", "iterations=1000"),
    ))  # fmt: skip
    return cells


def _table1() -> list[Cell]:
    cells = []
    for key, (loss, iterations, solutions) in PAPER["table1"].items():
        alg, setting, q = key.split()
        paper = {"loss": loss, "iterations": iterations, "solutions": solutions}
        cells.append(table1_cell(alg, setting, int(q), paper))
    # beyond the paper: parameter-space exploration, the sampled presets (docs/methods.md §17)
    none = {"loss": "-", "iterations": "-", "solutions": "-"}
    cells += [Cell(f"parameter exploration, {alg.upper()} apx. 2-obj", "lqg2", alg, "sampled", 10,
                   none, ("exploration=parameter",)) for alg in ("ra", "pfa")]  # fmt: skip
    return cells


#: Table II's rows with parameter-space exploration (docs/methods.md §17): those with a preset
PARAMETER_TABLE2: tuple[tuple[str, int], ...] = (
    ("ra", 2), ("pfa", 2), ("pmga", 2), ("ra", 3), ("pfa", 3), ("pmga", 3),
)  # fmt: skip


def _table2() -> list[Cell]:
    cells = [table2_cell(key.split()[0], int(key.split()[1]), *values)
             for key, values in PAPER["table2"].items()]  # fmt: skip
    none = {"loss": "-", "iterations": "-", "solutions": "-"}
    cells += [Cell(f"policy-class limit {q}-obj", f"dam{q}", "limit", "sampled", 1, none,
                   reference=True) for q in (2, 3)]  # fmt: skip
    # beyond the paper: parameter-space exploration, each (algorithm, domain)'s preset
    cells += [Cell(f"parameter exploration, {alg.upper()} {q}-obj", f"dam{q}", alg, "sampled", 10,
                   none, ("exploration=parameter",)) for alg, q in PARAMETER_TABLE2]  # fmt: skip
    return cells


#: Beyond the paper: MO-MuJoCo fronts scored by MORL-Baselines' evaluation protocol (discounted
#: returns γ = 0.99 of the mean actions, 5 episodes a policy, hypervolume against −100 on every
#: objective; docs/methods.md §15), seeds 0-4, beside MORL-Baselines' published runs (openrlbenchmark's
#: final fronts re-scored by that protocol). Each cell's sets are its tuned preset: the domain
#: options it learned with, then the algorithm's ``exploration=parameter`` preset.
MUJOCO_PUBLISHED: dict[str, str] = {
    "mo-hopper-2d-v4": "GPI-PD 107,151 · GPI-LS 105,748 · CAPQL 78,863 · PGMORL 53,128",
    "mo-halfcheetah-v4": "GPI-LS 54,967 · GPI-PD 46,809 · CAPQL 46,368 · PGMORL 20,522",
    "mo-hopper-v4": "none re-scored (3 objectives; reference point (−100, −100, −100))",
}
#: The v5 twins of the published runs' ids (MO-Gymnasium's v5 bodies: the energy scored without
#: v4's factor 0.1 on the half-cheetah); MORL-Baselines' published runs are on v4 only
MUJOCO_V5: dict[str, str] = {
    "mo-hopper-2d-v4": "mo-hopper-2obj-v5",
    "mo-halfcheetah-v4": "mo-halfcheetah-v5",
    "mo-hopper-v4": "mo-hopper-v5",
}
_PUBLISHED_V5: dict[str, str] = {
    "mo-hopper-2obj-v5": "none published (MORL-Baselines' runs are on v4)",
    "mo-halfcheetah-v5": "none published (MORL-Baselines' runs are on v4)",
    "mo-hopper-v5": "none published (3 objectives; reference point (−100, −100, −100))",
}
_LEARNING_OPTIONS = (  # the domain options the bodies' presets were tuned with
    "domain.obs_norm=running",
    "domain.returns=discounted",
    "domain.horizon=300",
    "domain.workers=auto",
)
_MUJOCO_SETS: dict[str, tuple[str, ...]] = {
    "mo-hopper-2d-v4": _LEARNING_OPTIONS,
    "mo-halfcheetah-v4": _LEARNING_OPTIONS,
    "mo-hopper-v4": _LEARNING_OPTIONS,
}


#: The (algorithm, env) pairs of the MuJoCo table beyond RA's: those with a preset (chosen on
#: seeds 100 and above)
MUJOCO_MORE: tuple[tuple[str, str], ...] = (
    ("pfa", "mo-hopper-2d-v4"), ("pmga", "mo-hopper-2d-v4"),
    ("pfa", "mo-halfcheetah-v4"), ("pmga", "mo-halfcheetah-v4"),
    ("pfa", "mo-hopper-v4"), ("pmga", "mo-hopper-v4"),
)  # fmt: skip


def _mujoco() -> list[Cell]:
    """Each (algorithm, v4 id) cell, then the same cells on the v5 twins (the same presets)."""
    pairs = [("ra", env) for env in _MUJOCO_SETS] + list(MUJOCO_MORE)
    cells = []
    for version in ("v4", "v5"):
        for alg, env in pairs:
            env_id = env if version == "v4" else MUJOCO_V5[env]
            published = (MUJOCO_PUBLISHED if version == "v4" else _PUBLISHED_V5)[env_id]
            cells.append(Cell(f"{alg.upper()} parameter, {env_id}", f"gym:{env_id}", alg,
                              "sampled", 5, {"hypervolume": published},
                              (*_MUJOCO_SETS[env], "exploration=parameter", "morl_eval=true")))  # fmt: skip
    return cells


TABLES: dict[str, list[Cell]] = {"table1": _table1(), "table2": _table2(), "table3": table3_cells(),
                                 "mujoco": _mujoco()}  # fmt: skip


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
    for seed in range(n):  # the command line's route: presets follow the cell's sets
        rc = resolve(cell.domain, cell.algorithm, setting=cell.setting, seed=seed, sets=cell.sets)
        rc.domain.close()
        out.append(rc.to_dict())
    return out
