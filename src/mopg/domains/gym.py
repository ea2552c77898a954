"""MO-Gymnasium environments as mopg domains (sampled setting; ``pip install 'mopg[gym]'``).

``make_gym_domain("mo-mountaincarcontinuous-v0")`` (or ``"gym:..."``) wraps any registered
multi-objective environment with a 1-D continuous ``Box`` action space behind the batched
:class:`~mopg.domains.base.Domain` interface, so that :func:`~mopg.estimators.rollout`, the
sampled oracle and RA, PFA and PMGA use it like the built-in domains (docs/methods.md §15).
``mopg describe gym:ENV_ID`` prints its spaces, features and policy size.

Simulation. The adapter keeps a **pool** of environments, made once and reused by every later
rollout (it grows to the largest batch asked for; :func:`~mopg.estimators.rollout` bounds that
batch by ``max_envs``, default 64, or the episodes of one estimate if more). ``reset(n, rng)``
resets the first ``n`` with seeds ``rng.integers(2**31 − 1)``, so a run is reproducible from its
seed; ``step(s, a, rng) -> (s', r, done)`` steps **only the environments whose episode is still
running** (``done = terminated | truncated`` so far): a finished episode is never stepped again,
returns a zero reward, and counts no step. The adapter is stateful underneath (Gymnasium
environments are): ``step`` must follow the ``reset`` or ``step`` whose states it is given, and
the environments draw their own noise (``step``'s ``rng`` is unused). One domain object runs one
rollout at a time.

Horizon: the option ``horizon``, else the registered time limit, else the environment's own
``time_limit``. A ``horizon`` given for an environment registered with a time limit replaces that
limit; one beyond an environment's own ``time_limit`` is refused (raise it in ``env_kwargs``).

Returns (``returns``): ``"sum"`` (default) ``Σ_t r_t``, the undiscounted episode sum that
MO-Gymnasium and MORL-Baselines report; ``"average"`` ``(1/H) Σ_t r_t`` (the reservoir's
per-step convention, docs/methods.md §2; an episode that ends early adds nothing for its missing
steps); ``"discounted"`` ``Σ_t γ^t r_t`` with ``gamma`` (default 0.99). ``gamma`` with any other
kind has no effect and is refused.

Actions. The policy's raw Gaussian action is what the score uses (docs/methods.md §3); with
``clip_actions=True`` (default) the adapter clips it to the action space's bounds before passing
it on, as Gymnasium's ``ClipAction`` wrapper would.

Policy: the linear-Gaussian policy of docs/methods.md §3 on features ``φ(s)`` of the (optionally
normalised) observation, full ``M`` (``θ_mean = vec(M)``, column-major), then the variance:

* ``features``: ``"affine"`` (default) ``φ(s) = [1, s]``; ``"identity"`` ``φ(s) = s``; ``"rbf"``
  ``φ(s) = [1, exp(−‖s − c_i‖/w_i)]`` with ``centres`` ``(k, state_dim)`` and ``widths``
  (``centres=[[0], [50], [120], [160]], widths=[50, 20, 40, 50]`` is ``Reservoir.phi``);
* ``obs_norm``: ``"bounds"`` maps a bounded observation space onto ``[−1, 1]``; ``"running"``
  standardises by the mean and standard deviation of every observation the learning rollouts
  have seen (updated between rollouts, frozen for evaluation, saved with the run as
  ``result.json``'s ``domain_state``); ``"none"``. Default: ``"bounds"`` when every bound is
  finite, else ``"none"``;
* ``variance``: ``"fixed"`` (``σ = sigma``, default 0.1) or ``"logistic"`` (``v = τ/(1 + e^{−w})``,
  one learnable ``w`` per action, docs/methods.md §3): θ0 = 0 (``w = 0``) starts at
  ``σ² = τ/2``; give ``sigma`` (then ``τ = 2 sigma²``) or ``tau``.

Some environments have presets for these options (:data:`ENV_PRESETS`), chosen so that the
algorithms can move from θ0 = 0 (e.g. a wide, learnable σ on ``mo-mountaincarcontinuous-v0``,
whose time reward gives no gradient until an episode reaches the goal).

Points. ``utopia`` / ``antiutopia`` (indicators, normalised hypervolume): the options, else the
environment's own ``utopia`` / ``antiutopia`` attributes or the finite bounds of its
``reward_space``, read as per-step values and multiplied by ``Σ_t ω_t`` (``H`` for sums, 1 for
averages). ``ref_point`` (hypervolume in raw units, docs/methods.md §12): the option, else
MORL-Baselines' reference point for the MuJoCo environments, else the antiutopia.

Learning twin: ``learning_env_kwargs`` are merged over ``env_kwargs`` for the learning rollouts
only (e.g. ``{"penalize": true}`` on ``water-reservoir-v0``, the penalised learning physics of
docs/methods.md §2); learned policies are evaluated on the environment itself.
"""

