"""Resolution of a gym domain's options (:mod:`mopg.domains.gym`): each function validates the
options as given and returns them resolved, the environment's or the preset's value where an
option is ``None``; the errors are one-line ``ValueError`` s."""

from __future__ import annotations

import os
import sys
from typing import Any

import numpy as np

from mopg.domains.gym.envs import ENV_PRESETS, REF_POINTS
from mopg.domains.gym.workers import available_cores, in_pool_worker

RETURNS = ("sum", "average", "discounted")
OBS_NORMS = ("none", "bounds", "running")
VARIANCES = ("fixed", "logistic")


#: The longest episode a gym domain runs (its per-step return weights are held in memory).
MAX_HORIZON = 10**7


def resolve_horizon(env: Any, horizon: Any, env_id: str) -> tuple[int, dict[str, int]]:
    """``(horizon, limit_kwargs)``: the option, else the registered time limit, else the
    environment's own ``time_limit``; ``limit_kwargs`` replace a registered limit."""
    registered = env.spec.max_episode_steps if env.spec is not None else None
    own = getattr(env.unwrapped, "time_limit", None)
    limit_kwargs: dict[str, int] = {}
    if horizon is not None:
        if isinstance(horizon, bool) or not isinstance(horizon, (int, np.integer)) or horizon < 1:
            raise ValueError(f"horizon must be a positive integer, got {horizon!r}")
        if registered is not None and horizon != registered:
            limit_kwargs = {"max_episode_steps": int(horizon)}
        elif registered is None and isinstance(own, (int, np.integer)) and horizon > own:
            raise ValueError(
                f"horizon {horizon} exceeds {env_id}'s own time limit of {own} steps "
                f'(episodes end there); raise it with env_kwargs={{"time_limit": {horizon}}}'
            )
    else:
        horizon = registered if registered is not None else own
    if horizon is None:
        raise ValueError(f"{env_id} has no episode limit; give the option horizon=H")
    if isinstance(horizon, bool) or not isinstance(horizon, (int, np.integer)) or horizon < 1:
        raise ValueError(f"{env_id}'s episode limit must be a positive integer, got {horizon!r} "
                         "(time_limit in env_kwargs?)")  # fmt: skip
    if horizon > MAX_HORIZON:
        raise ValueError(f"{env_id}'s episodes of {horizon} steps are longer than mopg runs "
                         f"(at most {MAX_HORIZON:.0e}); lower time_limit or set the option horizon=H")  # fmt: skip
    return int(horizon), limit_kwargs


#: the processes that said once that ``workers="auto"`` steps in-process in their pool
_NOTED: set[int] = set()


def resolve_workers(workers: Any, label: str) -> int:
    """The processes that step the environments, of the option ``workers``: ``1`` (default)
    this one; ``N > 1`` this one and ``N − 1`` workers (:mod:`~mopg.domains.gym.workers`);
    ``0`` or ``"auto"`` one per core this process may use, except in a worker of a process pool
    or of Ray, where the pool already uses the cores: there ``"auto"`` steps in-process (with a
    note on stderr; an explicit ``N`` still starts its workers)."""
    integer = isinstance(workers, (int, np.integer)) and not isinstance(workers, bool)
    if workers == "auto" or (integer and workers == 0):
        pool = in_pool_worker()
        if pool is None:
            return available_cores()
        if os.getpid() not in _NOTED:
            _NOTED.add(os.getpid())
            print(f"mopg: note: {label} workers=auto in a {pool} worker steps its environments "
                  "in-process (the pool uses the cores; workers=N starts N anyway)",
                  file=sys.stderr)  # fmt: skip
        return 1
    if not integer or workers < 1:
        raise ValueError(f"workers must be 1 (in-process), a number N > 1 of processes, or "
                         f"0 / 'auto' (one per core), got {workers!r}")  # fmt: skip
    return int(workers)


def resolve_returns(returns: Any, gamma: Any) -> float | None:
    """The discount ``gamma`` of ``returns`` (default 0.99 when discounted, else ``None``)."""
    if returns not in RETURNS:
        raise ValueError(f"unknown returns {returns!r}; expected one of {', '.join(RETURNS)}")
    if returns != "discounted":
        if gamma is not None:
            raise ValueError(
                f"gamma has no effect with returns={returns!r}; use "
                "returns='discounted' to discount"
            )
        return None
    gamma = 0.99 if gamma is None else gamma
    if isinstance(gamma, bool) or not isinstance(gamma, (int, float)) or not 0 < gamma < 1:
        raise ValueError(
            f"gamma must be in (0, 1) for returns='discounted' (1 is returns='sum'), got {gamma!r}"
        )
    return float(gamma)


