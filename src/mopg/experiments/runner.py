"""Run one configuration: :class:`~mopg.experiments.configs.RunConfig` → Result → metrics against
the domain's reference front.

Before a run starts its memory budget is checked (:func:`~mopg.experiments.guards.check_budget`);
while it runs every estimate its algorithm asks of an oracle is guarded
(:mod:`mopg.experiments.guards`). ``wall_seconds`` times the algorithm alone: the gradient
algorithms' modules are imported with this one, before the clock starts (the fitted-Q and SDP
baselines import theirs inside their run, and a compiled kernel compiles on its first call).
:func:`write_run` writes a run directory whole (:func:`mopg.io.write_directory_atomically`).
"""

from __future__ import annotations

import copy
import functools
import hashlib
import importlib.metadata
import os
import platform
import re
import sys
import time
import warnings
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np
import numpy.ma  # numpy loads these two on first use: here, not inside a run's clock
import numpy.random

from mopg import __version__, metrics
from mopg.domains.gym import GymDomain, check_morl_protocol, morl_evaluate
from mopg.domains.lqg import LQG
from mopg.experiments import bindings
from mopg.experiments.algorithms import EVALUATED, RUNNERS
from mopg.experiments.configs import RunConfig, from_dict
from mopg.experiments.fronts import MANIFOLD_FILE, manifold_record
from mopg.experiments.guards import BudgetError, DivergenceError, check_budget
from mopg.experiments.references import reference_front
from mopg.experiments.rundirs import RunFront, load_run
from mopg.io import MANIFEST_FILE, code_digest, front_csv, to_json, write_directory_atomically
from mopg.results import Result
from mopg.simplex import simplex_grid
from mopg.simulator import Diagnosed, RefPoint, RunState

__all__ = ["BudgetError", "DivergenceError", "RunOutput", "run", "run_config", "write_run"]

#: The evaluation protocols of ``mopg evaluate RUN_DIR --protocol``: the run's own evaluation,
#: or MORL-Baselines' (gym runs; :func:`mopg.domains.gym.morl_evaluate`).
PROTOCOLS = ("mopg", "morl")

#: The files of a run directory (:func:`write_run`).
RUN_FILES = ("result.json", "front.csv", "manifold.json", MANIFEST_FILE)
#: Plots of a run (``mopg plot``) that may sit in its directory and go when it is replaced.
_PLOT_RE = re.compile(r"^fronts?\.(png|svg|pdf)$")


@dataclass(frozen=True)
class RunOutput:
    config: dict[str, Any]
    result: Result
    summary: dict[str, Any]


def reference_key(reference: tuple[np.ndarray, np.ndarray] | None) -> str | None:
    """A hash of a reference front ``(weights, J)`` (``None`` without one): stored with each
    run's loss, so that a run measured against an earlier reference is recognised
    (:func:`rescore`)."""
    if reference is None:
        return None
    h = hashlib.sha256()
    for a in reference:
        a = np.ascontiguousarray(a, dtype=float)
        h.update(str(a.shape).encode())
        h.update(a.tobytes())
    return h.hexdigest()[:16]


def evaluate_front(domain: Any, J: np.ndarray) -> dict[str, Any]:
    """Loss, hypervolume and IGD of a front ``J[n, q]`` (docs/methods.md §12) against the
    domain's reference front, plus its non-dominated size and the reference's
    :func:`reference_key`."""
    nd = metrics.nondominated(J) if len(J) else J
    out: dict[str, Any] = {"solutions": len(nd)}
    ref = reference_front(domain)
    out["reference_key"] = reference_key(ref)
    if ref is not None and len(nd):
        weights, Jref = ref
        out["loss"] = metrics.loss(nd, Jref, weights)
        out["igd"] = metrics.igd(nd, Jref)
        out["reference_points"] = len(Jref)
    else:
        out["loss"] = None
        out["igd"] = None
    out.update(_raw_metrics(domain, nd))
    if domain.utopia is None or domain.antiutopia is None:  # a gym domain that defines none
        # only a reference point is known (MuJoCo): report the raw hypervolume as hypervolume
        hv = out["hypervolume_ref"]
        out.update(hypervolume=hv, hypervolume_kind=None if hv is None else "ref_point",
                   hypervolume_method=None if hv is None else _hv_method(J), utopia=None,
                   antiutopia=None)  # fmt: skip
        return out
    out["hypervolume"] = (
        metrics.hypervolume(nd, utopia=domain.utopia, antiutopia=domain.antiutopia)
        if len(nd)
        else 0.0
    )
    out["hypervolume_kind"] = "normalised_box"
    out["hypervolume_method"] = _hv_method(J)
    out["utopia"] = np.asarray(domain.utopia).tolist()
    out["antiutopia"] = np.asarray(domain.antiutopia).tolist()
    return out


