"""Paper presets and runners of the gradient algorithms (RA, PFA) per domain and setting.

Every number here is a default a user can see with ``mopg run ... --show-config`` and change with
``--set``. Where the paper gives a setting it is used (θ0 of Fig. 6, the numbers of directions,
the reservoir learning protocol of SPEC §2); step sizes and tolerances are not printed in the paper
and were tuned on the exact LQG to meet Table I (see the issue notes for the measured figures).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from mopg.domains.lqg import LQG
from mopg.domains.reservoir import Reservoir
from mopg.oracles import ExactLQGOracle, Oracle, SampledOracle, lqg_policy
from mopg.results import Result
from mopg.simplex import simplex_grid

#: Reservoir policy start of the reference code: bias 50, radial weights (−50, 0, 0, 50), and the
#: logistic-variance parameter w = 1 with maximum variance τ = 50.
DAM_THETA0 = [50.0, -50.0, 0.0, 0.0, 50.0, 1.0]


def _lqg_theta0(q: int) -> list[float]:
    """``vec(−0.5 I)``: Fig. 6's start for RA and PFA."""
    return (-0.5 * np.eye(q)).reshape(-1, order="F").tolist()


def _is_gym(domain: Any) -> bool:
    return str(getattr(domain, "name", "")).startswith("gym:")


def _gym_defaults(domain: Any) -> dict[str, Any]:
    """gym:ENV_ID: θ0 = 0 (None) on the domain's features, fixed σ; learning and evaluation
    episodes have the domain's ``horizon`` (a domain option)."""
    del domain
    return {"theta0": None, "sigma": 0.1, "estimator": "gpomdp", "episodes": 100,
            "eval_episodes": 1000}  # fmt: skip


def _sampled_defaults(domain: Any) -> dict[str, Any]:
    if isinstance(domain, LQG):
        return {"estimator": "gpomdp", "episodes": 200, "horizon": domain.horizon}
    # reservoir learning protocol of RA/PFA (SPEC §2): 1,000 episodes x 10 steps, s0 ~ U(0, 160)
    return {
        "estimator": "gpomdp",
        "episodes": 1000,
        "horizon": 10,
        "penalty": "hinge",
        "normalise": True,
        "tau": 50.0,
        "eval_episodes": 10_000,
    }


def ra_defaults(domain: Any, setting: str) -> dict[str, Any]:
    """Defaults of RA (SPEC §6): 101 / 990 directions on the LQG, 21 / 66 on the reservoir."""
    q = domain.n_obj
    if isinstance(domain, LQG):
        cfg: dict[str, Any] = {
            "theta0": _lqg_theta0(q),
            "directions": {2: 100, 3: 43}.get(q, 10),
            "alpha": 0.002 if q == 2 else 0.0015,
            "tol": 1.0 if q == 2 else 0.5,
            "step_tol": 0.0,
            "max_iter": 1000,
            "normalize": False,
        }
        if setting == "sampled":
            cfg.update(tol=3.0, max_iter=300, **_sampled_defaults(domain))
            if q >= 3:
                # the sampled Pareto-direction norm at the front is ~16-25 (noise) with 100-200
                # episodes, far above any useful tol: run a fixed budget of 25 steps per chain
                cfg.update(tol=0.0, max_iter=25, episodes=100)
        return cfg
    if _is_gym(domain):
        return {
            "directions": {2: 20, 3: 10}.get(q, 5), "alpha": 0.1, "tol": 0.05, "step_tol": 0.0,
            "max_iter": 100, "normalize": True, **_gym_defaults(domain),
        }  # fmt: skip
    return {
        "theta0": list(DAM_THETA0),
        "directions": {2: 20, 3: 10}.get(q, 5),
        "alpha": 1.0,
        "tol": 0.05,
        "step_tol": 0.0,
        "max_iter": 100,
        "normalize": True,
        **_sampled_defaults(domain),
    }


def pfa_defaults(domain: Any, setting: str) -> dict[str, Any]:
    """Defaults of PFA (SPEC §7)."""
    q = domain.n_obj
    if isinstance(domain, LQG):
        cfg: dict[str, Any] = {
            "theta0": _lqg_theta0(q),
            "alpha_opt": 0.001,
            "alpha": 0.005 if q == 2 else 0.02,
            "alpha_corr": 0.003 if q == 2 else 0.0015,
            "tol_opt": 1.0,
            "tol_corr": 0.5 if q == 2 else 1.0,
            "unit_step": True,
            "normalize": False,
            "require_improvement": True,
            "max_opt_iter": 10_000,
            "max_corr_iter": 100,
            "max_points": 20_000,
        }
        if setting == "sampled":
            cfg.update(
                tol_opt=3.0, tol_corr=5.0, max_corr_iter=5, max_points=400 if q == 2 else 1_000,
                require_improvement=False, **_sampled_defaults(domain),
            )  # fmt: skip
            cfg["episodes"] = 400 if q == 2 else 200
        return cfg
    if _is_gym(domain):
        return {
            "alpha_opt": 0.1, "alpha": 0.1, "alpha_corr": 0.1, "tol_opt": 0.05, "tol_corr": 0.05,
            "unit_step": True, "normalize": True, "max_opt_iter": 200, "max_corr_iter": 10,
            "max_points": 500, "require_improvement": False, **_gym_defaults(domain),
        }  # fmt: skip
    return {
        "theta0": list(DAM_THETA0),
        "alpha_opt": 1.0,
        "alpha": 2.0,
        "alpha_corr": 1.0,
        "tol_opt": 0.01,
        "tol_corr": 0.05,
        "unit_step": True,
        "normalize": True,
        "require_improvement": False,
        "max_opt_iter": 200,
        "max_corr_iter": 10,
        "max_points": 100 if q == 2 else 1_000,
        **_sampled_defaults(domain),
    }


