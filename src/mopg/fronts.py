"""Saved continuous fronts: reload a PMGA run and query policies and returns at any ``t``.

A PMGA run directory holds ``manifold.json`` (the manifold's description, the learned ``ρ``, the
indicator and the run's full config) beside ``result.json`` and ``front.csv``. ``load_front(DIR)``
rebuilds the manifold and the run's domain, so ``front.theta(t)`` gives ``φ_ρ(t)`` exactly and
``front.J(t)`` the returns of those policies — the exact closed form on the LQG (the same numbers
the run wrote), the evaluation protocol of SPEC §2 by simulation on the reservoir.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from mopg.domains import LQG, Reservoir, make_domain

MANIFOLD_FILE = "manifold.json"


@dataclass(frozen=True)
class ContinuousFront:
    """A learned policy manifold ``θ = φ_ρ(t)`` with the domain it was learned on."""

    manifold: Any
    rho: np.ndarray
    domain: Any
    config: dict[str, Any]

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
        """Returns of the policies at ``t``: exact on the LQG; on the reservoir, the evaluation
        protocol with ``episodes`` episodes and random stream ``[seed, 1]`` (the run's own)."""
        th = self.theta(t)
        if isinstance(self.domain, LQG):
            return self.domain.exact(th, "diagonal", order=0)[0]
        if isinstance(self.domain, Reservoir):
            sigma = float(self.config["algorithm"].get("sigma", 0.1))
            return self.domain.evaluate_policies(
                self.domain.policy(sigma=sigma), th, episodes=episodes,
                rng=np.random.default_rng([seed, 1]),
            )  # fmt: skip
        raise ValueError(f"no evaluator for domain {self.domain!r}")  # pragma: no cover


def manifold_record(result_extra: dict[str, Any], config: dict[str, Any]) -> dict[str, Any]:
    """The JSON record written as ``manifold.json`` for a run whose result has a manifold."""
    return {
        "manifold": result_extra["manifold"],
        "rho": np.asarray(result_extra["rho"], dtype=float).tolist(),
        "indicator": result_extra.get("indicator"),
        "config": config,
    }


def load_front(run_dir: str | Path) -> ContinuousFront:
    """Reload the continuous front of a PMGA run directory written by ``mopg run ... pmga``."""
    from mopg.algorithms.pmga import manifold_from_description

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
    options = {k: v for k, v in config["domain"].items() if k != "name"}
    domain = make_domain(config["domain"]["name"], **options)
    manifold = manifold_from_description(record["manifold"])
    return ContinuousFront(manifold, np.asarray(record["rho"], dtype=float), domain, config)