from __future__ import annotations

import copy
import difflib
import warnings
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np

from mopg.domains.base import DomainBase
from mopg.domains.gym_protocol import Diagnostics, MeanActionPolicy
from mopg.estimators import rollout
from mopg.policies import LinearGaussianPolicy, VarianceKind

__all__ = ["GYM_PREFIX", "GymDomain", "MissingExtraError", "gym_policy", "make_gym_domain"]

GYM_PREFIX = "gym:"
INSTALL_HINT = "pip install 'mopg[gym]'"
GymFeatures = Literal["identity", "affine", "rbf"]
_FEATURES = ("identity", "affine", "rbf")


class MissingExtraError(ImportError, ValueError):
    """An optional dependency is missing; the one-line message says what to install.

    Also a ``ValueError``, so the command line prints it as one ``mopg: error: ...`` line.
    """


def _one_line(text: object) -> str:
    return " ".join(str(text).split())


def _import_gym() -> tuple[Any, Any]:
    """``(gymnasium, mo_gymnasium)``, or :class:`MissingExtraError` naming the extra."""
    try:
        import gymnasium
        import mo_gymnasium
    except ImportError as exc:
        missing = getattr(exc, "name", None) or "mo_gymnasium"
        raise MissingExtraError(
            f"gym domains need MO-Gymnasium ({missing} is not importable: {_one_line(exc)}); "
            f"install it with {INSTALL_HINT}"
        ) from None
    return gymnasium, mo_gymnasium


def _mo_ids(gymnasium: Any) -> list[str]:
    return sorted(
        k for k, spec in gymnasium.registry.items() if "mo_gymnasium" in str(spec.entry_point)
    )


def _check_registered(gymnasium: Any, env_id: str) -> None:
    if env_id in gymnasium.registry:
        return
    close = difflib.get_close_matches(env_id, list(gymnasium.registry), n=5, cutoff=0.5)
    if close:
        hint = f"close matches: {', '.join(close)}"
    else:
        hint = f"MO-Gymnasium environments: {', '.join(_mo_ids(gymnasium))}"
    raise ValueError(f"unknown Gymnasium environment id {env_id!r}; {hint}")


def _make_env(gymnasium: Any, mo_gymnasium: Any, env_id: str, env_kwargs: Mapping[str, Any]):
    """One environment, with construction errors turned into one-line ``ValueError`` s."""
    try:
        with warnings.catch_warnings():
            warnings.filterwarnings("ignore", message=".*precision lowered by casting.*")
            return mo_gymnasium.make(env_id, **dict(env_kwargs))
    except gymnasium.error.DependencyNotInstalled as exc:
        hint = (
            " (MuJoCo environments: pip install 'mopg[mujoco]')"
            if "mujoco" in str(exc).lower()
            else ""
        )
        raise MissingExtraError(
            f"{env_id} needs a dependency that is not installed: {_one_line(exc)}{hint}"
        ) from None
    except ImportError as exc:
        raise MissingExtraError(
            f"{env_id} needs a module that is not installed ({_one_line(exc)}); "
            "install the environment's extra of MO-Gymnasium"
        ) from None
    except TypeError as exc:
        raise ValueError(
            f"bad env_kwargs {dict(env_kwargs)!r} for {env_id}: {_one_line(exc)}"
        ) from None