def build_oracle(domain: Any, cfg: Mapping[str, Any], setting: str) -> tuple[Oracle, str]:
    """The oracle a gradient algorithm talks to, and the policy structure it learns."""
    if isinstance(domain, LQG):
        if setting == "exact":
            return ExactLQGOracle(domain, "full"), "full"
        policy = lqg_policy(domain, "full")
        learn: Any = domain
        structure = "full"
    elif isinstance(domain, Reservoir):
        if setting == "exact":
            raise ValueError(f"{domain.name} has no exact oracle; use --setting sampled")
        learn = domain.learning(
            penalty=cfg["penalty"], normalise=bool(cfg["normalise"]), horizon=int(cfg["horizon"])
        )
        policy = domain.policy(variance="logistic", tau=float(cfg["tau"]))
        structure = "policy"
    elif _is_gym(domain):
        if setting == "exact":
            raise ValueError(f"{domain.name} has no exact oracle; use --setting sampled")
        learn, policy, structure = domain, domain.policy(sigma=float(cfg["sigma"])), "policy"
    else:  # pragma: no cover
        raise ValueError(f"no oracle for domain {domain!r}")
    oracle = SampledOracle(
        learn, policy, episodes=int(cfg["episodes"]), horizon=int(cfg.get("horizon", learn.horizon)),
        estimator=str(cfg["estimator"]),
    )  # fmt: skip
    return oracle, structure


def _theta0(cfg: Mapping[str, Any], oracle: Oracle) -> np.ndarray:
    if cfg["theta0"] is None:  # gym:ENV_ID default: zeros on the domain's features
        return np.zeros(oracle.dim)
    theta0 = np.asarray(cfg["theta0"], dtype=float)
    if theta0.shape != (oracle.dim,):
        raise ValueError(f"theta0 must have {oracle.dim} values, got {theta0.size}")
    return theta0


def run_ra(domain: Any, cfg: Mapping[str, Any], *, setting: str, seed: int) -> Result:
    from mopg.algorithms.radial import radial

    oracle, structure = build_oracle(domain, cfg, setting)
    lam = simplex_grid(domain.n_obj, int(cfg["directions"]))
    res = radial(
        oracle, _theta0(cfg, oracle), lam, alpha=float(cfg["alpha"]), tol=float(cfg["tol"]),
        step_tol=float(cfg["step_tol"]), max_iter=int(cfg["max_iter"]),
        normalize=bool(cfg["normalize"]), rng=np.random.default_rng(seed),
    )  # fmt: skip
    res.extra["structure"] = structure
    return res


def run_pfa(domain: Any, cfg: Mapping[str, Any], *, setting: str, seed: int) -> Result:
    from mopg.algorithms.pareto_following import pareto_following

    oracle, structure = build_oracle(domain, cfg, setting)
    res = pareto_following(
        oracle, _theta0(cfg, oracle), alpha_opt=float(cfg["alpha_opt"]), alpha=float(cfg["alpha"]),
        alpha_corr=float(cfg["alpha_corr"]), tol_opt=float(cfg["tol_opt"]),
        tol_corr=float(cfg["tol_corr"]), max_opt_iter=int(cfg["max_opt_iter"]),
        max_corr_iter=int(cfg["max_corr_iter"]), max_points=int(cfg["max_points"]),
        normalize=bool(cfg["normalize"]), unit_step=bool(cfg["unit_step"]),
        require_improvement=bool(cfg["require_improvement"]), rng=np.random.default_rng(seed),
    )  # fmt: skip
    res.extra["structure"] = structure
    return res


def evaluate_policies(domain: Any, cfg: Mapping[str, Any], result: Result, seed: int) -> np.ndarray:
    """Returns of the learned policies for the metrics, never the learning-time estimates.

    LQG: the exact infinite-horizon closed form. Reservoir: the evaluation protocol of SPEC §2
    (``eval_episodes`` × 100 steps from the ten evaluation storages, raw per-step averages, no
    penalty), with its own random stream (``seed`` spawned) so learning and evaluation never share
    draws.
    """
    theta = result.theta
    if isinstance(domain, LQG):
        return domain.exact(theta, result.extra.get("structure", "full"), order=0)[0]
    if isinstance(domain, Reservoir):
        return domain.evaluate_policies(
            domain.policy(variance="logistic", tau=float(cfg["tau"])), theta,
            episodes=int(cfg.get("eval_episodes", 10_000)), rng=np.random.default_rng([seed, 1]),
        )  # fmt: skip
    if _is_gym(domain):  # fresh episodes of the learning domain, on their own random stream
        from mopg.estimators import rollout

        batch = rollout(
            domain, domain.policy(sigma=float(cfg["sigma"])), theta,
            episodes=int(cfg["eval_episodes"]), horizon=domain.horizon,
            rng=np.random.default_rng([seed, 1]), scores=False,
        )  # fmt: skip
        domain.close()
        return batch.returns.mean(1)
    return result.J  # pragma: no cover