def _hv_method(J: np.ndarray) -> str:
    return "exact" if J.shape[1] <= metrics.EXACT_HV_MAX_Q else "approx"


def _raw_metrics(domain: Any, nd: np.ndarray) -> dict[str, Any]:
    """Metrics in raw units (docs/methods.md §12): the hypervolume from the domain's
    ``ref_point`` alone (``None`` when it has none), the sparsity and the expected utility over
    the weights ``simplex_grid(q, 10)`` (MORL-Baselines' conventions)."""
    ref = domain.ref_point if isinstance(domain, RefPoint) else None
    out: dict[str, Any] = {
        "hypervolume_ref": None if ref is None else metrics.hypervolume_ref(nd, ref),
        "ref_point": None if ref is None else np.asarray(ref, dtype=float).tolist(),
    }
    if not isinstance(domain, Diagnosed):  # keep the built-in domains' summaries
        return out
    out["sparsity"] = metrics.sparsity(nd)
    q = nd.shape[1] if nd.ndim == 2 else domain.n_obj
    out["expected_utility"] = metrics.expected_utility(nd, simplex_grid(q, 10)) if len(nd) else None
    return out


def cannot_move_flags(domain: Any, algorithm: str, result: Result) -> dict[str, Any]:
    """Why a run could not move (docs/methods.md §15): every RA chain stopped at its first
    iteration, PMGA made no update, and the domain's learning diagnostics (zero gradients,
    signal-to-noise ratios below 1). Empty when nothing is wrong."""
    flags: dict[str, Any] = {}
    steps = result.extra.get("steps")
    if algorithm == "ra" and steps is not None and len(steps) and not np.any(steps):
        flags["converged_at_start"] = "every direction stopped at its first iteration"
    if algorithm == "pmga" and int(result.iterations) == 0:
        flags["converged_at_start"] = "the manifold made no update"
    if isinstance(domain, Diagnosed):
        flags.update(domain.cannot_move())
    return flags


def _domain_notes(domain: Any, algorithm: str, result: Result) -> dict[str, Any]:
    """Summary fields of domains that keep run state (gym: observation statistics, vertex
    policies, setup samples) and the ``cannot_move`` flags, with a one-line warning on stderr."""
    if not isinstance(domain, RunState):
        return {}
    notes: dict[str, Any] = {"domain_state": domain.run_state()}
    flags = cannot_move_flags(domain, algorithm, result)
    notes["cannot_move"] = flags or None
    if flags:
        print(f"mopg: warning: {domain.name} {algorithm} cannot move: "
              + "; ".join(str(v) for v in flags.values())
              + " (try a larger sigma, obs_norm, more episodes or another theta0)",
              file=sys.stderr)  # fmt: skip
    return notes


#: The installed packages whose versions can change a run's numbers: the simulator of a gym domain
#: (Gymnasium, MO-Gymnasium, the MuJoCo bodies' physics), the compiled kernels, the indicators
_RECORDED_PACKAGES = ("scipy", "numba", "moocore", "gymnasium", "mo-gymnasium", "mujoco")


@functools.cache
def package_versions() -> dict[str, str]:
    """The versions of :data:`_RECORDED_PACKAGES` that are installed, for a run's summary: a
    MuJoCo front measured under one physics release may not be reproduced bit for bit under
    another, so the summary says which one made it. Read once per process, like
    :func:`mopg.io.code_digest` (a pool worker runs many runs; each read costs ~4 ms)."""
    out = {}
    for pkg in _RECORDED_PACKAGES:
        try:
            out[pkg] = importlib.metadata.version(pkg)
        except importlib.metadata.PackageNotFoundError:
            continue
    return out


