"""Saved continuous fronts: reload a PMGA run and query policies and returns at any ``t``.

A PMGA run directory holds ``manifold.json`` (the manifold's description, the learned ``ρ``, the
indicator and the run's full config) beside ``result.json`` and ``front.csv``. ``load_front(DIR)``
rebuilds the manifold and the run's domain, so ``front.theta(t)`` gives ``φ_ρ(t)`` exactly and
``front.J(t)`` the returns of those policies — the exact closed form on the LQG (the same numbers
the run wrote), the evaluation protocol of docs/methods.md §2 by simulation on the reservoir.

``manifold.json`` also keeps ``rho_history``, the ``ρ`` after each accepted update (entry ``j``
after ``j`` updates, ``ρ0`` first, the final ``ρ`` last), so the front of any iteration can be
redrawn without rerunning: ``load_front(DIR, iteration=j)``, or :func:`load_rho_history`.
"""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from mopg.domains.gym import GymDomain
from mopg.experiments import bindings
from mopg.experiments.configs import from_dict
from mopg.experiments.manifolds import manifold as pmga_manifold
from mopg.io import MANIFEST_FILE, check_manifest
from mopg.manifolds import manifold_from_description
from mopg.params import Config

MANIFOLD_FILE = "manifold.json"


@dataclass(frozen=True)
class ContinuousFront:
    """A learned policy manifold ``θ = φ_ρ(t)`` with the domain it was learned on."""

    manifold: Any
    rho: np.ndarray
    domain: Any
    config: dict[str, Any]
    structure: str = "policy"
    #: the run's typed algorithm config (its evaluation protocol)
    params: Config | None = None

    @property
    def b(self) -> int:
        """Dimension of the generative space (``q − 1``)."""
        return int(self.manifold.b)

    def _t(self, t: Any) -> np.ndarray:
        t = np.asarray(t, dtype=float)
        if t.ndim == 0:
            t = t.reshape(1, 1)
        elif t.ndim == 1:
            t = t.reshape(-1, 1) if self.b == 1 else t.reshape(1, -1)
        if t.ndim != 2 or t.shape[1] != self.b:
            raise ValueError(f"t must have shape (N, {self.b}), got {np.shape(t)}")
        if not np.all(np.isfinite(t)):
            raise ValueError("t must be finite")
        if np.any(t < -1e-12) or np.any(t.sum(axis=1) > 1 + 1e-12):
            space = "[0, 1]" if self.b == 1 else f"the {self.b}-simplex (t >= 0, sum(t) <= 1)"
            raise ValueError(f"t must lie in {space}")
        return t

    def theta(self, t: Any) -> np.ndarray:
        """Policy parameters ``φ_ρ(t)``, shape ``(N, d)``."""
        return self.manifold.phi(self.rho, self._t(t))

    def J(self, t: Any, *, episodes: int = 10_000, seed: int = 0) -> np.ndarray:
        """Returns of the policies at ``t``: the domain's evaluation of the run (exact on the
        LQG; on sampled domains ``episodes`` episodes on the random stream ``[seed, 1]``)."""
        cfg = self.params if self.params is not None else from_dict(self.config).params
        if "eval_episodes" in cfg.keys():
            cfg = cfg.replace(eval_episodes=int(episodes))
        theta = self.theta(t)
        return bindings.evaluate(self.domain, theta, cfg, seed=seed, structure=self.structure)


def rho_history(history: Sequence[Mapping[str, Any]]) -> list[list[float]]:
    """The ``ρ`` of every entry of a PMGA ``Result.history`` that has one: ``ρ`` after ``j``
    accepted updates at index ``j`` (``ρ0`` first), the last iterate last (the written front's
    ``ρ`` unless the run averaged its iterates, ``average > 0``)."""
    return [np.asarray(h["rho"], dtype=float).tolist() for h in history if "rho" in h]


