"""Run one configuration: config → Result → metrics against the domain's reference front.

Before a run starts its memory budget is checked (:func:`check_budget`); while it runs every
estimate its algorithm asks of the domain's oracle is checked for size (before the rollout) and
for finiteness after it (:func:`check_estimate`: a diverging LQG policy stops with the
unstable-gain error of docs/methods.md §1). :func:`write_run` writes a run directory whole
(:func:`mopg.io.write_directory_atomically`).
"""

from __future__ import annotations

import hashlib
import os
import platform
import re
import sys
import time
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from mopg import __version__, metrics
from mopg.experiments.configs import algorithm_spec, build_domain, typed
from mopg.io import MANIFEST_FILE, front_csv, to_json, write_directory_atomically
from mopg.results import Result

#: The files of a run directory (:func:`write_run`).
RUN_FILES = ("result.json", "front.csv", "manifold.json", MANIFEST_FILE)
#: Plots of a run (``mopg plot``) that may sit in its directory and go when it is replaced.
_PLOT_RE = re.compile(r"^fronts?\.(png|svg|pdf)$")


class BudgetError(ValueError):
    """A run or an evaluation that needs more memory than the machine has."""


class DivergenceError(ArithmeticError):
    """Estimates that became non-finite: the policy diverged."""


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
    ref = domain.reference_front()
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
    from mopg.simplex import simplex_grid

    ref = getattr(domain, "ref_point", None)
    out: dict[str, Any] = {
        "hypervolume_ref": None if ref is None else metrics.hypervolume_ref(nd, ref),
        "ref_point": None if ref is None else np.asarray(ref, dtype=float).tolist(),
    }
    if getattr(domain, "cannot_move", None) is None:  # keep the built-in domains' summaries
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
    diagnose = getattr(domain, "cannot_move", None)
    if diagnose is not None:
        flags.update(diagnose())
    return flags


def _domain_notes(domain: Any, algorithm: str, result: Result) -> dict[str, Any]:
    """Summary fields of domains that keep run state (gym: observation statistics, vertex
    policies, setup samples) and the ``cannot_move`` flags, with a one-line warning on stderr."""
    state = getattr(domain, "run_state", None)
    if state is None:
        return {}
    notes: dict[str, Any] = {"domain_state": state()}
    flags = cannot_move_flags(domain, algorithm, result)
    notes["cannot_move"] = flags or None
    if flags:
        print(f"mopg: warning: {domain.name} {algorithm} cannot move: "
              + "; ".join(str(v) for v in flags.values())
              + " (try a larger sigma, obs_norm, more episodes or another theta0)",
              file=sys.stderr)  # fmt: skip
    return notes


def memory_limit() -> int | None:
    """Bytes of memory this machine has (physical memory, or a smaller cgroup limit); ``None``
    when unknown."""
    total: int | None = None
    try:
        total = int(os.sysconf("SC_PAGE_SIZE")) * int(os.sysconf("SC_PHYS_PAGES"))
    except (ValueError, OSError, AttributeError):
        pass
    for name in ("/sys/fs/cgroup/memory.max", "/sys/fs/cgroup/memory/memory.limit_in_bytes"):
        try:
            text = Path(name).read_text().strip()
        except OSError:
            continue
        if text.isdigit() and (total is None or int(text) < total):
            total = int(text)
    return total


def rollout_bytes(
    policies: int,
    episodes: int,
    *,
    n_obj: int,
    dim: int,
    hessian: bool = False,
    contributions: bool = False,
) -> int:
    """A lower bound of the memory one batched rollout (``mopg.estimators.rollout``) holds at
    once: for each of the ``policies × episodes`` episodes, ``8·2·(q + d)`` bytes (returns and
    states, score sum and per-step score), ``8·2·d²`` more with the Hessian estimator (its sum
    and per-step term) and ``8·q·d`` with per-episode gradient terms."""
    per = (
        2 * (n_obj + dim)
        + (2 * dim * dim if hessian else 0)
        + (n_obj * dim if contributions else 0)
    )
    return 8 * int(policies) * int(episodes) * per


def _size(n: float) -> str:
    for unit in ("B", "KiB", "MiB", "GiB", "TiB", "PiB"):
        if n < 1024 or unit == "PiB":
            return f"{n:.1f} {unit}" if unit != "B" else f"{int(n)} B"
        n /= 1024
    raise AssertionError  # pragma: no cover


def check_memory(nbytes: int, what: str) -> None:
    """Raise :class:`BudgetError` when ``nbytes`` exceed :func:`memory_limit`."""
    limit = memory_limit()
    if limit is not None and nbytes > limit:
        raise BudgetError(
            f"{what} needs at least {_size(nbytes)} of memory, more than this machine has "
            f"({_size(limit)}); use fewer episodes"
        )


