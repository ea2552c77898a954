"""Policy features of gym domains (:mod:`mopg.domains.gym`): the running observation
statistics, the check of the feature options, the observation normalisation and the feature
maps ``φ(s)``, and :class:`FrozenFeatures`, ``φ`` with the statistics of one moment."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Literal

import numpy as np

GymFeatures = Literal["identity", "affine", "rbf"]
FEATURES = ("identity", "affine", "rbf")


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

    def affine(self) -> tuple[np.ndarray, np.ndarray]:
        """``(shift, scale)`` of the standardisation ``(s − shift) / scale`` that :meth:`__call__`
        applies (then clipped to ±10): zero and one until there are statistics."""
        if self.count < 2:  # no statistics yet: the raw observation
            return np.zeros_like(self.mean), np.ones_like(self.mean)
        return self.mean, self.std

    def __call__(self, s: np.ndarray) -> np.ndarray:
        if self.count < 2:  # no statistics yet: the raw observation (not clipped)
            return s
        shift, scale = self.affine()
        return np.clip((s - shift) / scale, -10.0, 10.0)

    def state(self) -> dict[str, Any]:
        self.fold()
        return {"obs_count": self.count, "obs_mean": self.mean.tolist(),
                "obs_m2": self.m2.tolist()}  # fmt: skip

    def load(self, state: dict[str, Any]) -> None:
        self.count = int(state["obs_count"])
        self.mean = np.asarray(state["obs_mean"], dtype=float)
        self.m2 = np.asarray(state["obs_m2"], dtype=float)
        self._pending = []


def check_features(
    features: Any, centres: Any, widths: Any, state_dim: int, env_id: str
) -> tuple[np.ndarray, np.ndarray] | None:
    """Validate the feature options: ``(c[k, state_dim], w[k])`` of ``features='rbf'`` (one
    width is every centre's), ``None`` for the other features (which take no centres)."""
    if features not in FEATURES:
        raise ValueError(
            f"unknown gym features {features!r}; expected one of {', '.join(FEATURES)}"
        )
    if features != "rbf":
        if centres is not None or widths is not None:
            raise ValueError(f"centres and widths only apply to features='rbf', not {features!r}")
        return None
    if centres is None or widths is None:
        raise ValueError(
            "features='rbf' needs centres=[[...], ...] and widths=[...] (or one width)"
        )
    c = np.asarray(centres, dtype=float)
    if c.ndim == 1 and state_dim == 1:
        c = c[:, None]
    if c.ndim != 2 or c.shape[1] != state_dim or c.shape[0] < 1:
        raise ValueError(f"centres must have shape (k, {state_dim}) for {env_id}, got {c.shape}")
    w = np.asarray(widths, dtype=float).reshape(-1)
    if w.size == 1:
        w = np.full(c.shape[0], w[0])
    if w.shape != (c.shape[0],) or not np.all(np.isfinite(w)) or np.any(w <= 0):
        raise ValueError(
            f"widths must be one positive number or {c.shape[0]} of them, got {widths!r}"
        )
    return c, w


def n_features(features: str, state_dim: int, n_centres: int) -> int:
    """Length of ``φ(s)``: ``state_dim``, ``1 + state_dim`` or ``1 + k`` (``k`` centres)."""
    if features == "identity":
        return state_dim
    if features == "affine":
        return 1 + state_dim
    return 1 + n_centres


def feature_map(
    s: np.ndarray, features: str, c: np.ndarray | None, w: np.ndarray | None
) -> np.ndarray:
    """``φ(s)`` of the (normalised) observations ``s[..., state_dim]``: ``s``, ``[1, s]`` or
    ``[1, exp(−‖s − c_i‖/w_i)]``."""
    if features == "identity":
        return s
    ones = np.ones((*s.shape[:-1], 1))
    if features == "affine":
        return np.concatenate([ones, s], axis=-1)
    dist = np.sqrt(((s[..., None, :] - c) ** 2).sum(-1))
    return np.concatenate([ones, np.exp(-dist / w)], axis=-1)


def normalise(
    s: np.ndarray, obs_norm: str, low: np.ndarray, high: np.ndarray, norm: RunningNorm
) -> np.ndarray:
    """The observations ``s[..., state_dim]`` as the features see them: mapped from the bounds
    onto ``[−1, 1]`` (``"bounds"``), standardised by ``norm`` (``"running"``) or as they are."""
    if obs_norm == "bounds":
        return 2.0 * (s - low) / (high - low) - 1.0
    if obs_norm == "running":
        return norm(s)
    return s


@dataclass(frozen=True, eq=False)
class FrozenFeatures:
    """``φ(s)`` of a gym domain with its observation statistics as they were when it was made
    (:meth:`~mopg.domains.gym.GymDomain.frozen_features`): later learning does not move it."""

    obs_norm: str
    low: np.ndarray
    high: np.ndarray
    norm: RunningNorm  # a frozen copy of the domain's statistics
    features: str
    centres: np.ndarray | None
    widths: np.ndarray | None

    def __call__(self, s: np.ndarray) -> np.ndarray:
        """``φ[..., n_features]`` of the observations ``s[..., state_dim]``."""
        s = np.asarray(s, dtype=float)
        z = normalise(s, self.obs_norm, self.low, self.high, self.norm)
        return feature_map(z, self.features, self.centres, self.widths)
