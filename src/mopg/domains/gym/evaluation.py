"""MORL-Baselines' evaluation protocol on gym domains, and the mean-action controllers of a
run's policies (docs/methods.md §15, "MORL-Baselines' evaluation protocol").

MORL-Baselines (Felten et al., NeurIPS 2023; ``morl_baselines/common/evaluation.py``,
``performance_indicators.py``, ``weights.py``) measures a front of policies thus, and
:func:`morl_protocol` does the same:

* each policy runs ``episodes`` (5) episodes of the environment, each to its end (termination
  or truncation); its value is the mean over them of the **discounted** return vector
  ``Σ_t γ^t r_t`` (``γ = 0.99``, ``t`` from 0); the undiscounted sums ``Σ_t r_t`` of the same
  episodes are kept beside (``"sum"``);
* the front is the non-dominated set of these values (:func:`mopg.metrics.nondominated`, one copy
  of duplicates);
* its hypervolume against a reference point (MORL-Baselines' :data:`~mopg.domains.gym.envs.
  REF_POINTS` for the MuJoCo bodies, applied to the discounted values as it does), its expected
  utility ``EUM = (1/|W|) Σ_w max_J wᵀJ`` over ``|W|`` equally spaced weights (50, the default
  ``num_eval_weights_for_eval`` of MORL-Baselines' algorithms; :func:`equally_spaced_weights`,
  pymoo's Riesz s-energy directions with seed 42 as MORL-Baselines draws them) and its
  cardinality (the number of its points).

Episodes are seeded: the ``k``-th episode of every policy resets with the ``k``-th of
``episodes`` seeds drawn from ``numpy.random.default_rng([seed, 2])`` (a stream of its own: a
run's learning and its evaluation use others), so every policy starts from the same states and
the numbers are reproducible (MORL-Baselines resets its evaluation environment unseeded).

On a gym run (:func:`morl_evaluate`) the policies are the **mean actions** of the run's policies
(:func:`mean_action_controllers`: ``a = M φ(s)``, the observation statistics frozen as the run
left them, clipped to the action bounds when the domain clips), the environment the domain's
own (its ``env_kwargs`` and horizon), the episode also ending at the domain's horizon.
"""

from __future__ import annotations

import dataclasses
import functools
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from mopg import metrics
from mopg.domains.gym.domain import GymDomain
from mopg.domains.gym.envs import MissingExtraError
from mopg.policies import LinearGaussianPolicy

__all__ = [
    "EUM_WEIGHTS",
    "PROTOCOL_EPISODES",
    "PROTOCOL_GAMMA",
    "MeanActionController",
    "check_morl_protocol",
    "episode_returns",
    "equally_spaced_weights",
    "front_indicators",
    "mean_action_controllers",
    "morl_evaluate",
    "morl_protocol",
]

#: Episodes per policy of MORL-Baselines' protocol (``num_eval_episodes_for_front``).
PROTOCOL_EPISODES = 5
#: Discount of MORL-Baselines' protocol (its algorithms' ``gamma``).
PROTOCOL_GAMMA = 0.99
#: Weights of the expected utility (MORL-Baselines' ``num_eval_weights_for_eval``).
EUM_WEIGHTS = 50
#: Seed of pymoo's s-energy directions (MORL-Baselines' ``equally_spaced_weights``).
WEIGHTS_SEED = 42


@functools.lru_cache(maxsize=16)
def _energy_directions(q: int, n: int, seed: int) -> np.ndarray:
    try:
        from pymoo.util.ref_dirs import get_reference_directions  # deferred: optional, slow
    except ImportError as exc:
        raise MissingExtraError(
            f"MORL-Baselines' protocol needs pymoo for its equally spaced weights ({exc}); "
            "install it with pip install 'mopg[gym]'"
        ) from None
    W = np.asarray(get_reference_directions("energy", q, n, seed=seed), dtype=float)
    W.setflags(write=False)
    return W


def equally_spaced_weights(q: int, n: int = EUM_WEIGHTS, seed: int = WEIGHTS_SEED) -> np.ndarray:
    """``W[n, q]``: ``n`` weights spread evenly over the simplex, pymoo's Riesz s-energy
    reference directions (``get_reference_directions("energy", q, n, seed=seed)``), the weights
    of MORL-Baselines' ``equally_spaced_weights(q, n)``; computed once per process."""
    if isinstance(q, bool) or not isinstance(q, int) or q < 2:
        raise ValueError(f"equally spaced weights need q >= 2 objectives, got {q!r}")
    if isinstance(n, bool) or not isinstance(n, int) or n < q:
        # pymoo's s-energy directions start from the q vertices: fewer points fail inside it
        raise ValueError(f"the number of weights must be an integer >= q = {q}, got {n!r}")
    return _energy_directions(q, n, int(seed)).copy()