def check_budget(domain: Any, cfg: Any) -> None:
    """Refuse, before it starts, a run whose sampling protocol cannot fit in memory: one policy's
    gradient estimate (``episodes``) or evaluation (``eval_episodes``)."""
    for key, what in (("episodes", "a gradient estimate"), ("eval_episodes", "an evaluation")):
        n = getattr(cfg, key, None)
        if isinstance(n, int) and not isinstance(n, bool):
            check_memory(rollout_bytes(1, n, n_obj=domain.n_obj, dim=1), f"{what} of {key}={n}")


def check_estimate(domain: Any, theta: np.ndarray, structure: str, est: Any) -> None:
    """Raise a one-line error when an estimate holds nan or inf: the unstable-gain error when the
    domain can tell (the LQG's ``check_stable``, docs/methods.md §1), else :class:`DivergenceError`."""
    arrays = [
        a for a in (est.J, getattr(est, "DJ", None), getattr(est, "HJ", None)) if a is not None
    ]
    if all(np.isfinite(a).all() for a in arrays):
        return
    theta = np.atleast_2d(np.asarray(theta, dtype=float))
    check, gain = getattr(domain, "check_stable", None), getattr(domain, "gain", None)
    if check is not None and gain is not None and structure in ("diagonal", "full"):
        check(gain(theta, structure))
    bad = [p for p in range(len(theta)) if not all(np.isfinite(a[p]).all() for a in arrays)]
    row = ", ".join(f"{v:.6g}" for v in theta[bad[0] if bad else 0])
    raise DivergenceError(
        f"the estimates became non-finite (nan or inf) at theta = [{row}]: the policy diverged; "
        "lower alpha or start from another theta0"
    )


class _GuardedOracle:
    """An oracle whose every call is checked: memory before a sampled rollout, finiteness after."""

    def __init__(self, oracle: Any, domain: Any, structure: str) -> None:
        self._oracle, self._domain, self._structure = oracle, domain, structure
        self._started = False

    def __getattr__(self, name: str) -> Any:
        if name.startswith("_"):
            raise AttributeError(name)
        value = getattr(self._oracle, name)
        if name == "replace":  # a copy with other options is guarded too

            def replace(**changes: Any) -> _GuardedOracle:
                return _GuardedOracle(value(**changes), self._domain, self._structure)

            return replace
        return value

    def __call__(
        self, theta: np.ndarray, *, order: int = 1, rng: np.random.Generator | None = None
    ) -> Any:
        episodes = getattr(self._oracle, "episodes", None)
        if not self._started:  # the start of a sampled LQG run: refuse an unstable gain
            self._started = True
            check, gain = (
                getattr(self._domain, "check_stable", None),
                getattr(self._domain, "gain", None),
            )
            if isinstance(episodes, int) and check is not None and gain is not None:
                check(gain(np.atleast_2d(theta), self._structure))
        if isinstance(episodes, int):
            P = len(np.atleast_2d(theta))
            nbytes = rollout_bytes(
                P, episodes, n_obj=self._oracle.n_obj, dim=self._oracle.dim, hessian=order >= 2,
                contributions=order >= 1 and bool(getattr(self._oracle, "contributions", False)),
            )  # fmt: skip
            check_memory(nbytes, f"an estimate of {P} policies × {episodes} episodes")
        with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
            est = self._oracle(theta, order=order, rng=rng)
        check_estimate(self._domain, theta, self._structure, est)
        return est


class _GuardedDomain:
    """The domain as an algorithm sees it during :func:`run_config`: its oracles are guarded."""

    def __init__(self, domain: Any) -> None:
        self._domain = domain

    def __getattr__(self, name: str) -> Any:
        if name.startswith("__"):
            raise AttributeError(name)
        return getattr(self._domain, name)

    def oracle(self, *args: Any, **kwargs: Any) -> tuple[Any, str]:
        oracle, structure = self._domain.oracle(*args, **kwargs)
        return _GuardedOracle(oracle, self._domain, structure), structure