@functools.cache
def cpu_paths() -> dict[str, Any]:
    """The CPU code paths a run's floating point takes: numpy's SIMD dispatch targets, the
    kernel family of numpy's BLAS, the CPU numba compiles for. The same keys whatever the process
    imported before (a Ray worker's summary is compared with a local run's). ``exp``, ``log`` and BLAS dot
    products differ in their last bits between such paths (AVX-512 against AVX2, say), and a
    chaotic run (a MuJoCo body's) can grow such bits into another front: two machines whose
    paths differ need not give the same digits (docs/results.md, "Reproducibility across
    machines"). Each probe that fails is left out: this is a record, never a reason to fail.
    Read once per process: none of it changes while the process lives."""
    out: dict[str, Any] = {}
    try:
        try:
            from numpy._core._multiarray_umath import __cpu_dispatch__, __cpu_features__
        except ImportError:  # numpy < 2
            from numpy.core._multiarray_umath import __cpu_dispatch__, __cpu_features__
        out["numpy_simd"] = [f for f in __cpu_dispatch__ if __cpu_features__.get(f)]
    except Exception:  # a record only
        pass
    try:
        import threadpoolctl

        with warnings.catch_warnings():  # e.g. its note on two OpenMP runtimes in one process
            warnings.simplefilter("ignore")
            info = threadpoolctl.threadpool_info()
        # numpy's own BLAS (the libraries loaded so far depend on what was imported before)
        blas = {f"{i['internal_api']} {i.get('architecture')}" for i in info
                if i.get("user_api") == "blas" and "numpy" in str(i.get("filepath", ""))}  # fmt: skip
        if blas:
            out["numpy_blas"] = sorted(blas)
    except Exception:  # a record only
        pass
    try:  # numba's target: its NUMBA_CPU_NAME, else the host's (without importing numba, ~1 s)
        import llvmlite.binding

        out["numba_cpu"] = os.environ.get("NUMBA_CPU_NAME") or llvmlite.binding.get_host_cpu_name()
    except Exception:  # a record only
        pass
    return out


def run_config(config: dict[str, Any]) -> RunOutput:
    """Run the algorithm a configuration mapping names (built once, :func:`~mopg.experiments.
    configs.from_dict`) and measure its front."""
    return run(from_dict(config))


def run(rc: RunConfig) -> RunOutput:
    """Run ``rc`` and measure its front.

    The memory budget is checked first (:func:`~mopg.experiments.guards.check_budget`) and every
    oracle call is guarded; the numbers are those of the bare oracle.
    """
    domain, cfg, seed, name = rc.domain, rc.params, rc.seed, rc.algorithm
    config = rc.to_dict()
    check_budget(domain, cfg, name)
    if getattr(cfg, "morl_eval", False):  # its dependency, before any learning
        check_morl_protocol(domain)
    # the code this run is made by, read before it learns: a source edited while a long run goes
    # on must not label it (the digest is read once per process, docs of mopg.io.code_digest)
    code = code_digest()
    # and the packages and CPU paths it runs on, before it learns: a probe cannot lose its result
    # (copies: the summary must not share the cached dicts)
    provenance = copy.deepcopy({"packages": package_versions(), "cpu_paths": cpu_paths()})
    t0 = time.perf_counter()
    result = RUNNERS[name](domain, cfg, setting=rc.setting, seed=seed)
    wall = time.perf_counter() - t0
    if name in EVALUATED:
        structure = str(result.extra.get("structure", "policy"))
        J = np.asarray(bindings.evaluate(domain, result.theta, cfg, seed=seed, structure=structure))
        result = replace(result, J=J, extra={**result.extra, "learning_J": result.J})
    measured = evaluate_front(domain, result.J)
    summary = {
        "domain": config["domain"]["name"],
        "algorithm": name,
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
        "reached_target": result.extra.get("reached_target"),
        "iterations_to_target": result.extra.get("iterations_to_target"),
        "samples_to_target": result.extra.get("samples_to_target"),
        "utopia": measured["utopia"],
        "antiutopia": measured["antiutopia"],
        "reference_points": measured.get("reference_points"),
        "reference_key": measured["reference_key"],
        "config": config,
        "mopg_version": __version__,
        "code_digest": code,
        "python": platform.python_version(),
        "numpy": np.__version__,
        **provenance,
    }
    notes = _domain_notes(domain, name, result)
    summary["structure"] = result.extra.get("structure")
    # parameter exploration; PMGA's gym vertex search
    for key in ("exploration", "hyper_sigma", "effective_sample_size", "vertex_seed"):
        if key in result.extra:
            summary[key] = result.extra[key]
    summary["hypervolume_kind"] = measured.get("hypervolume_kind")
    summary.update({k: measured[k] for k in ("hypervolume_ref", "ref_point", "sparsity",
                                             "expected_utility") if k in measured})  # fmt: skip
    if notes:
        summary["setup_samples"] = int(notes["domain_state"].get("setup_samples", 0))
        summary["samples"] += summary["setup_samples"]  # e.g. PMGA's vertex search on gym
    summary.update(notes)
    if getattr(cfg, "morl_eval", False):  # gym runs: MORL-Baselines' protocol beside (own stream)
        summary["morl_eval"] = morl_evaluate(domain, result.theta, seed=seed)
    return RunOutput(config=config, result=result, summary=summary)