def _per_step_points(env: Any, q: int) -> tuple[np.ndarray | None, np.ndarray | None]:
    """The environment's own utopia / antiutopia, else its finite reward-space bounds."""
    base = env.unwrapped

    def attr(name: str) -> np.ndarray | None:
        value = getattr(base, name, None)
        if isinstance(value, Mapping):
            value = value.get(q)
        if value is None:
            return None
        try:
            arr = np.asarray(value, dtype=float).reshape(-1)
        except (TypeError, ValueError):
            return None
        return arr if arr.shape == (q,) and np.all(np.isfinite(arr)) else None

    u, au = attr("utopia"), attr("antiutopia")
    space = base.reward_space
    if u is None and np.all(np.isfinite(space.high)):
        u = np.asarray(space.high, dtype=float).reshape(-1)
    if au is None and np.all(np.isfinite(space.low)):
        au = np.asarray(space.low, dtype=float).reshape(-1)
    return u, au


def _point(value: Any, q: int, key: str) -> tuple[float, ...]:
    arr = np.asarray(value, dtype=float).reshape(-1)
    if arr.shape != (q,) or not np.all(np.isfinite(arr)):
        raise ValueError(f"{key} must be {q} finite numbers (one per objective), got {value!r}")
    return tuple(arr.tolist())


#: Options of particular environments, used where the option is not given (module docstring).
ENV_PRESETS: dict[str, dict[str, Any]] = {
    # the time reward is -1 per step until the goal: with σ = 0.1 no episode of θ = 0 reaches it
    # and its gradient is exactly 0, with σ = 0.5 none of RA's chains found the goal (seed 100);
    # σ = 0.7 (learnable, τ = 2σ²) still explores to the goal, and its fuel chain goes to the
    # do-nothing end of the front (seed 100, the README's long command: fuel −3.7 as learned,
    # −0.15 as its mean action), where from σ = 1 every fuel chain pumped to the goal (−41 to −89)
    "mo-mountaincarcontinuous-v0": {"variance": "logistic", "tau": 0.98},
}
#: Reference points of the hypervolume in MORL-Baselines' examples (episode sums).
REF_POINTS: dict[str, tuple[float, ...]] = {
    "mo-halfcheetah-v5": (-100.0, -100.0),
    "mo-halfcheetah-v4": (-100.0, -100.0),
    "mo-hopper-v5": (-100.0, -100.0, -100.0),
    "mo-hopper-v4": (-100.0, -100.0, -100.0),
}
RETURNS = ("sum", "average", "discounted")
OBS_NORMS = ("none", "bounds", "running")
_VARIANCES = ("fixed", "logistic")


class RunningNorm:
    """Running mean and variance of observations (Chan et al.'s parallel update), shared by a
    domain and its learning twin; ``frozen`` stops the updates (evaluation)."""

    def __init__(self, dim: int) -> None:
        self.count = 0
        self.mean = np.zeros(dim)
        self.m2 = np.zeros(dim)
        self.frozen = False
        self._pending: list[np.ndarray] = []

    def record(self, obs: np.ndarray) -> None:
        if not self.frozen and len(obs):
            self._pending.append(np.array(obs, dtype=float))

    def fold(self) -> None:
        """Add the observations recorded since the last fold (called between rollouts)."""
        if not self._pending:
            return
        x = np.concatenate(self._pending)
        self._pending = []
        n, mean = len(x), x.mean(0)
        m2 = ((x - mean) ** 2).sum(0)
        total = self.count + n
        delta = mean - self.mean
        self.mean = self.mean + delta * n / total
        self.m2 = self.m2 + m2 + delta**2 * self.count * n / total
        self.count = total

    @property
    def std(self) -> np.ndarray:
        if self.count < 2:
            return np.ones_like(self.mean)
        return np.sqrt(self.m2 / self.count + 1e-8)

    def __call__(self, s: np.ndarray) -> np.ndarray:
        if self.count < 2:  # no statistics yet: the raw observation
            return s
        return np.clip((s - self.mean) / self.std, -10.0, 10.0)

    def state(self) -> dict[str, Any]:
        self.fold()
        return {"obs_count": self.count, "obs_mean": self.mean.tolist(),
                "obs_m2": self.m2.tolist()}  # fmt: skip

    def load(self, state: dict[str, Any]) -> None:
        self.count = int(state["obs_count"])
        self.mean = np.asarray(state["obs_mean"], dtype=float)
        self.m2 = np.asarray(state["obs_m2"], dtype=float)
        self._pending = []


