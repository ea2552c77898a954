"""Run one configuration: config → Result → metrics against the domain's reference front."""

from __future__ import annotations

import platform
import time
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from mopg import __version__, metrics
from mopg.experiments.configs import algorithm_spec, build_domain, typed
from mopg.io import front_csv, to_json, write_files_atomically
from mopg.results import Result


@dataclass(frozen=True)
class RunOutput:
    config: dict[str, Any]
    result: Result
    summary: dict[str, Any]


def evaluate_front(domain: Any, J: np.ndarray) -> dict[str, Any]:
    """Loss, hypervolume and IGD of a front ``J[n, q]`` (docs/methods.md §12) against the
    domain's reference front, plus its non-dominated size."""
    nd = metrics.nondominated(J) if len(J) else J
    out: dict[str, Any] = {"solutions": len(nd)}
    ref = domain.reference_front()
    if ref is not None and len(nd):
        weights, Jref = ref
        out["loss"] = metrics.loss(nd, Jref, weights)
        out["igd"] = metrics.igd(nd, Jref)
        out["reference_points"] = len(Jref)
    else:
        out["loss"] = None
        out["igd"] = None
    if domain.utopia is None or domain.antiutopia is None:  # a gym domain that defines none
        out.update(hypervolume=None, hypervolume_method=None, utopia=None, antiutopia=None)
        return out
    out["hypervolume"] = (
        metrics.hypervolume(nd, utopia=domain.utopia, antiutopia=domain.antiutopia)
        if len(nd)
        else 0.0
    )
    out["hypervolume_method"] = "exact" if J.shape[1] <= metrics.EXACT_HV_MAX_Q else "approx"
    out["utopia"] = np.asarray(domain.utopia).tolist()
    out["antiutopia"] = np.asarray(domain.antiutopia).tolist()
    return out


def run_config(config: dict[str, Any]) -> RunOutput:
    """Run the algorithm a (validated) configuration names and measure its front."""
    domain, cfg = typed(config, build_domain(config))
    spec = algorithm_spec(config["algorithm"]["name"])
    seed = int(config["seed"])
    t0 = time.perf_counter()
    result = spec.run(domain, cfg, setting=config["setting"], seed=seed)
    wall = time.perf_counter() - t0
    if spec.evaluates:
        structure = str(result.extra.get("structure", "policy"))
        J = np.asarray(domain.evaluate(result.theta, cfg, seed=seed, structure=structure))
        result = replace(result, J=J, extra={**result.extra, "learning_J": result.J})
    measured = evaluate_front(domain, result.J)
    summary = {
        "domain": config["domain"]["name"],
        "algorithm": spec.name,
        "setting": config["setting"],
        "seed": int(config["seed"]),
        "loss": measured["loss"],
        "hypervolume": measured["hypervolume"],
        "hypervolume_method": measured["hypervolume_method"],
        "igd": measured["igd"],
        "iterations": int(result.iterations),
        "samples": int(result.samples),
        "solutions": measured["solutions"],
        "points_written": result.n_solutions,
        "wall_seconds": wall,
        "utopia": measured["utopia"],
        "antiutopia": measured["antiutopia"],
        "reference_points": measured.get("reference_points"),
        "config": config,
        "mopg_version": __version__,
        "python": platform.python_version(),
        "numpy": np.__version__,
    }
    return RunOutput(config=config, result=result, summary=summary)


def write_run(out_dir: str | Path, output: RunOutput) -> Path:
    """Write ``result.json`` and ``front.csv`` atomically into ``out_dir``."""
    res = output.result
    files = {
        "result.json": to_json(output.summary) + "\n",
        "front.csv": front_csv(res.J, res.theta),
    }
    if "manifold" in res.extra:  # a continuous front: keep φ_ρ so it can be queried at any t
        from mopg.fronts import MANIFOLD_FILE, manifold_record

        files[MANIFOLD_FILE] = to_json(manifold_record(res.extra, output.config)) + "\n"
    return write_files_atomically(out_dir, files)