def resolve_policy(
    env_id: str,
    variance: Any,
    sigma: Any,
    tau: Any,
    obs_norm: Any,
    *,
    obs_low: np.ndarray,
    obs_high: np.ndarray,
    obs_space: str,
) -> tuple[str, float, float | None, str]:
    """``(variance, sigma, tau, obs_norm)``: the options, else the preset's, else the defaults
    (``tau = 2 sigma²`` for the logistic variance; ``obs_norm`` ``"bounds"`` when every bound of
    the observation space is finite, else ``"none"``)."""
    preset = ENV_PRESETS.get(env_id, {})
    if variance is None:  # the preset's variance, sigma and tau go together
        variance = preset.get("variance")
        sigma = preset.get("sigma") if sigma is None else sigma
        tau = preset.get("tau") if tau is None else tau
    obs_norm = preset.get("obs_norm") if obs_norm is None else obs_norm
    if variance is None:
        variance = "fixed"
    if variance not in VARIANCES:
        raise ValueError(f"unknown variance {variance!r}; expected one of {', '.join(VARIANCES)}")
    given_sigma = sigma
    sigma = 0.1 if sigma is None else sigma
    if isinstance(sigma, bool) or not isinstance(sigma, (int, float)) or not sigma > 0:
        raise ValueError(f"sigma must be a number > 0, got {sigma!r}")
    sigma = float(sigma)
    if variance == "fixed":
        if tau is not None:
            raise ValueError("tau has no effect with variance='fixed'; use variance='logistic'")
    elif tau is None:
        tau = 2.0 * sigma**2  # θ0 = 0 (w = 0) starts at σ = sigma
    else:
        if given_sigma is not None:
            raise ValueError(
                "sigma has no effect with variance='logistic' and tau: w = 0 starts at "
                "sigma² = tau/2; give one of them"
            )
        if isinstance(tau, bool) or not isinstance(tau, (int, float)) or not tau > 0:
            raise ValueError(f"tau (the largest variance) must be a number > 0, got {tau!r}")
        tau = float(tau)
        sigma = float(np.sqrt(tau / 2.0))
    bounded = bool(np.all(np.isfinite(obs_low)) and np.all(np.isfinite(obs_high)))
    if obs_norm is None:
        obs_norm = "bounds" if bounded else "none"
    if obs_norm not in OBS_NORMS:
        raise ValueError(f"unknown obs_norm {obs_norm!r}; expected one of {', '.join(OBS_NORMS)}")
    if obs_norm == "bounds" and not bounded:
        raise ValueError(
            f"obs_norm='bounds' needs a bounded observation space; {env_id}'s is "
            f"{obs_space} (use obs_norm='running')"
        )
    return variance, sigma, tau, obs_norm


def _point(value: Any, q: int, key: str) -> tuple[float, ...]:
    arr = np.asarray(value, dtype=float).reshape(-1)
    if arr.shape != (q,) or not np.all(np.isfinite(arr)):
        raise ValueError(f"{key} must be {q} finite numbers (one per objective), got {value!r}")
    return tuple(arr.tolist())


Point = tuple[float, ...] | None


def resolve_points(
    env_id: str,
    q: int,
    returns: str,
    weight: float,
    given: tuple[Any, Any, Any],
    per_step: tuple[np.ndarray | None, np.ndarray | None],
) -> tuple[Point, Point, Point]:
    """``(utopia, antiutopia, ref_point)`` from the options ``given`` (in that order), else the
    environment's ``per_step`` utopia and antiutopia times ``weight = Σ_t ω_t``; the reference
    point, else MORL-Baselines' (:data:`REF_POINTS`, for episode sums and discounted returns),
    else the antiutopia."""
    points: list[Point] = []
    for key, value, auto in zip(("utopia", "antiutopia"), given[:2], per_step, strict=True):
        if value is not None:
            points.append(_point(value, q, key))
        elif auto is not None and auto.shape == (q,):
            points.append(tuple((weight * auto).tolist()))
        else:
            points.append(None)
    utopia, antiutopia = points
    ref_point = given[2]
    if ref_point is not None:
        ref_point = _point(ref_point, q, "ref_point")
    elif env_id in REF_POINTS and len(REF_POINTS[env_id]) == q and returns != "average":
        ref_point = REF_POINTS[env_id]
    elif antiutopia is not None:
        ref_point = tuple(antiutopia)
    return utopia, antiutopia, ref_point


def protocol_ref_point(
    env_id: str, q: int, given: Any, antiutopia: np.ndarray | None
) -> tuple[Point, str | None]:
    """``(ref_point, source)`` of the hypervolume of an evaluation protocol: MORL-Baselines'
    point (:data:`REF_POINTS`, ``"morl-baselines"``), else the option ``ref_point`` as given
    (``"option"``), else ``antiutopia``, the environment's per-step antiutopia accumulated over
    the protocol's steps (``"antiutopia"``), else ``(None, None)``."""
    if env_id in REF_POINTS and len(REF_POINTS[env_id]) == q:
        return REF_POINTS[env_id], "morl-baselines"
    if given is not None:
        return _point(given, q, "ref_point"), "option"
    if antiutopia is not None and np.shape(antiutopia) == (q,):
        return tuple(np.asarray(antiutopia, dtype=float).tolist()), "antiutopia"
    return None, None
