"""Saved continuous fronts: reload a PMGA run and query policies and returns at any ``t``.

A PMGA run directory holds ``manifold.json`` (the manifold's description, the learned ``ρ``, the
indicator and the run's full config) beside ``result.json`` and ``front.csv``. ``load_front(DIR)``
rebuilds the manifold and the run's domain, so ``front.theta(t)`` gives ``φ_ρ(t)`` exactly and
``front.J(t)`` the returns of those policies — the exact closed form on the LQG (the same numbers
the run wrote), the evaluation protocol of docs/methods.md §2 by simulation on the reservoir.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from mopg.experiments.configs import build_domain, typed

MANIFOLD_FILE = "manifold.json"


@dataclass(frozen=True)
class ContinuousFront:
    """A learned policy manifold ``θ = φ_ρ(t)`` with the domain it was learned on."""

    manifold: Any
    rho: np.ndarray
    domain: Any
    config: dict[str, Any]
    structure: str = "policy"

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
        _, cfg = typed(self.config, self.domain)
        if hasattr(cfg, "eval_episodes"):
            cfg = cfg.replace(eval_episodes=int(episodes))
        return self.domain.evaluate(self.theta(t), cfg, seed=seed, structure=self.structure)


def manifold_record(result_extra: dict[str, Any], config: dict[str, Any]) -> dict[str, Any]:
    """The JSON record written as ``manifold.json`` for a run whose result has a manifold."""
    return {
        "manifold": result_extra["manifold"],
        "rho": np.asarray(result_extra["rho"], dtype=float).tolist(),
        "indicator": result_extra.get("indicator"),
        "structure": result_extra.get("structure"),
        "config": config,
    }


def load_front(run_dir: str | Path) -> ContinuousFront:
    """Reload the continuous front of a PMGA run directory written by ``mopg run ... pmga``."""
    from mopg.manifolds import manifold_from_description

    path = Path(run_dir) / MANIFOLD_FILE
    try:
        record = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ValueError(
            f"{str(run_dir)!r} holds no {MANIFOLD_FILE}: only PMGA runs have a continuous front"
        ) from None
    except (OSError, json.JSONDecodeError) as exc:
        raise ValueError(f"cannot read {str(path)!r}: {exc}") from None
    config = record["config"]
    domain = build_domain(config)
    manifold = manifold_from_description(record["manifold"])
    structure = str(record.get("structure") or domain.manifold(typed(config, domain)[1])[1])
    return ContinuousFront(
        manifold, np.asarray(record["rho"], dtype=float), domain, config, structure
    )