#: the summary fields :func:`evaluate_front` measures, which :func:`rescore` renews
FRONT_METRICS = ("solutions", "loss", "igd", "reference_points", "reference_key", "hypervolume",
                 "hypervolume_method", "hypervolume_kind", "utopia", "antiutopia",
                 "hypervolume_ref", "ref_point", "sparsity", "expected_utility")  # fmt: skip


def reference_changed(summary: dict[str, Any], domain: Any) -> bool:
    """Whether the run ``summary`` was measured against another reference front than
    ``domain``'s current one (or recorded none, while the domain has one)."""
    key = reference_key(reference_front(domain))
    return key is not None and summary.get("reference_key") != key


def rescore(summary: dict[str, Any], J: np.ndarray, domain: Any | None = None) -> dict[str, Any]:
    """``summary`` (a run's ``result.json``) with its front ``J`` (its ``front.csv``) measured
    against the domain's reference front as it is now, when the run was measured against
    another one (its ``reference_key`` differs, or it has none): the algorithm's output does not
    depend on the reference, so a more precise reference (e.g. the SDP front evaluated with more
    episodes, docs/sdp.md) needs no new run. ``rescored_from`` then records the run's key.
    Otherwise ``summary`` itself is returned."""
    domain = from_dict(summary["config"]).domain if domain is None else domain
    if not reference_changed(summary, domain):
        return summary
    measured = evaluate_front(domain, np.asarray(J, dtype=float))
    out = dict(summary)
    out.update({k: measured[k] for k in FRONT_METRICS if k in measured})
    out["rescored_from"] = summary.get("reference_key")
    return out


def load_run_domain(run_dir: str | Path) -> tuple[RunFront, RunConfig, Any]:
    """``(saved, rc, domain)`` of a run directory: its :func:`~mopg.experiments.rundirs.load_run`
    record, its config and its domain, built once with the run's saved domain state (gym
    observation statistics, frozen); the caller closes the domain."""
    saved = load_run(run_dir)
    rc = from_dict(saved.config)
    domain = rc.domain
    state = saved.summary.get("domain_state")
    if state is not None and isinstance(domain, RunState):
        domain.load_state(state)
    return saved, rc, domain


