"""MO-Gymnasium itself, for :mod:`mopg.domains.gym`: importing it when a gym domain is built,
checking an id, making an environment, validating its spaces, its own per-step points, and the
presets and reference points of particular environments."""

from __future__ import annotations

import contextlib
import difflib
import warnings
from collections.abc import Iterator, Mapping
from typing import Any

import numpy as np

GYM_PREFIX = "gym:"
INSTALL_HINT = "pip install 'mopg[gym]'"

#: Options of particular environments, used where the option is not given (:mod:`mopg.domains.gym`).
ENV_PRESETS: dict[str, dict[str, Any]] = {
    # the time reward is -1 per step until the goal: with σ = 0.1 no episode of θ = 0 reaches it
    # and its gradient is exactly 0, with σ = 0.5 none of RA's chains found the goal (seed 100);
    # σ = 0.7 (learnable, τ = 2σ²) still explores to the goal, and its fuel chain goes to the
    # do-nothing end of the front (seed 100, the README's long command: fuel −3.7 as learned,
    # −0.15 as its mean action), where from σ = 1 every fuel chain pumped to the goal (−41 to −89)
    "mo-mountaincarcontinuous-v0": {"variance": "logistic", "tau": 0.98},
}
#: Reference points of the hypervolume in MORL-Baselines' examples and published runs
#: (``examples/pgmorl_halfcheetah.py``, ``gpi_pd_hopper.py``, ``morld_hopper.py``), which apply
#: them to the discounted returns (γ = 0.99) of its evaluation protocol
#: (:mod:`mopg.domains.gym.evaluation`); mopg's ``hypervolume_ref`` applies them to the run's
#: returns, sums or discounted.
REF_POINTS: dict[str, tuple[float, ...]] = {
    "mo-halfcheetah-v5": (-100.0, -100.0),
    "mo-halfcheetah-v4": (-100.0, -100.0),
    "mo-hopper-2obj-v5": (-100.0, -100.0),
    "mo-hopper-2d-v4": (-100.0, -100.0),
    "mo-hopper-v5": (-100.0, -100.0, -100.0),
    "mo-hopper-v4": (-100.0, -100.0, -100.0),
}


class MissingExtraError(ImportError, ValueError):
    """An optional dependency is missing; the one-line message says what to install.

    Also a ``ValueError``, so the command line prints it as one ``mopg: error: ...`` line.
    """


def _one_line(text: object) -> str:
    return " ".join(str(text).split())


def _import_gym() -> tuple[Any, Any]:
    """``(gymnasium, mo_gymnasium)``, or :class:`MissingExtraError` naming the extra."""
    try:
        import gymnasium  # deferred: an optional extra, imported when a gym domain is built
        import mo_gymnasium  # deferred: an optional extra, imported when a gym domain is built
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


#: The ids whose "out of date" note (Gymnasium's, on the v4 bodies) and MuJoCo's compiler
#: warnings this process has shown: a run makes many environments, and ``catch_warnings`` resets
#: the once-per-location registry, so without this each one would print the note again
_WARNED: set[str] = set()


@contextlib.contextmanager
def _mujoco_log(gymnasium: Any, env_id: str) -> Iterator[None]:
    """While a MuJoCo environment is made: MuJoCo's default log handler writes no
    ``MUJOCO_LOG.TXT`` into the working directory, and after the first construction of
    ``env_id`` in a process it prints nothing either; its configuration is restored after.

    MuJoCo ≥ 3.10 prints each warning of its compiler on stderr and appends it to that file, and
    the half-cheetah's model uses the deprecated ``settotalmass``: MuJoCo 4 warns on each of its
    constructions, about 60 a run. The log configuration (``mujoco.MjLogConfig``) is changed
    rather than a warning handler installed, so no Python code runs inside MuJoCo's C frames
    (an exception there, a Ctrl-C included, aborts the process); the simulation's own warnings
    are left to MuJoCo."""
    spec = (getattr(gymnasium, "registry", None) or {}).get(env_id)
    config = None
    if spec is not None and "mujoco" in str(getattr(spec, "entry_point", "")).lower():
        try:
            import mujoco  # deferred: an optional extra, imported by the environment anyway

            config = mujoco.MjLogConfig
        except (ImportError, AttributeError):  # not installed, or older than MuJoCo 3.10
            config = None
    if config is None:
        yield
        return
    before = config.get()
    quiet = config.get()
    quiet.logto_file = False
    if env_id in _WARNED:
        quiet.logto_console = False
    quiet.set()
    try:
        yield
    finally:
        before.set()


def _make_env(gymnasium: Any, mo_gymnasium: Any, env_id: str, env_kwargs: Mapping[str, Any]):
    """One environment, with construction errors turned into one-line ``ValueError`` s;
    Gymnasium's note that ``env_id`` is out of date is shown on its first construction in a
    process (any other warning as it comes), and so are MuJoCo's compiler warnings, never
    written to a file (:func:`_mujoco_log`)."""
    try:
        with warnings.catch_warnings(), _mujoco_log(gymnasium, env_id):
            warnings.filterwarnings("ignore", message=".*precision lowered by casting.*")
            if env_id in _WARNED:
                warnings.filterwarnings(
                    "ignore", message=".*is out of date", category=DeprecationWarning
                )
            env = mo_gymnasium.make(env_id, **dict(env_kwargs))
        _WARNED.add(env_id)
        return env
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


def _check_spaces(gymnasium: Any, env: Any, env_id: str) -> tuple[Any, Any, Any]:
    """``(reward_space, action_space, observation_space)`` of ``env``, or a one-line
    ``ValueError`` when it is not multi-objective, its action space is not a 1-D continuous
    ``Box`` or its observation space not a ``Box``."""
    Box = gymnasium.spaces.Box
    reward_space = getattr(env.unwrapped, "reward_space", None)
    if not isinstance(reward_space, Box) or len(reward_space.shape) != 1:
        raise ValueError(
            f"{env_id} is not a multi-objective environment (no 1-D Box reward_space); "
            "use an MO-Gymnasium environment"
        )
    act = env.action_space
    if not (isinstance(act, Box) and len(act.shape) == 1 and np.issubdtype(act.dtype, np.floating)):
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
    return reward_space, act, obs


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
