"""MO-Gymnasium environments as mopg domains (sampled setting only; needs ``pip install 'mopg[gym]'``).

``make_gym_domain("water-reservoir-v0")`` (or ``"gym:water-reservoir-v0"``) wraps any registered
multi-objective environment with a 1-D continuous ``Box`` action space behind the batched
:class:`~mopg.estimators.Domain` protocol, so that :func:`~mopg.estimators.rollout` and
:class:`~mopg.oracles.SampledOracle` use it like the built-in domains:

* ``reset(n, rng)`` makes (or re-uses, when ``n`` is unchanged) a vector of ``n`` environments
  (``mo_gymnasium.wrappers.vector.MOSyncVectorEnv``) and resets environment ``i`` with the seed
  ``rng.integers(2**31 − 1)`` drawn for it, so a run is reproducible from ``rng``'s seed;
  observations come back flattened to ``s[n, state_dim]`` (float64);
* ``step(s, a, rng) -> (s'[n, state_dim], r[n, q], done[n])`` steps all ``n`` environments once.
  ``done = terminated | truncated``; after it, :func:`~mopg.estimators.rollout` ignores that
  episode (the vector env auto-resets it on the next step, returning a zero reward that is masked).

Unlike the built-in domains the adapter is **stateful** underneath (Gymnasium environments are):
``step`` must follow the ``reset`` (or ``step``) whose states it is given, ``s`` is only checked
for its batch size, and the environments draw their own noise from the generators seeded at reset
(``step``'s ``rng`` is unused). One domain object runs one rollout at a time.

Actions. The policy's raw Gaussian action is what the score uses (docs/methods.md §2). With
``clip_actions=True`` (default) the adapter clips it to the action space's bounds before passing it
on, as Gymnasium's ``ClipAction`` wrapper would: the space is the set of valid actions and several
environments do not check it (``water-reservoir-v0``: ``Box(0, inf)`` with its own clipping to the
feasible release ``[max(s − 100, 0), s]`` inside, so the outer clip changes nothing unless
``penalize=True``, where it hides the penalty for negative releases; ``mo-mountaincarcontinuous-v0``
clips to ``[−1, 1]`` itself). ``clip_actions=False`` passes the raw action through.

Returns. ``averaged=True`` (default): per-step averages ``(1/H) Σ_t r_t`` (the reservoir's
convention, docs/methods.md §2); ``averaged=False``: ``Σ_t γ^t r_t`` with ``gamma`` (default 1).

Utopia / antiutopia (for the indicators and the hypervolume), in the units of the returns. In order:
the ``utopia`` / ``antiutopia`` options; else the environment's own ``utopia`` / ``antiutopia``
attributes (a sequence of length ``q`` or a dict keyed by ``q``, as ``water-reservoir-v0``
defines them), read as per-step values; else the finite bounds of its ``reward_space``
(``high`` / ``low``), per-step values too. Per-step values are returned as they are when
``averaged=True`` and multiplied by ``Σ_t ω_t = Σ_{t<H} γ^t`` otherwise. Where none is known the
field is ``None``. The fields hold the resolved values; :meth:`GymDomain.options` gives the
options as given (``None`` = resolved from the environment), which is what a run's configuration
should record so that changing, e.g., ``env_kwargs={"nO": 3}`` re-resolves the points.

Features ``φ(s)`` of the linear-Gaussian policy (:meth:`GymDomain.policy`, :func:`gym_policy`):

* ``"identity"`` (default): ``φ(s) = s``;
* ``"affine"``: ``φ(s) = [1, s]``;
* ``"rbf"``: ``φ(s) = [1, exp(−‖s − c_i‖/w_i)]``, bias first, then one radial function of the
  Euclidean distance (not squared) per centre — docs/methods.md §3's reservoir features for a 1-D state
  (``centres=[[0], [50], [120], [160]], widths=[50, 20, 40, 50]`` reproduces
  ``Reservoir.phi``). ``centres`` is ``(k, state_dim)`` (a flat list when ``state_dim = 1``),
  ``widths`` one number or ``k``.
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
        raise MissingExtraError(
            f"{env_id} needs a dependency that is not installed: {_one_line(exc)}"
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


def _presets(q: int, algorithm: str) -> dict[str, Any]:
    """RA/PFA defaults on gym domains: θ0 = 0 on the domain's features (``theta0`` null)."""
    if algorithm == "ra":
        return {"directions": {2: 20, 3: 10}.get(q, 5), "alpha": 0.1, "tol": 0.05,
                "step_tol": 0.0, "max_iter": 100, "unit_gradients": True}  # fmt: skip
    if algorithm == "pfa":
        return {
            "alpha_opt": 0.1, "alpha": 0.1, "alpha_corr": 0.1, "tol_opt": 0.05, "tol_corr": 0.05,
            "unit_step": True, "unit_gradients": True, "max_opt_iter": 200, "max_corr_iter": 10,
            "max_points": 500, "require_improvement": False,
        }  # fmt: skip
    return {}