@dataclass(frozen=True, eq=False)
class GymDomain(DomainBase):
    """A registered MO-Gymnasium environment with a 1-D continuous ``Box`` action space as a
    batched domain (see the module docstring). Build it with :func:`make_gym_domain`."""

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
    name: str = field(default="", compare=False)

    #: Not a run setting (it is the domain name); a run's config records :meth:`options`.
    hidden_options = ("env_id",)

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        # the options as given (None = "the environment's"), before any default is resolved
        set_(self, "_options", copy.deepcopy({k: getattr(self, k) for k in _OPTION_NAMES}))
        env_id = self.env_id.removeprefix(GYM_PREFIX)
        set_(self, "env_id", env_id)
        for key in ("env_kwargs", "learning_env_kwargs"):
            value = getattr(self, key)
            if not isinstance(value, Mapping):
                raise ValueError(f"{key} must be a mapping, got {value!r}")
            set_(self, key, dict(value))
        if (
            isinstance(self.max_envs, bool)
            or not isinstance(self.max_envs, int)
            or self.max_envs < 1
        ):
            raise ValueError(f"max_envs must be a positive integer, got {self.max_envs!r}")
        gymnasium, mo_gymnasium = _import_gym()
        _check_registered(gymnasium, env_id)
        set_(self, "_gym", (gymnasium, mo_gymnasium))
        set_(self, "_limit_kwargs", {})
        env = _make_env(gymnasium, mo_gymnasium, env_id, self.env_kwargs)
        try:
            self._inspect(gymnasium, env)
        except BaseException:
            env.close()
            raise
        if self._limit_kwargs:  # the horizon replaces the registered time limit
            env.close()
            env = self._new_env()
        set_(self, "_pool", [env])
        set_(self, "_n", 0)
        set_(self, "_norm", RunningNorm(self._state_dim))
        set_(self, "_diag", None)
        set_(self, "_setup_samples", 0)
        if not self.name:
            set_(self, "name", f"{GYM_PREFIX}{env_id}")

    # ----------------------------------------------------------------------------- options
    def _inspect(self, gymnasium: Any, env: Any) -> None:
        """Validate the spaces and the options, and resolve the defaults that the env defines."""
        set_ = object.__setattr__
        env_id = self.env_id
        Box = gymnasium.spaces.Box
        reward_space = getattr(env.unwrapped, "reward_space", None)
        if not isinstance(reward_space, Box) or len(reward_space.shape) != 1:
            raise ValueError(
                f"{env_id} is not a multi-objective environment (no 1-D Box reward_space); "
                "use an MO-Gymnasium environment"
            )
        act = env.action_space
        if not (
            isinstance(act, Box) and len(act.shape) == 1 and np.issubdtype(act.dtype, np.floating)
        ):
            raise ValueError(
                f"{env_id} has action space {act}; gym domains need a 1-D continuous Box action "
                "space, e.g. water-reservoir-v0, mo-mountaincarcontinuous-v0, mo-hopper-v5, "
                "mo-halfcheetah-v5 (`mopg describe gym:ENV_ID` shows an environment's spaces)"
            )
        obs = env.observation_space
        if not isinstance(obs, Box):
            raise ValueError(
                f"{env_id} has observation space {obs}; gym domains need a Box observation space"
            )
        q = int(reward_space.shape[0])
        set_(self, "_q", q)
        set_(self, "_state_dim", int(np.prod(obs.shape)))
        set_(self, "_action_dim", int(act.shape[0]))
        set_(self, "_action_low", np.asarray(act.low, dtype=float))
        set_(self, "_action_high", np.asarray(act.high, dtype=float))
        set_(self, "_action_dtype", act.dtype)
        set_(self, "_obs_low", np.asarray(obs.low, dtype=float).reshape(-1))
        set_(self, "_obs_high", np.asarray(obs.high, dtype=float).reshape(-1))
        set_(self, "_spaces", {"observation": str(obs), "action": str(act),
                               "reward": str(reward_space)})  # fmt: skip
        self._resolve_horizon(env)
        self._resolve_returns()
        self._resolve_policy()
        self._check_features()
        u_step, au_step = _per_step_points(env, q)
        weight = {"sum": float(self.horizon), "average": 1.0}.get(
            self.returns, float(np.sum(self.step_weights()))
        )  # Σ_t ω_t
        for key, given, auto in (
            ("utopia", self.utopia, u_step),
            ("antiutopia", self.antiutopia, au_step),
        ):
            if given is not None:
                set_(self, key, _point(given, q, key))
            elif auto is not None and auto.shape == (q,):
                set_(self, key, tuple((weight * auto).tolist()))
        if self.ref_point is not None:
            set_(self, "ref_point", _point(self.ref_point, q, "ref_point"))
        elif env_id in REF_POINTS and len(REF_POINTS[env_id]) == q and self.returns == "sum":
            set_(self, "ref_point", REF_POINTS[env_id])
        elif self.antiutopia is not None:
            set_(self, "ref_point", tuple(self.antiutopia))

    def _resolve_horizon(self, env: Any) -> None:
        set_ = object.__setattr__
        registered = env.spec.max_episode_steps if env.spec is not None else None
        own = getattr(env.unwrapped, "time_limit", None)
        horizon = self.horizon
        if horizon is not None:
            if (
                isinstance(horizon, bool)
                or not isinstance(horizon, (int, np.integer))
                or horizon < 1
            ):
                raise ValueError(f"horizon must be a positive integer, got {horizon!r}")
            if registered is not None and horizon != registered:
                set_(self, "_limit_kwargs", {"max_episode_steps": int(horizon)})
            elif registered is None and isinstance(own, (int, np.integer)) and horizon > own:
                raise ValueError(
                    f"horizon {horizon} exceeds {self.env_id}'s own time limit of {own} steps "
                    f'(episodes end there); raise it with env_kwargs={{"time_limit": {horizon}}}'
                )
        else:
            horizon = registered if registered is not None else own
        if horizon is None:
            raise ValueError(f"{self.env_id} has no episode limit; give the option horizon=H")
        set_(self, "horizon", int(horizon))

    def _resolve_returns(self) -> None:
        set_ = object.__setattr__
        if self.returns not in RETURNS:
            raise ValueError(
                f"unknown returns {self.returns!r}; expected one of {', '.join(RETURNS)}"
            )
        if self.returns != "discounted":
            if self.gamma is not None:
                raise ValueError(
                    f"gamma has no effect with returns={self.returns!r}; use "
                    "returns='discounted' to discount"
                )
            return
        gamma = 0.99 if self.gamma is None else self.gamma
        if isinstance(gamma, bool) or not isinstance(gamma, (int, float)) or not 0 < gamma < 1:
            raise ValueError(
                f"gamma must be in (0, 1) for returns='discounted' (1 is returns='sum'), got {gamma!r}"
            )
        set_(self, "gamma", float(gamma))

    def _resolve_policy(self) -> None:
        set_ = object.__setattr__
        preset = ENV_PRESETS.get(self.env_id, {})
        # the preset's variance, sigma and tau go together: only when variance is not given
        keys = ("variance", "sigma", "tau", "obs_norm") if self.variance is None else ("obs_norm",)
        for key in keys:
            if getattr(self, key) is None and key in preset:
                set_(self, key, preset[key])
        if self.variance is None:
            set_(self, "variance", "fixed")
        if self.variance not in _VARIANCES:
            raise ValueError(
                f"unknown variance {self.variance!r}; expected one of {', '.join(_VARIANCES)}"
            )
        given_sigma = self.sigma
        sigma = 0.1 if self.sigma is None else self.sigma
        if isinstance(sigma, bool) or not isinstance(sigma, (int, float)) or not sigma > 0:
            raise ValueError(f"sigma must be a number > 0, got {sigma!r}")
        set_(self, "sigma", float(sigma))
        if self.variance == "fixed":
            if self.tau is not None:
                raise ValueError("tau has no effect with variance='fixed'; use variance='logistic'")
        elif self.tau is None:
            set_(self, "tau", 2.0 * self.sigma**2)  # θ0 = 0 (w = 0) starts at σ = sigma
        else:
            if given_sigma is not None:
                raise ValueError(
                    "sigma has no effect with variance='logistic' and tau: w = 0 starts at "
                    "sigma² = tau/2; give one of them"
                )
            tau = self.tau
            if isinstance(tau, bool) or not isinstance(tau, (int, float)) or not tau > 0:
                raise ValueError(f"tau (the largest variance) must be a number > 0, got {tau!r}")
            set_(self, "tau", float(tau))
            set_(self, "sigma", float(np.sqrt(tau / 2.0)))
        bounded = bool(np.all(np.isfinite(self._obs_low)) and np.all(np.isfinite(self._obs_high)))
        if self.obs_norm is None:
            set_(self, "obs_norm", "bounds" if bounded else "none")
        if self.obs_norm not in OBS_NORMS:
            raise ValueError(
                f"unknown obs_norm {self.obs_norm!r}; expected one of {', '.join(OBS_NORMS)}"
            )
        if self.obs_norm == "bounds" and not bounded:
            raise ValueError(
                f"obs_norm='bounds' needs a bounded observation space; {self.env_id}'s is "
                f"{self._spaces['observation']} (use obs_norm='running')"
            )

    def _check_features(self) -> None:
        set_ = object.__setattr__
        if self.features not in _FEATURES:
            raise ValueError(
                f"unknown gym features {self.features!r}; expected one of {', '.join(_FEATURES)}"
            )
        if self.features != "rbf":
            if self.centres is not None or self.widths is not None:
                raise ValueError(
                    f"centres and widths only apply to features='rbf', not {self.features!r}"
                )
            return
        if self.centres is None or self.widths is None:
            raise ValueError(
                "features='rbf' needs centres=[[...], ...] and widths=[...] (or one width)"
            )
        c = np.asarray(self.centres, dtype=float)
        if c.ndim == 1 and self._state_dim == 1:
            c = c[:, None]
        if c.ndim != 2 or c.shape[1] != self._state_dim or c.shape[0] < 1:
            raise ValueError(
                f"centres must have shape (k, {self._state_dim}) for {self.env_id}, got {c.shape}"
            )
        w = np.asarray(self.widths, dtype=float).reshape(-1)
        if w.size == 1:
            w = np.full(c.shape[0], w[0])
        if w.shape != (c.shape[0],) or not np.all(np.isfinite(w)) or np.any(w <= 0):
            raise ValueError(
                f"widths must be one positive number or {c.shape[0]} of them, got {self.widths!r}"
            )
        set_(self, "centres", tuple(tuple(row) for row in c.tolist()))
        set_(self, "widths", tuple(w.tolist()))
        set_(self, "_c", c)
        set_(self, "_w", w)

    def options(self) -> dict[str, Any]:
        """The constructor options as given, ``None`` where the environment's default is used.

        ``make_gym_domain(domain.env_id, **domain.options())`` rebuilds this domain; unlike the
        fields (which hold the resolved values), changing one option here and rebuilding
        re-resolves the others (e.g. the points after ``env_kwargs={"nO": 3}``).
        """
        return copy.deepcopy(self._options)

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
        if self.features == "identity":
            return self._state_dim
        if self.features == "affine":
            return 1 + self._state_dim
        return 1 + len(self.centres)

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
        """Policy features ``s[..., state_dim] -> φ[..., n_features]`` (module docstring)."""
        s = np.asarray(s, dtype=float)
        if self.obs_norm == "bounds":
            s = 2.0 * (s - self._obs_low) / (self._obs_high - self._obs_low) - 1.0
        elif self.obs_norm == "running":
            s = self._norm(s)
        if self.features == "identity":
            return s
        ones = np.ones((*s.shape[:-1], 1))
        if self.features == "affine":
            return np.concatenate([ones, s], axis=-1)
        dist = np.sqrt(((s[..., None, :] - self._c) ** 2).sum(-1))
        return np.concatenate([ones, np.exp(-dist / self._w)], axis=-1)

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
        twin = getattr(self, "_twin", None)
        if twin is None:
            options = {**self._options, "env_kwargs": {**self.env_kwargs,
                                                       **self.learning_env_kwargs},
                       "learning_env_kwargs": {}}  # fmt: skip
            twin = GymDomain(self.env_id, **options, name=self.name)
            object.__setattr__(twin, "_norm", self._norm)
            object.__setattr__(self, "_twin", twin)
        return twin

    def evaluate_policies(
        self,
        theta: np.ndarray,
        *,
        episodes: int,
        rng: np.random.Generator,
        deterministic: bool = False,
    ) -> np.ndarray:
        """Mean returns ``J[n, q]`` of the policies ``theta[n, d]`` over ``episodes`` episodes."""
        theta = np.atleast_2d(np.asarray(theta, dtype=float))
        if len(theta) == 0:
            return np.zeros((0, self.n_obj))
        unique, inverse = np.unique(theta, axis=0, return_inverse=True)
        policy = self.policy()
        if deterministic:
            policy = MeanActionPolicy(policy)
        self._norm.frozen = True
        self._norm.fold()
        try:
            batch = rollout(self, policy, unique, episodes=episodes, horizon=self.horizon,
                            rng=rng, scores=False)  # fmt: skip
        finally:
            self.close()
        return batch.returns.mean(1)[np.asarray(inverse).reshape(-1)]

    # ----------------------------------------------------------------------------- learning state
    def start_learning(self) -> None:
        """Learning rollouts follow: the running observation statistics record what they see."""
        self._norm.frozen = False

    def freeze(self) -> None:
        """Evaluation follows: the observation statistics stay as they are."""
        self._norm.frozen = True

    def watch(self, diagnostics: Diagnostics) -> None:
        """Keep the learning oracle's diagnostics for :meth:`run_state` and :meth:`cannot_move`."""
        object.__setattr__(self, "_diag", diagnostics)

    def record_vertices(self, vertex_theta: np.ndarray) -> None:
        """Keep PMGA's vertex policies for :meth:`run_state`."""
        object.__setattr__(self, "_vertices", np.asarray(vertex_theta, dtype=float))

    def add_setup_samples(self, steps: int) -> None:
        """Count environment steps spent before learning (PMGA's vertex search)."""
        object.__setattr__(self, "_setup_samples", self._setup_samples + int(steps))

    def run_state(self) -> dict[str, Any]:
        """What a run must keep to re-evaluate its policies (``result.json``'s ``domain_state``):
        the observation statistics (``obs_norm='running'``), PMGA's vertex policies, the
        environment steps spent before learning (vertex search) and the learning diagnostics."""
        out: dict[str, Any] = {}
        if self.obs_norm == "running":
            out.update(self._norm.state())
        if getattr(self, "_vertices", None) is not None:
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
    def _new_env(self) -> Any:
        gymnasium, mo_gymnasium = self._gym
        return _make_env(gymnasium, mo_gymnasium, self.env_id,
                         {**self._limit_kwargs, **self.env_kwargs})  # fmt: skip

    def _flat(self, obs: Any) -> np.ndarray:
        return np.asarray(obs, dtype=float).reshape(self._state_dim)

    def reset(self, n: int, rng: np.random.Generator) -> np.ndarray:
        """Reset ``n`` environments of the pool (seeds drawn from ``rng``; the pool grows when
        needed); initial states ``(n, state_dim)``."""
        n = int(n)
        if n < 1:
            raise ValueError(f"need n >= 1 environments, got {n}")
        if self._pool is None:
            object.__setattr__(self, "_pool", [])
        self._norm.fold()
        while len(self._pool) < n:
            self._pool.append(self._new_env())
        seeds = rng.integers(0, 2**31 - 1, size=n)
        obs = np.empty((n, self._state_dim))
        for i in range(n):
            obs[i] = self._flat(self._pool[i].reset(seed=int(seeds[i]))[0])
        object.__setattr__(self, "_n", n)
        object.__setattr__(self, "_done", np.zeros(n, dtype=bool))
        object.__setattr__(self, "_obs", obs)
        self._norm.record(obs)
        return obs.copy()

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
        r = np.zeros((n, self._q))
        obs, done, pool = self._obs, self._done, self._pool
        live = np.flatnonzero(~done)
        for i in live:
            o, ri, term, trunc, _ = pool[i].step(a[i])
            obs[i] = self._flat(o)
            r[i] = ri
            if term or trunc:
                done[i] = True
        self._norm.record(obs[live])
        return obs.copy(), r, done.copy()

    def close(self) -> None:
        """Close the environments of the pool (a later ``reset`` makes new ones)."""
        for env in self._pool or ():
            env.close()
        object.__setattr__(self, "_pool", [])
        object.__setattr__(self, "_n", 0)
        twin = getattr(self, "_twin", None)
        if twin is not None:
            twin.close()

    def __getstate__(self) -> dict[str, Any]:
        state = dict(self.__dict__)
        state.update(_pool=None, _n=0, _gym=None, _twin=None, _diag=None)
        return state

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__dict__.update(state)
        object.__setattr__(self, "_gym", _import_gym())


