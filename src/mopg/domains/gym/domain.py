"""The gym domain (:mod:`mopg.domains.gym`, whose docstring describes the options): the
simulator :class:`GymDomain` with its pool of environments, its features, policy and learning
state, :class:`ParallelGymDomain` (one whose environments are stepped by worker processes), and
:func:`make_gym_domain`."""

from __future__ import annotations

import contextlib
import copy
import dataclasses
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np

from mopg.domains.base import DomainBase
from mopg.domains.gym.envs import (
    GYM_PREFIX,
    _check_registered,
    _check_spaces,
    _import_gym,
    _make_env,
    _per_step_points,
)
from mopg.domains.gym.features import (
    FrozenFeatures,
    GymFeatures,
    RunningNorm,
    check_features,
    feature_map,
    n_features,
    normalise,
)
from mopg.domains.gym.options import (
    Point,
    protocol_ref_point,
    resolve_horizon,
    resolve_points,
    resolve_policy,
    resolve_returns,
    resolve_workers,
)
from mopg.domains.gym.protocol import Diagnostics, MeanActionPolicy
from mopg.domains.gym.workers import EnvWorkers
from mopg.estimators import Batch, rollout, step_weights
from mopg.policies import LinearGaussianPolicy, VarianceKind


@dataclass(eq=False)
class GymDomain(DomainBase):
    """A registered MO-Gymnasium environment with a 1-D continuous ``Box`` action space as a
    batched domain (see :mod:`mopg.domains.gym`). Build it with :func:`make_gym_domain`.

    The fields hold the resolved options (the environment's defaults filled in), set once by the
    constructor; :meth:`options` returns them as given."""

    env_id: str
    horizon: int | None = None
    returns: str = "sum"
    gamma: float | None = None
    utopia: tuple[float, ...] | None = None
    antiutopia: tuple[float, ...] | None = None
    ref_point: tuple[float, ...] | None = None
    features: GymFeatures = "affine"
    centres: tuple[tuple[float, ...], ...] | None = None
    widths: tuple[float, ...] | None = None
    obs_norm: str | None = None
    variance: str | None = None
    sigma: float | None = None
    tau: float | None = None
    clip_actions: bool = True
    env_kwargs: dict[str, Any] = field(default_factory=dict)
    learning_env_kwargs: dict[str, Any] = field(default_factory=dict)
    max_envs: int = 64
    workers: int | Literal["auto"] = 1
    name: str = field(default="", compare=False)

    #: Not a run setting (it is the domain name); a run's config records :meth:`options`.
    hidden_options = ("env_id",)

    def __post_init__(self) -> None:
        # the options as given (None = "the environment's"), before any default is resolved
        self._options = copy.deepcopy({k: getattr(self, k) for k in _OPTION_NAMES})
        self.env_id = self.env_id.removeprefix(GYM_PREFIX)
        for key in ("env_kwargs", "learning_env_kwargs"):
            value = getattr(self, key)
            if not isinstance(value, Mapping):
                raise ValueError(f"{key} must be a mapping, got {value!r}")
            setattr(self, key, dict(value))
        if (
            isinstance(self.max_envs, bool)
            or not isinstance(self.max_envs, int)
            or self.max_envs < 1
        ):
            raise ValueError(f"max_envs must be a positive integer, got {self.max_envs!r}")
        self.workers = resolve_workers(self.workers, f"{GYM_PREFIX}{self.env_id}")
        gymnasium, mo_gymnasium = _import_gym()
        _check_registered(gymnasium, self.env_id)
        self._gym = (gymnasium, mo_gymnasium)
        env = _make_env(gymnasium, mo_gymnasium, self.env_id, self.env_kwargs)
        try:
            self._inspect(gymnasium, env)
        except BaseException:
            env.close()
            raise
        if self._limit_kwargs:  # the horizon replaces the registered time limit
            env.close()
            env = self._new_env()
        self._pool: list[Any] | None = [env]
        self._workers: EnvWorkers | None = None  # started by the first reset (workers > 1)
        self._n = 0
        self._norm = RunningNorm(self._state_dim)
        self._diag: Diagnostics | None = None
        self._setup_samples = 0
        self._vertices: np.ndarray | None = None
        self._twin: GymDomain | None = None
        if not self.name:
            self.name = f"{GYM_PREFIX}{self.env_id}"

    # ----------------------------------------------------------------------------- options
    def _inspect(self, gymnasium: Any, env: Any) -> None:
        """Validate the spaces and the options, and resolve the defaults that the env defines."""
        env_id = self.env_id
        reward_space, act, obs = _check_spaces(gymnasium, env, env_id)
        q = int(reward_space.shape[0])
        self._q = q
        self._state_dim = int(np.prod(obs.shape))
        self._action_dim = int(act.shape[0])
        self._action_low = np.asarray(act.low, dtype=float)
        self._action_high = np.asarray(act.high, dtype=float)
        self._action_dtype = act.dtype
        self._obs_low = np.asarray(obs.low, dtype=float).reshape(-1)
        self._obs_high = np.asarray(obs.high, dtype=float).reshape(-1)
        self._spaces = {"observation": str(obs), "action": str(act), "reward": str(reward_space)}
        self.horizon, self._limit_kwargs = resolve_horizon(env, self.horizon, env_id)
        self.gamma = resolve_returns(self.returns, self.gamma)
        self.variance, self.sigma, self.tau, self.obs_norm = resolve_policy(
            env_id, self.variance, self.sigma, self.tau, self.obs_norm,
            obs_low=self._obs_low, obs_high=self._obs_high, obs_space=self._spaces["observation"],
        )  # fmt: skip
        rbf = check_features(self.features, self.centres, self.widths, self._state_dim, env_id)
        self._c, self._w = (None, None) if rbf is None else rbf
        if rbf is not None:
            self.centres = tuple(tuple(row) for row in rbf[0].tolist())
            self.widths = tuple(rbf[1].tolist())
        weight = {"sum": float(self.horizon), "average": 1.0}.get(
            self.returns, float(np.sum(self.step_weights()))
        )  # Σ_t ω_t
        self._per_step = _per_step_points(env, q)  # (utopia, antiutopia) per step
        self.utopia, self.antiutopia, self.ref_point = resolve_points(
            env_id, q, self.returns, weight, (self.utopia, self.antiutopia, self.ref_point),
            self._per_step,
        )  # fmt: skip

    def options(self) -> dict[str, Any]:
        """The constructor options as given, ``None`` where the environment's default is used.

        ``make_gym_domain(domain.env_id, **domain.options())`` rebuilds this domain; unlike the
        fields (which hold the resolved values), changing one option here and rebuilding
        re-resolves the others (e.g. the points after ``env_kwargs={"nO": 3}``). ``workers``
        changes no number, only where the episodes run: it is left out at its default (1), so
        the configuration (and a cached run's key) of an in-process run does not mention it.
        """
        out = copy.deepcopy(self._options)
        if out.get("workers") == 1:
            del out["workers"]
        return out

    # ----------------------------------------------------------------------------- metadata
    @property
    def n_obj(self) -> int:
        return self._q

    @property
    def q(self) -> int:
        return self._q

    @property
    def state_dim(self) -> int:
        return self._state_dim

    @property
    def action_dim(self) -> int:
        return self._action_dim

    @property
    def discount(self) -> float:
        return self.gamma if self.returns == "discounted" else 1.0

    @property
    def averaged(self) -> bool:
        return self.returns == "average"

    @property
    def action_low(self) -> np.ndarray:
        return self._action_low.copy()

    @property
    def action_high(self) -> np.ndarray:
        return self._action_high.copy()

    @property
    def n_features(self) -> int:
        return n_features(self.features, self._state_dim, len(self.centres or ()))

    def step_weights(self, horizon: int | None = None) -> np.ndarray:
        """Return weights ``ω_t`` of the ``returns`` kind (docs/methods.md §4)."""
        H = self.horizon if horizon is None else int(horizon)
        if self.returns == "average":
            return np.full(H, 1.0 / H)
        return self.discount ** np.arange(H)

    def describe(self) -> dict[str, Any]:
        """Spaces, objectives, returns, features and policy size (``mopg describe``)."""
        pol = self.policy()
        var = (f"fixed sigma = {self.sigma:g}" if self.variance == "fixed" else
               f"logistic, v = {self.tau:g}/(1 + exp(-w)), one w per action")  # fmt: skip
        return {
            "domain": self.name,
            "observation_space": self._spaces["observation"],
            "action_space": self._spaces["action"],
            "reward_space": self._spaces["reward"],
            "objectives": self.n_obj,
            "horizon": self.horizon,
            "returns": self.returns
            if self.returns != "discounted"
            else f"discounted, gamma {self.gamma}",
            "features": self.features,
            "obs_norm": self.obs_norm,
            "n_features": self.n_features,
            "variance": var,
            "theta_length": pol.d,
            "theta_layout": (
                f"{pol.d_mean} mean weights vec(M), M = {self.action_dim} actions x "
                f"{self.n_features} features, column-major (index a + {self.action_dim}*j)"
                + (f", then {pol.d_var} variance parameter(s) w" if pol.d_var else "")
            ),
            "theta0": self.theta0().tolist(),
            "utopia": None if self.utopia is None else list(self.utopia),
            "antiutopia": None if self.antiutopia is None else list(self.antiutopia),
            "ref_point": None if self.ref_point is None else list(self.ref_point),
        }

    # ----------------------------------------------------------------------------- features
    def phi(self, s: np.ndarray) -> np.ndarray:
        """Policy features ``s[..., state_dim] -> φ[..., n_features]`` (:mod:`mopg.domains.gym`)."""
        s = np.asarray(s, dtype=float)
        s = normalise(s, self.obs_norm, self._obs_low, self._obs_high, self._norm)
        return feature_map(s, self.features, self._c, self._w)

    def raw_controllers(self, theta: np.ndarray, *, inverse: bool = False) -> np.ndarray:
        """Linear controllers ``θ[P, ≥ d_mean]`` learned on the running-normalised observations
        as they are now, re-expressed on the raw observations (``inverse``: back from them).

        With affine features ``a = M[:, 0] + Σ_j M[:, j] (s_j − μ_j)/σ_j`` is the same map of ``s``
        as ``b + Σ_j W[:, j] s_j`` for ``W[:, j] = M[:, j]/σ_j``, ``b = M[:, 0] − Σ_j W[:, j] μ_j``
        (exact away from the ±10σ clip of the normalisation). An iterate kept while learning
        (RA's archive) is frozen this way and thawed by the statistics at the end, so that it is
        evaluated as the controller it was when kept, not through the statistics of the end of
        learning. The entries after the mean weights (a variance) are kept; other features or
        normalisations return ``theta`` unchanged."""
        theta = np.array(theta, dtype=float, copy=True)
        if self.obs_norm != "running" or self.features != "affine":
            return theta
        self._norm.fold()
        m = self._action_dim
        mean, std = self._norm.affine()
        M = theta[:, : (1 + self._state_dim) * m].reshape(len(theta), 1 + self._state_dim, m)
        if not inverse:  # normalised -> raw: W = M_s / σ, b = M_0 − W μ
            W = M[:, 1:] / std[None, :, None]
            b = M[:, 0] - np.einsum("pja,j->pa", W, mean)
        else:  # raw -> normalised: M_s = W σ, M_0 = b + W μ
            W = M[:, 1:] * std[None, :, None]
            b = M[:, 0] + np.einsum("pja,j->pa", M[:, 1:], mean)
        M[:, 0], M[:, 1:] = b, W
        theta[:, : (1 + self._state_dim) * m] = M.reshape(len(theta), -1)
        return theta

    def frozen_features(self) -> FrozenFeatures:
        """:meth:`phi` with the observation statistics as they are now (a copy, frozen): what a
        learned policy sees when it is evaluated or loaded (:func:`mopg.load_policies`)."""
        self._norm.fold()
        norm = copy.deepcopy(self._norm)
        norm.frozen = True
        return FrozenFeatures(
            obs_norm=str(self.obs_norm), low=self._obs_low.copy(), high=self._obs_high.copy(),
            norm=norm, features=self.features, centres=self._c, widths=self._w,
        )  # fmt: skip

    def policy(
        self,
        *,
        variance: VarianceKind | None = None,
        sigma: float | None = None,
        tau: float | None = None,
    ) -> LinearGaussianPolicy:
        """The linear-Gaussian policy ``a ~ N(M φ(s), diag(v))`` on :meth:`phi` (full ``M``);
        the domain's ``variance``, ``sigma`` and ``tau`` unless given."""
        variance = self.variance if variance is None else variance
        sigma = self.sigma if sigma is None else sigma
        tau = (self.tau or 1.0) if tau is None else tau
        return LinearGaussianPolicy(
            n_features=self.n_features, n_actions=self._action_dim, mean="full",
            variance=variance, sigma=sigma, tau=tau, features=self.phi,
        )  # fmt: skip

    def protocol_ref_point(self, gamma: float | None) -> tuple[Point, str | None]:
        """The hypervolume reference point of returns discounted by ``gamma`` (``None``: episode
        sums) and where it comes from (:func:`~mopg.domains.gym.options.protocol_ref_point`)."""
        au = self._per_step[1]
        if au is not None:  # the episode loop's arithmetic: a policy on the antiutopia adds 0
            total, weight = np.zeros(self._q), 1.0
            for _ in range(int(self.horizon)):
                total = total + weight * au
                weight *= 1.0 if gamma is None else gamma
            au = total
        return protocol_ref_point(self.env_id, self._q, self._options["ref_point"], au)

    def theta0(self) -> np.ndarray:
        """The default start θ0 = 0: zero mean weights and, for the logistic variance, ``w = 0``,
        i.e. ``σ² = τ/2 = sigma²``."""
        return np.zeros(self.policy().d)

    def learning_domain(self, horizon: int | None = None) -> GymDomain:
        """The domain the learning rollouts run on: this one, or its twin with
        ``learning_env_kwargs`` merged over ``env_kwargs`` (sharing the observation statistics)."""
        if horizon is not None and horizon > self.horizon:
            raise ValueError(
                f"the learning horizon {horizon} exceeds {self.name}'s horizon {self.horizon} "
                "(its episodes end there); set the domain option horizon instead"
            )
        if not self.learning_env_kwargs:
            return self
        if self._twin is None:
            options = {**self._options, "env_kwargs": {**self.env_kwargs,
                                                       **self.learning_env_kwargs},
                       "learning_env_kwargs": {}}  # fmt: skip
            self._twin = type(self)(self.env_id, **options, name=self.name)
            self._twin._norm = self._norm
        return self._twin

    def evaluate_policies(
        self,
        theta: np.ndarray,
        *,
        episodes: int,
        rng: np.random.Generator,
        deterministic: bool = False,
        policy: LinearGaussianPolicy | None = None,
    ) -> np.ndarray:
        """Mean returns ``J[n, q]`` of the policies ``theta[n, d]`` over ``episodes`` episodes
        (``policy``: the parameterisation of ``theta``, default :meth:`policy`)."""
        theta = np.atleast_2d(np.asarray(theta, dtype=float))
        if len(theta) == 0:
            return np.zeros((0, self.n_obj))
        unique, inverse = np.unique(theta, axis=0, return_inverse=True)
        policy = self.policy() if policy is None else policy
        if deterministic:
            policy = MeanActionPolicy(policy)
        self._norm.frozen = True
        self._norm.fold()
        try:
            batch = rollout(self, policy, unique, episodes=episodes, horizon=self.horizon,
                            rng=rng, scores=False)  # fmt: skip
        finally:
            self._release()
        return batch.returns.mean(1)[np.asarray(inverse).reshape(-1)]

    # ----------------------------------------------------------------------------- learning state
    def start_learning(self) -> None:
        """Learning rollouts follow: the running observation statistics record what they see."""
        self._norm.frozen = False

    def freeze(self) -> None:
        """Evaluation follows: the observation statistics stay as they are."""
        self._norm.frozen = True

    @contextlib.contextmanager
    def statistics_frozen(self) -> Iterator[None]:
        """Rollouts inside leave the observation statistics as they are (an algorithm's final
        ``J`` estimate: what the run evaluates must not depend on how many policies it returns);
        the earlier state is restored after."""
        was = self._norm.frozen
        self._norm.frozen = True
        try:
            yield
        finally:
            self._norm.frozen = was

    def watch(self, diagnostics: Diagnostics) -> None:
        """Keep the learning oracle's diagnostics for :meth:`run_state` and :meth:`cannot_move`."""
        self._diag = diagnostics

    def record_vertices(self, vertex_theta: np.ndarray) -> None:
        """Keep PMGA's vertex policies for :meth:`run_state`."""
        self._vertices = np.asarray(vertex_theta, dtype=float)

    def add_setup_samples(self, steps: int) -> None:
        """Count environment steps spent before learning (PMGA's vertex search)."""
        self._setup_samples += int(steps)

    def run_state(self) -> dict[str, Any]:
        """What a run must keep to re-evaluate its policies (``result.json``'s ``domain_state``):
        the observation statistics (``obs_norm='running'``), PMGA's vertex policies, the
        environment steps spent before learning (vertex search) and the learning diagnostics."""
        out: dict[str, Any] = {}
        if self.obs_norm == "running":
            out.update(self._norm.state())
        if self._vertices is not None:
            out["vertex_theta"] = self._vertices.tolist()
        out["setup_samples"] = int(self._setup_samples)
        if self._diag is not None:
            out["budget_exhausted"] = bool(self._diag.exhausted)
        return out

    def load_state(self, state: dict[str, Any]) -> None:
        """Restore :meth:`run_state` (the observation statistics), frozen for evaluation."""
        if self.obs_norm == "running" and "obs_mean" in state:
            self._norm.load(state)
        self._norm.frozen = True

    def cannot_move(self) -> dict[str, Any]:
        """The learning oracle's ``cannot_move`` flags (docs/methods.md §15)."""
        return {} if self._diag is None else self._diag.flags()

    # ----------------------------------------------------------------------------- simulator
    def make_env(self) -> Any:
        """A new environment as this domain evaluates on (its ``env_kwargs``, its horizon as
        the time limit), outside the pool; the caller closes it."""
        return self._new_env()

    def env_kwargs_made(self) -> dict[str, Any]:
        """The keyword arguments of ``mo_gymnasium.make(env_id, ...)`` behind :meth:`make_env`."""
        return copy.deepcopy({**self._limit_kwargs, **self.env_kwargs})

    def _new_env(self) -> Any:
        gymnasium, mo_gymnasium = self._gym
        return _make_env(gymnasium, mo_gymnasium, self.env_id,
                         {**self._limit_kwargs, **self.env_kwargs})  # fmt: skip

    def _flat(self, obs: Any) -> np.ndarray:
        return np.asarray(obs, dtype=float).reshape(self._state_dim)

    def _worker_spec(self) -> dict[str, Any]:
        """What an environment worker needs to make and step this domain's environments."""
        return {
            "env_id": self.env_id, "kwargs": {**self._limit_kwargs, **self.env_kwargs},
            "state_dim": self._state_dim, "q": self._q, "action_dim": self._action_dim,
            "action_dtype": np.dtype(self._action_dtype).str,
        }  # fmt: skip

    def reset(self, n: int, rng: np.random.Generator) -> np.ndarray:
        """Reset ``n`` environments of the pool (seeds drawn from ``rng``; the pool grows when
        needed); initial states ``(n, state_dim)``. With ``workers > 1`` the environments are
        split between this process and the worker processes (started here the first time),
        which reset them with the same seeds."""
        n = int(n)
        if n < 1:
            raise ValueError(f"need n >= 1 environments, got {n}")
        if self._pool is None:
            self._pool = []
        self._norm.fold()
        seeds = rng.integers(0, 2**31 - 1, size=n)
        if self.workers > 1:
            obs = self._started_workers().reset(seeds)
        else:
            while len(self._pool) < n:
                self._pool.append(self._new_env())
            obs = np.empty((n, self._state_dim))
            for i in range(n):
                obs[i] = self._flat(self._pool[i].reset(seed=int(seeds[i]))[0])
        self._n = n
        self._done = np.zeros(n, dtype=bool)
        self._obs = obs
        self._norm.record(obs)
        return obs.copy()

    def _started_workers(self) -> EnvWorkers:
        """The environment workers (``workers > 1``), started when there are none (or they
        were stopped)."""
        if self._workers is None or not self._workers.usable:
            self._close_envs()  # the workers make their own
            self._workers = EnvWorkers(self.workers, self._worker_spec(), self.name)
        return self._workers

    def step(
        self, s: np.ndarray, a: np.ndarray, rng: np.random.Generator
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Step every environment whose episode runs: ``(s'[n, state_dim], r[n, q], done[n])``;
        a finished one is not stepped and returns its last state, a zero reward, ``done``."""
        del rng  # the environments use their own generators, seeded at reset
        n = self._n
        if not n or np.shape(s)[0] != n:
            raise ValueError(
                f"{self.name}: step needs the states of the last reset ({n} environments), "
                f"got a batch of {np.shape(s)[0]}; call reset(n, rng) first"
            )
        a = np.asarray(a, dtype=float).reshape(n, self._action_dim)
        if self.clip_actions:
            a = np.clip(a, self._action_low, self._action_high)
        a = a.astype(self._action_dtype)
        obs, done = self._obs, self._done
        live = np.flatnonzero(~done)
        if self._workers is not None:  # workers > 1: every slice steps at once
            r = self._workers.step(a, obs, done)
        else:
            r = np.zeros((n, self._q))
            for i in live:
                o, ri, term, trunc, _ = self._pool[i].step(a[i])
                obs[i] = self._flat(o)
                r[i] = ri
                if term or trunc:
                    done[i] = True
        self._norm.record(obs[live])
        return obs.copy(), r, done.copy()

    def _close_envs(self) -> None:
        """Close the environments of this process's pool (a later ``reset`` makes new ones)."""
        for env in self._pool or ():
            env.close()
        self._pool = []
        self._n = 0

    def _release(self) -> None:
        """Close the environments of the pool (a later ``reset`` makes new ones); the
        environment workers stay, with no environment."""
        self._close_envs()
        if self._workers is not None and self._workers.usable:
            self._workers.release()
        if self._twin is not None:
            self._twin._release()

    def close(self) -> None:
        """Close the environments of the pool and stop the environment workers (a later
        ``reset`` makes new ones, and starts new workers)."""
        self._close_envs()
        if self._workers is not None:
            self._workers.close()
            self._workers = None
        if self._twin is not None:
            self._twin.close()

    def __getstate__(self) -> dict[str, Any]:
        state = dict(self.__dict__)
        state.update(_pool=None, _n=0, _gym=None, _twin=None, _diag=None, _workers=None)
        return state

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__dict__.update(state)
        self._gym = _import_gym()
        # "auto" is this process's cores (or in-process in a pool's worker)
        self.workers = resolve_workers(self._options.get("workers", 1), self.name)


class ParallelGymDomain(GymDomain):
    """A :class:`GymDomain` whose environments are stepped by worker processes (``workers``
    other than 1; :func:`make_gym_domain` makes one), which also runs the rollouts of
    deterministic controllers whole in the workers (:meth:`simulate_returns`).

    A class of its own so that the in-process domain declares no fast path
    (:class:`~mopg.simulator.FastReturns`) that would only decline."""

    def simulate_returns(
        self,
        policy: Any,
        theta: np.ndarray,
        *,
        episodes: int,
        horizon: int,
        rng: np.random.Generator,
    ) -> Batch | None:
        """:func:`~mopg.estimators.rollout` without scores of a deterministic controller (a
        :class:`~mopg.policies.MeanActionPolicy` of a linear policy on no features, this kind
        of domain's or frozen ones: parameter exploration's episodes, deterministic
        evaluation), its :class:`~mopg.estimators.Batch` with the steps, bit for bit: the same
        reset seeds from ``rng`` (the only draws), then every slice runs its block of
        controllers' episodes whole with the stepped loop's arithmetic
        (:meth:`EnvWorkers.rollout <mopg.domains.gym.workers.EnvWorkers.rollout>`), and the
        observation statistics record the same observations in the same order. ``None`` (the
        stepped loop) in-process (``workers`` resolved to 1) or for any other policy."""
        P, N, H = theta.shape[0], int(episodes), int(horizon)
        if self.workers <= 1 or P * N < 1:
            return None
        self._norm.fold()  # as reset does (a no-op in the loop that follows a decline)
        job = self._controller_job(policy, theta)
        if job is None:
            return None
        seeds = rng.integers(0, 2**31 - 1, size=P * N)
        keep = not self._norm.frozen
        job.update(horizon=H, omega=step_weights(self, H), observations=keep)
        R, lens, obs = self._started_workers().rollout(seeds, theta, N, job)
        self._n = 0  # the environments are mid-batch: a step needs a new reset
        if obs is not None:
            self._norm.record(obs)
        return Batch(returns=R.reshape(P, N, self._q), score_sum=np.zeros((P, N, policy.d)),
                     steps=int(lens.sum()))  # fmt: skip

    def _controller_job(self, policy: Any, theta: np.ndarray) -> dict[str, Any] | None:
        """What a slice needs to compute ``policy``'s actions as the stepped loop does (its
        features with the observation statistics of now, the linear policy without them, the
        clipping), or ``None`` when it cannot: not a mean-action policy, features of another
        kind, or parameters ``theta`` whose columns are not contiguous (their product might then
        take another path than the contiguous copy the slices get)."""
        base = policy.policy if isinstance(policy, MeanActionPolicy) else None
        if type(base) is not LinearGaussianPolicy or theta.ndim != 2:
            return None
        if theta.shape[1] > 1 and theta.strides[1] != theta.itemsize:
            return None
        phi = base.features
        owner = getattr(phi, "__self__", None)
        if phi is None or isinstance(phi, FrozenFeatures):
            features = phi
        elif isinstance(owner, GymDomain) and getattr(phi, "__func__", None) is GymDomain.phi:
            norm = RunningNorm(owner.state_dim)  # the statistics the features use now
            norm.count, norm.mean, norm.m2 = owner._norm.count, owner._norm.mean, owner._norm.m2
            norm.frozen = True
            features = FrozenFeatures(
                obs_norm=str(owner.obs_norm), low=owner._obs_low, high=owner._obs_high,
                norm=norm, features=owner.features, centres=owner._c, widths=owner._w,
            )  # fmt: skip
        else:
            return None
        clip = (self._action_low, self._action_high) if self.clip_actions else None
        plain = dataclasses.replace(base, features=None)
        return {"features": features, "policy": plain, "clip": clip}


def default_budget(horizon: int) -> int:
    """Default learning budget: 5,000 episodes of the horizon, at most 2 million steps."""
    return int(min(2_000_000, 5_000 * horizon))


_OPTION_NAMES = tuple(f for f in GymDomain.__dataclass_fields__ if f not in ("env_id", "name"))


def make_gym_domain(env_id: str, /, **options: Any) -> GymDomain:
    """A :class:`GymDomain` for ``env_id`` (``"ENV_ID"`` or ``"gym:ENV_ID"``), validated (a
    :class:`ParallelGymDomain` when ``workers`` is not 1).

    Options (keyword): those of :mod:`mopg.domains.gym` (``horizon``, ``returns``, ``gamma``,
    ``utopia``, ``antiutopia``, ``ref_point``, ``features``, ``centres``, ``widths``,
    ``obs_norm``, ``variance``, ``sigma``, ``tau``, ``clip_actions``, ``env_kwargs``,
    ``learning_env_kwargs``, ``max_envs``, ``workers``: :mod:`~mopg.domains.gym.workers`) and
    ``name``. Errors, each one line: MO-Gymnasium not importable (:class:`MissingExtraError`,
    also an ``ImportError``), an unknown id (``ValueError`` with the close matches), an
    environment that is not multi-objective or whose action space is not a 1-D continuous
    ``Box`` (``ValueError`` naming the space), an unknown option or one without effect.
    """
    env_id = env_id.removeprefix(GYM_PREFIX)
    given = options.pop("env_id", env_id)
    if str(given).removeprefix(GYM_PREFIX) != env_id:
        raise ValueError(f"env_id option {given!r} contradicts the domain name gym:{env_id}")
    valid = [*_OPTION_NAMES, "name"]
    unknown = sorted(set(options) - set(valid))
    if unknown:
        raise ValueError(
            f"unknown option{'s' if len(unknown) > 1 else ''} {', '.join(unknown)} for gym domains; "
            f"valid options: {', '.join(valid)} (see `mopg describe gym:{env_id}`)"
        )
    workers = options.get("workers", 1)
    single = isinstance(workers, (int, np.integer)) and not isinstance(workers, bool)
    cls = GymDomain if single and workers == 1 else ParallelGymDomain  # (checked there)
    return cls(env_id, **options)


def gym_policy(
    domain: GymDomain,
    *,
    sigma: float | None = None,
    variance: VarianceKind | None = None,
    tau: float | None = None,
) -> LinearGaussianPolicy:
    """The linear-Gaussian policy on ``domain``'s features (same as ``domain.policy(...)``)."""
    return domain.policy(variance=variance, sigma=sigma, tau=tau)