def check_morl_protocol(domain: GymDomain) -> None:
    """Fail before a run learns, not after: the protocol's weights for ``domain``'s objectives
    are computed now (and cached), so a missing pymoo is a one-line error at the start."""
    equally_spaced_weights(domain.n_obj)


def episode_returns(
    env: Any,
    policy: Callable[[np.ndarray], Any],
    seeds: Sequence[int],
    *,
    gamma: float = PROTOCOL_GAMMA,
    horizon: int | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(discounted[k, q], sums[k, q], steps[k])`` of one episode of ``policy`` (``obs ->
    action``) per seed on ``env``: ``Σ_t γ^t r_t`` and ``Σ_t r_t`` up to the step that
    terminates or truncates the episode (or ``horizon`` steps)."""
    disc, sums, steps = [], [], []
    for seed in seeds:
        obs, _ = env.reset(seed=int(seed))
        d = s = None
        weight, t, done = 1.0, 0, False
        while not done and (horizon is None or t < horizon):
            obs, r, terminated, truncated, _ = env.step(policy(obs))
            r = np.asarray(r, dtype=float).reshape(-1)
            d = weight * r if d is None else d + weight * r
            s = r.copy() if s is None else s + r
            weight *= gamma
            t += 1
            done = bool(terminated or truncated)
        if d is None:  # horizon 0: nothing happened
            raise ValueError("an episode needs at least one step")
        disc.append(d)
        sums.append(s)
        steps.append(t)
    return np.array(disc), np.array(sums), np.array(steps, dtype=int)


def front_indicators(
    J: np.ndarray, ref_point: Sequence[float] | None, weights: np.ndarray
) -> dict[str, Any]:
    """MORL-Baselines' indicators of the values ``J[n, q]``: the indices of its non-dominated
    rows (``nondominated``), the hypervolume of those against ``ref_point`` (``None`` without
    one; points that do not dominate it add nothing), the expected utility over ``weights``
    (``eum``, ``None`` for no policies) and the cardinality."""
    J = np.asarray(J, dtype=float)
    mask = metrics.nondominated_mask(J)
    front = J[mask]
    return {
        "hypervolume": None if ref_point is None else metrics.hypervolume_ref(front, ref_point),
        "eum": metrics.expected_utility(front, weights) if len(front) else None,
        "cardinality": len(front),
        "nondominated": np.flatnonzero(mask).tolist(),
    }


def morl_protocol(
    policies: Sequence[Callable[[np.ndarray], Any]],
    make_env: Callable[[], Any],
    *,
    ref_point: Sequence[float] | None,
    sum_ref_point: Sequence[float] | None = None,
    episodes: int = PROTOCOL_EPISODES,
    gamma: float = PROTOCOL_GAMMA,
    seed: int = 0,
    eum_weights: int = EUM_WEIGHTS,
    horizon: int | None = None,
) -> dict[str, Any]:
    """MORL-Baselines' evaluation of ``policies`` (callables ``obs -> action``) on environments
    of ``make_env()`` (see the module docstring): per policy the mean discounted return vector
    over ``episodes`` seeded episodes (``J``), then the front's ``hypervolume`` against
    ``ref_point``, ``eum`` over ``eum_weights`` equally spaced weights and ``cardinality``;
    ``"sum"`` holds the same of the undiscounted sums (hypervolume against ``sum_ref_point``).
    Any policy works, e.g. a MORL-Baselines agent's ``lambda obs: agent.eval(obs, w)``."""
    if isinstance(episodes, bool) or not isinstance(episodes, int) or episodes < 1:
        raise ValueError(f"the protocol's episodes must be a positive integer, got {episodes!r}")
    if not 0 < gamma <= 1:
        raise ValueError(f"the protocol's gamma must be in (0, 1], got {gamma!r}")
    seeds = np.random.default_rng([int(seed), 2]).integers(0, 2**31 - 1, size=episodes)
    start = time.perf_counter()
    disc, sums, steps = [], [], 0
    env = make_env()
    try:
        for policy in policies:
            d, s, n = episode_returns(env, policy, seeds, gamma=gamma, horizon=horizon)
            disc.append(d.mean(0))
            sums.append(s.mean(0))
            steps += int(n.sum())
        q = int(np.prod(env.unwrapped.reward_space.shape))
    finally:
        env.close()
    J = np.array(disc).reshape(-1, q)
    Js = np.array(sums).reshape(-1, q)
    W = equally_spaced_weights(q, eum_weights)
    out: dict[str, Any] = {
        "protocol": "morl-baselines",
        "episodes": int(episodes),
        "gamma": float(gamma),
        "seed": int(seed),
        "episode_seeds": seeds.tolist(),
        "eum_weights": int(eum_weights),
        "ref_point": None if ref_point is None else [float(x) for x in ref_point],
        **front_indicators(J, ref_point, W),
        "J": J.tolist(),
        "sum": {
            "ref_point": None if sum_ref_point is None else [float(x) for x in sum_ref_point],
            **front_indicators(Js, sum_ref_point, W),
            "J": Js.tolist(),
        },
        "policies": len(J),
        "steps": steps,
    }
    out["wall_seconds"] = time.perf_counter() - start
    return out


@dataclass(frozen=True, eq=False)
class MeanActionController:
    """One learned policy as a plain callable ``obs -> action``: its mean action
    ``a = M φ(s)`` on the run's frozen features, clipped to the action bounds when the domain
    clips (``clip``), in the action space's dtype: the action the domain sends to the
    environment when it evaluates the mean action. ``mo_gymnasium.make(env_id, **env_kwargs)`` makes the environment it was
    evaluated on."""

    theta: np.ndarray  # the mean weights vec(M), column-major
    policy: LinearGaussianPolicy  # the domain's, on its frozen features (its mean alone is used)
    low: np.ndarray
    high: np.ndarray
    clip: bool
    dtype: Any
    env_id: str
    env_kwargs: dict[str, Any]

    def __call__(self, obs: Any) -> np.ndarray:
        """The action for one observation (any shape with ``state_dim`` entries)."""
        phi = self.policy.phi(np.asarray(obs, dtype=float).reshape(1, 1, -1))
        a = self.policy.action_mean(self.theta[None], phi)[0, 0]
        if self.clip:
            a = np.clip(a, self.low, self.high)
        return a.astype(self.dtype)


def mean_action_controllers(domain: GymDomain, theta: np.ndarray) -> list[MeanActionController]:
    """The mean actions of the policies ``theta[n, d]`` of ``domain`` (``d``: the domain's
    policy, with its variance parameters, or only its mean weights, as parameter-space
    exploration learns them), on its features as they are now."""
    theta = np.atleast_2d(np.asarray(theta, dtype=float))
    full, d_mean = domain.policy().d, domain.policy(variance="fixed").d
    if theta.shape[1] not in (full, d_mean):
        raise ValueError(
            f"policies of {domain.name} have {d_mean} mean weights (then {full - d_mean} "
            f"variance parameters), got rows of {theta.shape[1]}"
        )
    policy = dataclasses.replace(domain.policy(variance="fixed"), features=domain.frozen_features())
    shared = {
        "policy": policy,
        "low": domain.action_low, "high": domain.action_high,
        "clip": bool(domain.clip_actions), "dtype": domain._action_dtype,
        "env_id": domain.env_id,
    }  # fmt: skip
    kwargs = domain.env_kwargs_made()
    return [
        MeanActionController(theta=row[:d_mean].copy(), env_kwargs=dict(kwargs), **shared)
        for row in theta
    ]


def morl_evaluate(
    domain: GymDomain,
    theta: np.ndarray,
    *,
    seed: int = 0,
    episodes: int = PROTOCOL_EPISODES,
    eum_weights: int = EUM_WEIGHTS,
) -> dict[str, Any]:
    """:func:`morl_protocol` of the mean actions of the policies ``theta`` of a gym run
    (``result.json``'s ``morl_eval``), on the domain's environment and horizon, against the
    reference points of :meth:`~mopg.domains.gym.GymDomain.protocol_ref_point` (discounted
    and summed; ``ref_point_source`` says where the discounted one comes from)."""
    ref, source = domain.protocol_ref_point(PROTOCOL_GAMMA)
    sum_ref, _ = domain.protocol_ref_point(None)
    out = morl_protocol(
        mean_action_controllers(domain, theta), domain.make_env, ref_point=ref,
        sum_ref_point=sum_ref, episodes=episodes, seed=seed, eum_weights=eum_weights,
        horizon=domain.horizon,
    )  # fmt: skip
    block: dict[str, Any] = {}
    for key, value in out.items():
        block[key] = value
        if key == "protocol":
            block["policy"] = "mean_action"
        elif key == "ref_point":
            block["ref_point_source"] = source
    return block