def default_budget(horizon: int) -> int:
    """Default learning budget: 5,000 episodes of the horizon, at most 2 million steps."""
    return int(min(2_000_000, 5_000 * horizon))


_OPTION_NAMES = tuple(f for f in GymDomain.__dataclass_fields__ if f not in ("env_id", "name"))


def make_gym_domain(env_id: str, /, **options: Any) -> GymDomain:
    """A :class:`GymDomain` for ``env_id`` (``"ENV_ID"`` or ``"gym:ENV_ID"``), validated.

    Options (keyword): those of the module docstring (``horizon``, ``returns``, ``gamma``,
    ``utopia``, ``antiutopia``, ``ref_point``, ``features``, ``centres``, ``widths``,
    ``obs_norm``, ``variance``, ``sigma``, ``tau``, ``clip_actions``, ``env_kwargs``,
    ``learning_env_kwargs``, ``max_envs``) and ``name``. Errors, each one line: MO-Gymnasium not
    importable (:class:`MissingExtraError`, also an ``ImportError``), an unknown id
    (``ValueError`` with the close matches), an environment that is not multi-objective or whose
    action space is not a 1-D continuous ``Box`` (``ValueError`` naming the space), an unknown
    option or one without effect.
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
    return GymDomain(env_id, **options)


def gym_policy(
    domain: GymDomain,
    *,
    sigma: float | None = None,
    variance: VarianceKind | None = None,
    tau: float | None = None,
) -> LinearGaussianPolicy:
    """The linear-Gaussian policy on ``domain``'s features (same as ``domain.policy(...)``)."""
    return domain.policy(variance=variance, sigma=sigma, tau=tau)