@dataclass(frozen=True, eq=False)
class GymDomain(DomainBase):
    """A registered MO-Gymnasium environment with a 1-D continuous ``Box`` action space as a
    batched domain (see the module docstring). Build it with :func:`make_gym_domain`."""

    env_id: str
    horizon: int | None = None
    gamma: float = 1.0
    averaged: bool = True
    utopia: tuple[float, ...] | None = None
    antiutopia: tuple[float, ...] | None = None
    features: GymFeatures = "identity"
    centres: tuple[tuple[float, ...], ...] | None = None
    widths: tuple[float, ...] | None = None
    clip_actions: bool = True
    env_kwargs: dict[str, Any] = field(default_factory=dict)
    name: str = field(default="", compare=False)

    #: Not a run setting (it is the domain name); a run's config should record :meth:`options`.
    config_hidden = ("env_id",)

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        # the options as given (None = "the environment's"), before any default is resolved
        set_(self, "_options", copy.deepcopy({k: getattr(self, k) for k in _OPTION_NAMES}))
        env_id = self.env_id.removeprefix(GYM_PREFIX)
        set_(self, "env_id", env_id)
        if not isinstance(self.env_kwargs, Mapping):
            raise ValueError(f"env_kwargs must be a mapping, got {self.env_kwargs!r}")
        set_(self, "env_kwargs", dict(self.env_kwargs))
        gymnasium, mo_gymnasium = _import_gym()
        _check_registered(gymnasium, env_id)
        env = _make_env(gymnasium, mo_gymnasium, env_id, self.env_kwargs)
        try:
            self._inspect(gymnasium, env)
        finally:
            env.close()
        set_(self, "_gym", (gymnasium, mo_gymnasium))
        set_(self, "_vec", None)
        set_(self, "_n", 0)
        if not self.name:
            set_(self, "name", f"{GYM_PREFIX}{env_id}")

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
                f"{env_id} has action space {act}; gym domains need a 1-D continuous Box action space"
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
        # horizon: the option, else the registered time limit, else the env's own `time_limit`
        horizon = self.horizon
        if horizon is None:
            horizon = env.spec.max_episode_steps if env.spec is not None else None
        if horizon is None:
            horizon = getattr(env.unwrapped, "time_limit", None)
        if horizon is None:
            raise ValueError(f"{env_id} has no episode limit; give the option horizon=H")
        if isinstance(horizon, bool) or not isinstance(horizon, (int, np.integer)) or horizon < 1:
            raise ValueError(f"horizon must be a positive integer, got {horizon!r}")
        set_(self, "horizon", int(horizon))
        if not isinstance(self.gamma, (int, float)) or not (0.0 < float(self.gamma) <= 1.0):
            raise ValueError(f"gamma must be in (0, 1], got {self.gamma!r}")
        set_(self, "gamma", float(self.gamma))
        self._check_features()
        u_step, au_step = _per_step_points(env, q)
        weight = 1.0 if self.averaged else float(np.sum(self.gamma ** np.arange(self.horizon)))
        for key, given, auto in (
            ("utopia", self.utopia, u_step),
            ("antiutopia", self.antiutopia, au_step),
        ):
            if given is not None:
                set_(self, key, _point(given, q, key))
            elif auto is not None and auto.shape == (q,):
                set_(self, key, tuple((weight * auto).tolist()))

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
        fields (which hold the resolved horizon and points), changing one option here and
        rebuilding re-resolves the others (e.g. the points after ``env_kwargs={"nO": 3}``).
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
        return self.gamma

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

    # ----------------------------------------------------------------------------- features
    def phi(self, s: np.ndarray) -> np.ndarray:
        """Policy features ``s[..., state_dim] -> φ[..., n_features]`` (module docstring)."""
        s = np.asarray(s, dtype=float)
        if self.features == "identity":
            return s
        ones = np.ones((*s.shape[:-1], 1))
        if self.features == "affine":
            return np.concatenate([ones, s], axis=-1)
        dist = np.sqrt(((s[..., None, :] - self._c) ** 2).sum(-1))
        return np.concatenate([ones, np.exp(-dist / self._w)], axis=-1)

    def policy(
        self, *, variance: VarianceKind = "fixed", sigma: float = 0.1, tau: float = 1.0
    ) -> LinearGaussianPolicy:
        """The linear-Gaussian policy ``a ~ N(M φ(s), diag(v))`` on :meth:`phi` (full ``M``)."""
        return LinearGaussianPolicy(
            n_features=self.n_features, n_actions=self._action_dim, mean="full",
            variance=variance, sigma=sigma, tau=tau, features=self.phi,
        )  # fmt: skip

    # ----------------------------------------------------------------------------- experiments
    def settings(self, algorithm: str) -> tuple[str, ...]:
        """RA and PFA, sampled (PMGA needs vertex policies found first)."""
        return ("sampled",) if algorithm in ("ra", "pfa") else ()

    def algorithm_defaults(self, algorithm: str, setting: str) -> dict[str, Any]:
        return {**super().algorithm_defaults(algorithm, setting), **_presets(self.n_obj, algorithm)}

    def policy_oracle(
        self, n_params: int, *, exact: bool, episodes: int, horizon: int | None
    ) -> tuple[Any, dict[str, Any]]:
        if exact:
            raise ValueError(f"{self.name} has no closed form; use --episodes N (Monte Carlo)")
        policy = self.policy()
        if n_params != policy.d:
            raise ValueError(
                f"--theta has {n_params} values; {self.name} with features {self.features!r} "
                f"takes {policy.d} ({self.action_dim} action(s) x {self.n_features} features, "
                f"column-major; sigma = {policy.sigma} is fixed)"
            )
        oracle, info = super().policy_oracle(
            n_params, exact=False, episodes=episodes, horizon=horizon
        )
        returns = "per-step average" if self.averaged else f"discounted (gamma {self.gamma})"
        return oracle, {"setting": "sampled", "returns": returns, "episodes": episodes,
                        "horizon": info["horizon"]}  # fmt: skip

    # ----------------------------------------------------------------------------- simulator
    def _make_vector(self, n: int) -> Any:
        gymnasium, mo_gymnasium = self._gym
        from mo_gymnasium.wrappers.vector import MOSyncVectorEnv

        env_id, kwargs = self.env_id, self.env_kwargs
        with warnings.catch_warnings():
            warnings.filterwarnings("ignore", message=".*precision lowered by casting.*")
            return MOSyncVectorEnv(
                [lambda: _make_env(gymnasium, mo_gymnasium, env_id, kwargs) for _ in range(n)]
            )

    def _flat(self, obs: np.ndarray, n: int) -> np.ndarray:
        return np.asarray(obs, dtype=float).reshape(n, self._state_dim)

    def reset(self, n: int, rng: np.random.Generator) -> np.ndarray:
        """Reset ``n`` environments (seeds drawn from ``rng``); initial states ``(n, state_dim)``."""
        n = int(n)
        if n < 1:
            raise ValueError(f"need n >= 1 environments, got {n}")
        if self._vec is None or self._n != n:
            self.close()
            object.__setattr__(self, "_vec", self._make_vector(n))
            object.__setattr__(self, "_n", n)
        seeds = rng.integers(0, 2**31 - 1, size=n)
        obs, _ = self._vec.reset(seed=[int(x) for x in seeds])
        return self._flat(obs, n)

    def step(
        self, s: np.ndarray, a: np.ndarray, rng: np.random.Generator
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Step every environment once: ``(s'[n, state_dim], r[n, q], done[n])``."""
        del rng  # the environments use their own generators, seeded at reset
        n = self._n
        if self._vec is None or np.shape(s)[0] != n:
            raise ValueError(
                f"{self.name}: step needs the states of the last reset ({n} environments), "
                f"got a batch of {np.shape(s)[0]}; call reset(n, rng) first"
            )
        a = np.asarray(a, dtype=float).reshape(n, self._action_dim)
        if self.clip_actions:
            a = np.clip(a, self._action_low, self._action_high)
        obs, r, terminated, truncated, _ = self._vec.step(a.astype(self._action_dtype))
        r = np.asarray(r, dtype=float).reshape(n, self._q)
        done = np.logical_or(terminated, truncated).reshape(n)
        return self._flat(obs, n), r, done

    def close(self) -> None:
        """Close the environments (a later ``reset`` makes new ones)."""
        if self._vec is not None:
            self._vec.close()
            object.__setattr__(self, "_vec", None)
            object.__setattr__(self, "_n", 0)

    def __getstate__(self) -> dict[str, Any]:
        state = dict(self.__dict__)
        state.update(_vec=None, _n=0, _gym=None)
        return state

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__dict__.update(state)
        object.__setattr__(self, "_gym", _import_gym())


_OPTION_NAMES = tuple(f for f in GymDomain.__dataclass_fields__ if f not in ("env_id", "name"))


def make_gym_domain(env_id: str, /, **options: Any) -> GymDomain:
    """A :class:`GymDomain` for ``env_id`` (``"ENV_ID"`` or ``"gym:ENV_ID"``), validated.

    Options (keyword): ``horizon``, ``gamma``, ``averaged``, ``utopia``, ``antiutopia``,
    ``features``, ``centres``, ``widths``, ``clip_actions``, ``env_kwargs`` (passed to
    ``mo_gymnasium.make``), ``name``. Errors, each one line: MO-Gymnasium not importable
    (:class:`MissingExtraError`, also an ``ImportError``), an unknown id (``ValueError`` with the
    close matches), an environment that is not multi-objective or whose action space is not a 1-D
    continuous ``Box`` (``ValueError`` naming the space), an unknown option.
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
            f"valid options: {', '.join(valid)}"
        )
    return GymDomain(env_id, **options)


def gym_policy(
    domain: GymDomain,
    *,
    sigma: float = 0.1,
    variance: VarianceKind = "fixed",
    tau: float = 1.0,
) -> LinearGaussianPolicy:
    """The linear-Gaussian policy on ``domain``'s features (same as ``domain.policy(...)``)."""
    return domain.policy(variance=variance, sigma=sigma, tau=tau)
