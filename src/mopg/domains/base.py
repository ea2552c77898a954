"""The domain interface: everything the runner, the presets, PMGA, saved fronts and the command line
need to know about a domain, so that none of them branches on a domain's type.

A domain is a batched, stateless simulator (``reset``/``step``, docs/methods.md §4) plus:

* metadata — ``n_obj``, ``utopia``/``antiutopia`` (or ``None``), :meth:`reference_front`;
* which algorithms run on it and in which settings (:meth:`settings`), their defaults on this
  domain (:meth:`algorithm_defaults`) and the typed config of its sampling protocol
  (:meth:`protocol_config`);
* how a learner talks to it (:meth:`oracle`), how learned policies are measured
  (:meth:`evaluate`), PMGA's manifold (:meth:`manifold`) and one-policy evaluation for
  ``mopg evaluate`` (:meth:`policy_oracle`).

:class:`DomainBase` implements all of it for a simulator that supplies ``policy(sigma=...)`` and,
optionally, an exact oracle (``exact_oracle(structure)``); a new domain subclasses it and is
registered with :func:`mopg.domains.register_domain`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Literal, Protocol, runtime_checkable

import numpy as np

from mopg.config import Config, param

GRADIENT_ALGORITHMS = ("ra", "pfa", "pmga")
Estimator = Literal["reinforce", "gpomdp", "enac"]


class Simulator(Protocol):
    """The batched, stateless simulator (docs/methods.md §4): arrays in and out, batch axis first."""

    name: str

    @property
    def n_obj(self) -> int: ...
    @property
    def discount(self) -> float: ...
    @property
    def averaged(self) -> bool: ...
    @property
    def horizon(self) -> int: ...

    def reset(self, n: int, rng: np.random.Generator) -> np.ndarray: ...
    def step(
        self, s: np.ndarray, a: np.ndarray, rng: np.random.Generator
    ) -> tuple[np.ndarray, ...]:
        """``(s', r)``, or ``(s', r, done)`` for domains whose episodes can end early."""
        ...


@runtime_checkable
class Domain(Simulator, Protocol):
    """What every domain provides (see the module docstring)."""

    @property
    def utopia(self) -> np.ndarray | None: ...
    @property
    def antiutopia(self) -> np.ndarray | None: ...

    def options(self) -> dict[str, Any]:
        """The constructor options (the ``domain`` section of a run's config)."""
        ...

    def settings(self, algorithm: str) -> tuple[str, ...]:
        """Settings (``exact``/``sampled``) ``algorithm`` runs in here, first the default; ``()``
        when it does not run here."""
        ...

    def protocol_config(self, algorithm: str, setting: str) -> type[Config] | None:
        """The config class of the domain-specific part of a run (sampling, policy, evaluation),
        or ``None`` when the algorithm's own config is complete."""
        ...

    def algorithm_defaults(self, algorithm: str, setting: str) -> dict[str, Any]:
        """Defaults on this domain for fields of the algorithm's and the protocol's configs."""
        ...

    def reference_front(self) -> tuple[np.ndarray, np.ndarray] | None:
        """``(weights, J)`` of the reference front, or ``None`` when none is known."""
        ...

    def oracle(self, cfg: Any, setting: str, structure: str | None = None) -> tuple[Any, str]:
        """The oracle a gradient algorithm learns with, and the policy structure it uses."""
        ...

    def evaluate(self, theta: np.ndarray, cfg: Any, *, seed: int, structure: str) -> np.ndarray:
        """Returns ``J[n, q]`` of learned policies for the metrics (never the learning estimates)."""
        ...

    def manifold(self, cfg: Any) -> tuple[Any, str]:
        """PMGA's manifold for ``cfg`` and the policy structure of its points."""
        ...

    def policy_oracle(
        self, n_params: int, *, exact: bool, episodes: int, horizon: int | None
    ) -> tuple[Any, dict[str, Any]]:
        """An oracle for one policy of ``n_params`` parameters (``mopg evaluate``) and what to
        report about it; a one-line ``ValueError`` naming the accepted sizes otherwise."""
        ...

    def close(self) -> None: ...


@dataclass(frozen=True)
class SampledProtocol(Config):
    """Sampling protocol of a generic domain: fixed-σ linear-Gaussian policy on the domain's
    features, fresh episodes for evaluation."""

    estimator: Estimator = param("gpomdp", "gradient estimator (docs/methods.md §4)")
    episodes: int = param(100, "episodes per gradient estimate", ge=2)
    horizon: int | None = param(None, "steps per learning episode (null: the domain's)", ge=1)
    sigma: float = param(0.1, "standard deviation of the Gaussian policy", gt=0)
    eval_episodes: int = param(1000, "episodes per evaluation of a learned policy", ge=1)


class DomainBase:
    """Default implementation of :class:`Domain` for a simulator with ``policy(sigma=...)``.

    Subclasses set ``exact_structure`` to a structure name and implement
    ``exact_oracle(structure)`` when the domain has closed forms; ``theta0`` defaults to zeros.
    """

    #: structure name of the exact oracle's parameters, or None when there is no exact oracle
    exact_structure: str | None = None

    def exact_oracle(self, structure: str) -> Any:
        raise ValueError(f"{self.name} has no exact oracle; use --setting sampled")

    def options(self) -> dict[str, Any]:
        return {}

    def settings(self, algorithm: str) -> tuple[str, ...]:
        if algorithm not in GRADIENT_ALGORITHMS:
            return ()
        return ("exact", "sampled") if self.exact_structure is not None else ("sampled",)

    def protocol_config(self, algorithm: str, setting: str) -> type[Config] | None:
        return SampledProtocol if setting == "sampled" else None

    def algorithm_defaults(self, algorithm: str, setting: str) -> dict[str, Any]:
        if algorithm == "pmga" and self.utopia is not None and self.antiutopia is not None:
            return {"p_U": np.asarray(self.utopia, float).tolist(),
                    "p_AU": np.asarray(self.antiutopia, float).tolist()}  # fmt: skip
        return {}

    def reference_front(self) -> tuple[np.ndarray, np.ndarray] | None:
        return None

    def _sampling_policy(self, cfg: Any, structure: str) -> Any:
        """The policy the sampled setting learns with (``structure``: its parameterisation)."""
        del structure
        return self.policy(sigma=float(cfg.sigma))

    def oracle(self, cfg: Any, setting: str, structure: str | None = None) -> tuple[Any, str]:
        from mopg.oracles import SampledOracle

        structure = structure or self.exact_structure or "policy"
        if setting == "exact":
            return self.exact_oracle(structure), structure
        oracle = SampledOracle(
            self, self._sampling_policy(cfg, structure), episodes=cfg.episodes,
            horizon=cfg.horizon or self.horizon, estimator=cfg.estimator,
        )  # fmt: skip
        return oracle, structure

    def evaluate(self, theta: np.ndarray, cfg: Any, *, seed: int, structure: str) -> np.ndarray:
        if self.exact_structure is not None:
            return self.exact_oracle(structure)(theta, order=0).J
        from mopg.estimators import rollout

        batch = rollout(
            self, self._sampling_policy(cfg, structure), theta, episodes=cfg.eval_episodes,
            horizon=self.horizon, rng=np.random.default_rng([seed, 1]), scores=False,
        )  # fmt: skip
        self.close()
        return batch.returns.mean(1)

    def manifold(self, cfg: Any) -> tuple[Any, str]:
        from mopg.manifolds import PolynomialManifold

        if cfg.vertex_theta is None:
            raise ValueError(
                f"PMGA on {self.name} needs vertex_theta: one policy per objective at the "
                "manifold's vertices (e.g. single-objective optima found first)"
            )
        V = np.asarray(cfg.vertex_theta, dtype=float)
        structure = self.exact_structure or "policy"
        degree = cfg.degree
        manifold = PolynomialManifold(
            b=self.n_obj - 1, degree=degree, dim=V.shape[1], vertex_theta=V
        )
        return manifold, structure

    def policy_oracle(
        self, n_params: int, *, exact: bool, episodes: int, horizon: int | None
    ) -> tuple[Any, dict[str, Any]]:
        from mopg.oracles import SampledOracle

        if exact:
            if self.exact_structure is None:
                raise ValueError(f"{self.name} has no closed form; use --episodes N (Monte Carlo)")
            return self.exact_oracle(self.exact_structure), {"setting": "exact"}
        policy = self.policy()
        if n_params != policy.d:
            raise ValueError(f"--theta has {n_params} values; {self.name} takes {policy.d}")
        h = horizon or self.horizon
        oracle = SampledOracle(self, policy, episodes=episodes, horizon=h)
        return oracle, {"setting": "sampled", "episodes": episodes, "horizon": h}

    def close(self) -> None:
        """Release simulator resources (nothing for numpy domains)."""