def run_config(config: dict[str, Any]) -> RunOutput:
    """Run the algorithm a (validated) configuration names and measure its front.

    The memory budget is checked first (:func:`check_budget`) and every oracle call is guarded
    (memory before, :func:`check_estimate` after); the numbers are those of the bare oracle.
    """
    domain, cfg = typed(config, build_domain(config))
    spec = algorithm_spec(config["algorithm"]["name"])
    seed = int(config["seed"])
    check_budget(domain, cfg)
    t0 = time.perf_counter()
    result = spec.run(_GuardedDomain(domain), cfg, setting=config["setting"], seed=seed)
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
        "reached_target": result.extra.get("reached_target"),
        "iterations_to_target": result.extra.get("iterations_to_target"),
        "samples_to_target": result.extra.get("samples_to_target"),
        "utopia": measured["utopia"],
        "antiutopia": measured["antiutopia"],
        "reference_points": measured.get("reference_points"),
        "reference_key": measured["reference_key"],
        "config": config,
        "mopg_version": __version__,
        "python": platform.python_version(),
        "numpy": np.__version__,
    }
    notes = _domain_notes(domain, spec.name, result)
    summary["structure"] = result.extra.get("structure")
    summary["hypervolume_kind"] = measured.get("hypervolume_kind")
    summary.update({k: measured[k] for k in ("hypervolume_ref", "ref_point", "sparsity",
                                             "expected_utility") if k in measured})  # fmt: skip
    if notes:
        summary["setup_samples"] = int(notes["domain_state"].get("setup_samples", 0))
        summary["samples"] += summary["setup_samples"]  # e.g. PMGA's vertex search on gym
    summary.update(notes)
    return RunOutput(config=config, result=result, summary=summary)


#: the summary fields :func:`evaluate_front` measures, which :func:`rescore` renews
FRONT_METRICS = ("solutions", "loss", "igd", "reference_points", "reference_key", "hypervolume",
                 "hypervolume_method", "hypervolume_kind", "utopia", "antiutopia",
                 "hypervolume_ref", "ref_point", "sparsity", "expected_utility")  # fmt: skip


def reference_changed(summary: dict[str, Any], domain: Any) -> bool:
    """Whether the run ``summary`` was measured against another reference front than
    ``domain``'s current one (or recorded none, while the domain has one)."""
    key = reference_key(domain.reference_front())
    return key is not None and summary.get("reference_key") != key


def rescore(summary: dict[str, Any], J: np.ndarray, domain: Any | None = None) -> dict[str, Any]:
    """``summary`` (a run's ``result.json``) with its front ``J`` (its ``front.csv``) measured
    against the domain's reference front as it is now, when the run was measured against
    another one (its ``reference_key`` differs, or it has none): the algorithm's output does not
    depend on the reference, so a more precise reference (e.g. the SDP front evaluated with more
    episodes, docs/sdp.md) needs no new run. ``rescored_from`` then records the run's key.
    Otherwise ``summary`` itself is returned."""
    domain = build_domain(summary["config"]) if domain is None else domain
    if not reference_changed(summary, domain):
        return summary
    measured = evaluate_front(domain, np.asarray(J, dtype=float))
    out = dict(summary)
    out.update({k: measured[k] for k in FRONT_METRICS if k in measured})
    out["rescored_from"] = summary.get("reference_key")
    return out


def reevaluate_run(
    run_dir: str | Path, *, episodes: int | None = None, seed: int = 0, deterministic: bool = False
) -> dict[str, Any]:
    """Evaluate again every policy of a run directory (``mopg evaluate RUN_DIR``) on the run's
    own domain, features, policy variance and saved domain state (gym observation statistics),
    with ``episodes`` episodes (default: the run's ``eval_episodes``) on the stream
    ``[seed, 1]``; with ``deterministic`` the mean action (gym domains)."""
    from mopg.plotting import load_run

    run = load_run(run_dir)
    domain, cfg = typed(run.config, build_domain(run.config))
    state = run.summary.get("domain_state")
    if state is not None and hasattr(domain, "load_state"):
        domain.load_state(state)
    changes: dict[str, Any] = {}
    if episodes is not None:
        if not hasattr(cfg, "eval_episodes"):
            raise ValueError(f"{domain.name} is evaluated exactly; --episodes does not apply")
        changes["eval_episodes"] = int(episodes)
    if deterministic:
        if not hasattr(cfg, "eval_deterministic"):
            raise ValueError("--deterministic applies to runs on gym:ENV_ID domains only")
        changes["eval_deterministic"] = True
    if changes:
        cfg = cfg.replace(**changes)
    structure = run.summary.get("structure")
    if structure is None:  # runs before the field: the LQG's gains by their size
        d, q = run.theta.shape[1], run.q
        structure = {q: "diagonal", q * q: "full"}.get(d, "policy") if domain.exact_structure \
            else "policy"  # fmt: skip
    J = np.asarray(domain.evaluate(run.theta, cfg, seed=seed, structure=structure))
    domain.close()
    out: dict[str, Any] = {"run": str(run_dir), "domain": run.summary["domain"],
                           "policies": len(J), "seed": seed}  # fmt: skip
    for key in ("eval_episodes", "eval_deterministic"):
        if hasattr(cfg, key):
            out[key] = getattr(cfg, key)
    out["J"] = J.tolist()
    out["J_saved"] = run.J.tolist()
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
        from mopg.fronts import MANIFOLD_FILE, manifold_record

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