def reevaluate_run(
    run_dir: str | Path,
    *,
    episodes: int | None = None,
    seed: int = 0,
    deterministic: bool = False,
    protocol: str = "mopg",
) -> dict[str, Any]:
    """Evaluate again every policy of a run directory (``mopg evaluate RUN_DIR``) on the run's
    own domain, features, policy variance and saved domain state (gym observation statistics),
    with ``episodes`` episodes (default: the run's ``eval_episodes``) on the stream
    ``[seed, 1]``; with ``deterministic`` the mean action (gym domains). ``protocol="morl"``
    (gym runs): MORL-Baselines' protocol instead (:func:`mopg.domains.gym.morl_evaluate`,
    ``episodes`` default 5, the block ``morl_eval=true`` adds to ``result.json``)."""
    if protocol not in PROTOCOLS:
        raise ValueError(f"unknown protocol {protocol!r}; expected one of {', '.join(PROTOCOLS)}")
    saved, rc, domain = load_run_domain(run_dir)
    if protocol == "morl":
        return _reevaluate_morl(saved, domain, episodes=episodes, seed=seed,
                                deterministic=deterministic)  # fmt: skip
    cfg = rc.params
    changes: dict[str, Any] = {}
    if episodes is not None:
        if "eval_episodes" not in cfg.keys():
            raise ValueError(f"{domain.name} is evaluated exactly; --episodes does not apply")
        changes["eval_episodes"] = int(episodes)
    if deterministic:
        if "eval_deterministic" not in cfg.keys():
            raise ValueError("--deterministic applies to runs on gym:ENV_ID domains only")
        changes["eval_deterministic"] = True
    if changes:
        cfg = cfg.replace(**changes)
    check_budget(domain, cfg, rc.algorithm)  # e.g. --episodes that cannot fit
    structure = saved.summary.get("structure")
    if structure is None:  # runs before the field: the LQG's gains by their size
        d, q = saved.theta.shape[1], saved.q
        structure = {q: "diagonal", q * q: "full"}.get(d, "policy") if isinstance(domain, LQG) \
            else "policy"  # fmt: skip
    J = np.asarray(bindings.evaluate(domain, saved.theta, cfg, seed=seed, structure=structure))
    domain.close()
    out: dict[str, Any] = {"run": str(run_dir), "domain": saved.summary["domain"],
                           "policies": len(J), "seed": seed}  # fmt: skip
    for key in ("eval_episodes", "eval_deterministic"):
        if key in cfg.keys():
            out[key] = getattr(cfg, key)
    out["J"] = J.tolist()
    out["J_saved"] = saved.J.tolist()
    return out


def _reevaluate_morl(
    saved: RunFront, domain: Any, *, episodes: int | None, seed: int, deterministic: bool
) -> dict[str, Any]:
    """:func:`reevaluate_run` with MORL-Baselines' protocol."""
    try:
        if not isinstance(domain, GymDomain):
            raise ValueError(f"--protocol morl applies to runs on gym:ENV_ID domains only; "
                             f"{saved.summary['domain']} is not one")  # fmt: skip
        if deterministic:
            raise ValueError("--deterministic does not apply to --protocol morl (it evaluates "
                             "the mean actions)")  # fmt: skip
        kw = {} if episodes is None else {"episodes": int(episodes)}
        block = morl_evaluate(domain, saved.theta, seed=seed, **kw)
    finally:
        domain.close()
    out: dict[str, Any] = {"run": str(saved.path), "domain": saved.summary["domain"]}
    out.update(block)
    out["J_saved"] = saved.J.tolist()
    return out


def replaceable_run_directory(path: Path) -> str | None:
    """``None`` when the existing directory ``path`` may be replaced by a run (it holds only a
    run's files, plots of it and temporaries), else why not."""
    try:
        names = sorted(p.name for p in path.iterdir())
    except OSError as exc:
        return f"cannot be read ({exc.strerror})"
    for name in names:
        if name in RUN_FILES or _PLOT_RE.match(name):
            continue
        if name.startswith(".") and name.endswith(".tmp"):
            continue
        return f"is not a mopg run directory (it holds {name!r}); name a new or empty directory"
    return None


def run_files(output: RunOutput) -> dict[str, str]:
    """The files of a run directory as ``name -> text``: ``result.json``, ``front.csv`` and, for
    a continuous front, ``manifold.json``."""
    res = output.result
    files = {
        "result.json": to_json(output.summary) + "\n",
        "front.csv": front_csv(res.J, res.theta),
    }
    if "manifold" in res.extra:  # a continuous front: keep φ_ρ so it can be queried at any t
        files[MANIFOLD_FILE] = (
            to_json(manifold_record(res.extra, output.config, res.history)) + "\n"
        )
    return files


def write_run(out_dir: str | Path, output: RunOutput) -> Path:
    """Write the run directory ``out_dir`` whole (its files and a manifest), replacing a previous
    run there as a whole, so it never mixes two runs; a directory holding anything else is
    refused (:func:`replaceable_run_directory`)."""
    return write_directory_atomically(
        out_dir, run_files(output), replaceable=replaceable_run_directory
    )