def manifold_record(
    result_extra: dict[str, Any],
    config: dict[str, Any],
    history: Sequence[Mapping[str, Any]] = (),
) -> dict[str, Any]:
    """The JSON record written as ``manifold.json`` for a run whose result has a manifold.

    ``rho_history`` comes from ``result_extra["rho_history"]`` when present, else from the
    result's ``history`` (see :func:`rho_history`); it is left out when neither has one.
    """
    record = {
        "manifold": result_extra["manifold"],
        "rho": np.asarray(result_extra["rho"], dtype=float).tolist(),
        "indicator": result_extra.get("indicator"),
        "structure": result_extra.get("structure"),
        "config": config,
    }
    rhos = result_extra.get("rho_history")
    rhos = rho_history(history) if rhos is None else np.asarray(rhos, dtype=float).tolist()
    if rhos:
        record["rho_history"] = rhos
    return record


def _read_record(run_dir: str | Path) -> dict[str, Any]:
    path = Path(run_dir) / MANIFOLD_FILE
    try:
        record = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ValueError(
            f"{str(run_dir)!r} holds no {MANIFOLD_FILE}: only PMGA runs have a continuous front"
        ) from None
    except (OSError, json.JSONDecodeError) as exc:
        raise ValueError(f"cannot read {str(path)!r}: {exc}") from None
    missing = [
        k for k in ("manifold", "rho", "config") if not isinstance(record, dict) or k not in record
    ]
    if (
        missing
        or not isinstance(record["config"], dict)
        or not isinstance(record["manifold"], dict)
    ):
        what = f"has no {missing[0]!r}" if missing else "has a malformed 'config' or 'manifold'"
        raise ValueError(
            f"{str(path)!r} is not a PMGA manifold record (it {what}); it is written by "
            "'mopg run DOMAIN pmga --out DIR'"
        )
    if (Path(run_dir) / MANIFEST_FILE).exists():  # written whole: manifold.json must be its own
        why = check_manifest(run_dir, required=[MANIFOLD_FILE])
        if why:
            raise ValueError(
                f"{str(path)!r} does not belong to the run in {str(run_dir)!r} ({why})"
            )
    return record


def load_rho_history(run_dir: str | Path) -> np.ndarray:
    """``ρ`` after each accepted update of a saved PMGA run, shape ``(updates + 1, k)``: row
    ``j`` after ``j`` updates, row 0 ``ρ0``, the last row the last iterate (with ``average > 0``
    the written front is at the average of the iterates, :func:`load_front` without
    ``iteration``)."""
    record = _read_record(run_dir)
    rhos = record.get("rho_history")
    if not rhos:
        raise ValueError(
            f"{str(Path(run_dir) / MANIFOLD_FILE)!r} keeps no rho_history (written by an older "
            "mopg); rerun the PMGA run to redraw its iterations"
        )
    return np.asarray(rhos, dtype=float).reshape(len(rhos), -1)


def load_front(run_dir: str | Path, iteration: int | None = None) -> ContinuousFront:
    """Reload the continuous front of a PMGA run directory written by ``mopg run ... pmga``.

    ``iteration=j`` gives the front after ``j`` accepted updates (``0``: ``ρ0``; negative
    counts from the end, ``-1`` the last iterate) from the saved ``rho_history``; without it, the
    written front (with ``average > 0``: at the average of the iterates).
    """
    record = _read_record(run_dir)
    rho = np.asarray(record["rho"], dtype=float)
    if iteration is not None:
        rhos = load_rho_history(run_dir)
        if not -len(rhos) <= iteration < len(rhos):
            raise ValueError(
                f"iteration {iteration} is out of range: {str(run_dir)!r} has iterations 0 to "
                f"{len(rhos) - 1}"
            )
        rho = rhos[iteration]
    config = record["config"]
    try:
        if not isinstance(config, dict) or not {"domain", "algorithm"} <= set(config):
            raise KeyError("config")
        run = from_dict(config)
        manifold = manifold_from_description(record["manifold"])
        structure = record.get("structure")
        if not structure:  # records before 2026-12-15; a gym manifold's points are policies
            gym = isinstance(run.domain, GymDomain)
            structure = "policy" if gym else pmga_manifold(run.domain, run.params)[1]
        structure = str(structure)
    except (KeyError, TypeError, IndexError, AttributeError) as exc:
        path = Path(run_dir) / MANIFOLD_FILE
        raise ValueError(f"{str(path)!r} is not a valid PMGA manifold record ({exc!r})") from None
    return ContinuousFront(manifold, rho, run.domain, config, structure, run.params)
