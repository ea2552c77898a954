"""Water reservoir (SPEC §2, paper VI-A-2; Castelletti, Pianosi & Restelli 2012).

State ``s`` = storage, action ``a`` = release. Each step: ``a_lo = max(s − 100, 0)``, ``a_hi = s``,
``ã = clip(a, a_lo, a_hi)``, ``s' = max(s + ε − ã, 0)`` with inflow ``ε ~ N(40, 10²)`` and
``h' = s'/S``; rewards (the first ``q`` of)

    ``r1 = −max(h' − 50, 0)``          upstream flooding
    ``r2 = −max(50 − ã, 0)``           irrigation deficit
    ``r3 = −max(4.36 − P, 0)``         hydropower deficit, ``P = η g γ_H2O h' max(ã − Q_MEF, 0)/3.6e6``
    ``r4 = −max(ã − 30, 0)``           downstream flooding

Returns are per-step averages (``γ = 1``). Two protocols are kept apart:

* **learning** (``protocol="learning"``): ``s0 ~ U(0, 160)``; optionally a penalty on the raw
  release (``penalty="printed"``: ``p = −max(a − a_hi, a_lo − a)`` added to every reward, as the
  paper prints it, which is a *bonus* strictly inside the bounds; ``penalty="hinge"``:
  ``p = −|ã − a|``, zero inside the bounds, which is what the reference code's ``if`` amounts to)
  and optionally the objective normalisation of the reference code (rewards, penalty included,
  divided by ``(20, 20, 2, 1)``);
* **evaluation** (``protocol="evaluation"``): ``s0`` uniform over the ten storages of
  Castelletti et al., raw units, no penalty, 100 steps.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Literal

import numpy as np

from mopg.policies import LinearGaussianPolicy

EVALUATION_S0 = np.array(
    [96.855361, 58.046026, 116.15767, 20.164311, 79.191, 140.13098, 131.01816, 44.351321,
     13.185943, 73.508622]
)  # fmt: skip
NORMALISATION = np.array([20.0, 20.0, 2.0, 1.0])
PAPER_CENTRES = (0.0, 50.0, 120.0, 160.0)
PAPER_WIDTHS = (50.0, 20.0, 40.0, 50.0)
ALT_CENTRES = tuple(np.linspace(-20.0, 190.0, 4).tolist())
ALT_WIDTHS = (60.0, 60.0, 60.0, 60.0)
#: (centres, −widths) as arrays, built once: :meth:`Reservoir.phi` runs every simulated step
_RBF = {
    "paper": (np.array(PAPER_CENTRES), -np.array(PAPER_WIDTHS)),
    "alt": (np.array(ALT_CENTRES), -np.array(ALT_WIDTHS)),
}

_POINTS = {
    2: ((-0.5, -9.0), (-2.5, -11.0)),
    3: ((-0.5, -9.0, -0.001), (-65.0, -12.0, -0.7)),
    4: ((-0.5, -9.0, -0.001, -0.5), (-65.0, -12.0, -0.7, -40.0)),
}

Protocol = Literal["learning", "evaluation"]
Penalty = Literal["none", "printed", "hinge"]
FeatureSet = Literal["paper", "alt"]


@dataclass(frozen=True)
class Reservoir:
    """The ``q``-objective reservoir (``q`` = 2, 3, 4) as a batched, stateless simulator."""

    q: int = 2
    protocol: Protocol = "evaluation"
    penalty: Penalty = "none"
    normalise: bool = False
    horizon: int = 100
    features: FeatureSet = "paper"
    S: float = 1.0
    h_flo: float = 50.0
    w_irr: float = 50.0
    s_min_rel: float = 100.0
    inflow_mean: float = 40.0
    inflow_std: float = 10.0
    q_mef: float = 0.0
    gamma_h2o: float = 1000.0
    w_hyd: float = 4.36
    q_flo_d: float = 30.0
    eta: float = 1.0
    g: float = 9.81
    s0_low: float = 0.0
    s0_high: float = 160.0
    name: str = field(default="", compare=False)

    def __post_init__(self) -> None:
        if self.q not in (2, 3, 4):
            raise ValueError(f"the reservoir has 2, 3 or 4 objectives, got q = {self.q}")
        if self.protocol not in ("learning", "evaluation"):
            raise ValueError(
                f"unknown reservoir protocol {self.protocol!r}; expected 'learning' or 'evaluation'"
            )
        if self.penalty not in ("none", "printed", "hinge"):
            raise ValueError(
                f"unknown reservoir penalty {self.penalty!r}; expected 'none', 'printed' or 'hinge'"
            )
        if self.features not in ("paper", "alt"):
            raise ValueError(
                f"unknown reservoir features {self.features!r}; expected 'paper' or 'alt'"
            )
        if self.protocol == "evaluation" and (self.penalty != "none" or self.normalise):
            raise ValueError(
                "the evaluation protocol has no penalty and no normalisation (SPEC §2)"
            )
        if self.horizon < 1:
            raise ValueError(f"reservoir horizon must be >= 1, got {self.horizon}")
        if not 0.0 <= self.s0_low <= self.s0_high:
            raise ValueError(
                f"reservoir initial storages need 0 <= s0_low <= s0_high, got s0_low = "
                f"{self.s0_low} and s0_high = {self.s0_high}"
            )
        if not self.name:
            object.__setattr__(self, "name", f"dam{self.q}")

    #: Fields that are not user settings of a run's domain: the run's domain is the evaluation
    #: twin; learning protocols are chosen by each algorithm's own config (penalty, normalise).
    config_hidden = ("protocol", "penalty", "normalise")

    # ----------------------------------------------------------------------------- metadata
    @property
    def n_obj(self) -> int:
        return self.q

    @property
    def state_dim(self) -> int:
        return 1

    @property
    def action_dim(self) -> int:
        return 1

    @property
    def discount(self) -> float:
        return 1.0

    @property
    def averaged(self) -> bool:
        """Returns are per-step averages ``(1/H) Σ_t r_t`` (SPEC §2)."""
        return True

    @property
    def utopia(self) -> np.ndarray:
        """Utopia point (raw units); SPEC §2 (the 4th objective's value is mopg's choice)."""
        return np.array(_POINTS[self.q][0])

    @property
    def antiutopia(self) -> np.ndarray:
        """Antiutopia point (raw units); the 3-objective flooding entry is the author's code's −65."""
        return np.array(_POINTS[self.q][1])

    @property
    def scale(self) -> np.ndarray:
        """Divisor of the rewards during learning (ones when ``normalise`` is off)."""
        return NORMALISATION[: self.q] if self.normalise else np.ones(self.q)

    def evaluation(self) -> Reservoir:
        """The evaluation twin of this domain: same physics, evaluation protocol, 100 steps."""
        return replace(self, protocol="evaluation", penalty="none", normalise=False, horizon=100)

    def learning(
        self, *, penalty: Penalty = "none", normalise: bool = False, horizon: int = 10
    ) -> Reservoir:
        """A learning twin of this domain (``s0 ~ U(0, 160)``)."""
        return replace(
            self, protocol="learning", penalty=penalty, normalise=normalise, horizon=horizon
        )

    # ----------------------------------------------------------------------------- features
    def phi(self, s: np.ndarray) -> np.ndarray:
        """Radial features ``[1, exp(−|s − c_i|/w_i)]`` of SPEC §3, ``s[..., 1] -> φ[..., 5]``."""
        c, neg_w = _RBF[self.features]
        # feature-major buffer: every operation runs over the contiguous batch axis (a trailing
        # axis of length 4 makes numpy's inner loops short and slow); returned as a (..., 5) view
        x = np.asarray(s, dtype=float)[..., 0]
        out = np.empty((5, *x.shape))
        out[0] = 1.0
        rbf = out[1:]
        shape = (4,) + (1,) * x.ndim
        np.subtract(x, c.reshape(shape), out=rbf)
        np.abs(rbf, out=rbf)
        # |s − c|/(−w) is exactly −(|s − c|/w): IEEE division is sign-symmetric
        np.divide(rbf, neg_w.reshape(shape), out=rbf)
        np.exp(rbf, out=rbf)
        return out.transpose(*range(1, out.ndim), 0)

    def policy(
        self,
        *,
        variance: Literal["fixed", "logistic"] = "fixed",
        sigma: float = 0.1,
        tau: float = 1.0,
    ) -> LinearGaussianPolicy:
        """The linear-Gaussian release policy on :meth:`phi` (5 mean weights, then the variance)."""
        return LinearGaussianPolicy(
            n_features=5, n_actions=1, mean="full", variance=variance, sigma=sigma, tau=tau,
            features=self.phi,
        )  # fmt: skip

    def evaluate_policies(
        self,
        policy: LinearGaussianPolicy,
        theta: np.ndarray,
        *,
        episodes: int = 10_000,
        rng: np.random.Generator,
        max_steps: int = 2_000_000,
    ) -> np.ndarray:
        """Returns ``J[n, q]`` of the policies ``theta[n, d]`` under the evaluation protocol of
        SPEC §2 (``episodes`` × 100 steps from the ten storages, raw per-step averages, no penalty),
        in chunks of at most ``max_steps`` simulated steps per batch."""
        from mopg.estimators import rollout

        ev = self.evaluation()
        theta = np.atleast_2d(theta)
        J = np.empty((len(theta), self.n_obj))
        chunk = max(1, max_steps // (episodes * ev.horizon))
        for i in range(0, len(theta), chunk):
            batch = rollout(
                ev, policy, theta[i : i + chunk], episodes=episodes, horizon=ev.horizon, rng=rng,
                scores=False,
            )  # fmt: skip
            J[i : i + chunk] = batch.returns.mean(1)
        return J

    # ----------------------------------------------------------------------------- simulator
    def reset(self, n: int, rng: np.random.Generator) -> np.ndarray:
        """Initial storages ``(n, 1)`` under this domain's protocol."""
        if self.protocol == "evaluation":
            return rng.choice(EVALUATION_S0, size=(n, 1))
        return rng.uniform(self.s0_low, self.s0_high, size=(n, 1))

    def step(
        self, s: np.ndarray, a: np.ndarray, rng: np.random.Generator
    ) -> tuple[np.ndarray, np.ndarray]:
        """Draw the inflows and advance: ``s[n, 1], a[n, 1] -> (s'[n, 1], r[n, q])``."""
        eps = rng.normal(self.inflow_mean, self.inflow_std, size=s.shape)
        return self.transition(s, a, eps)

    def transition(
        self, s: np.ndarray, a: np.ndarray, eps: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """The deterministic part of a step for given inflows ``eps`` (same shape as ``s``)."""
        a_lo = np.maximum(s - self.s_min_rel, 0.0)
        a_hi = s
        rel = np.minimum(np.maximum(a, a_lo), a_hi)  # = clip(a, a_lo, a_hi), a_lo <= a_hi
        s_next = s + eps
        s_next -= rel
        np.maximum(s_next, 0.0, out=s_next)
        h = s_next / self.S if self.S != 1.0 else s_next  # x / 1 == x exactly
        # each reward −max(y, 0) is computed as min(−y, 0), with −y the reversed (exactly negated)
        # subtraction: the same values in two passes instead of three (0 may come out as +0.0)
        r = np.empty((*s.shape[:-1], self.q))
        h0, rel0 = h[..., 0], rel[..., 0]
        np.minimum(self.h_flo - h0, 0.0, out=r[..., 0])
        np.minimum(rel0 - self.w_irr, 0.0, out=r[..., 1])
        if self.q >= 3:
            # P = η g γ h max(ã − Q_MEF, 0) / 3.6e6, evaluated left to right (ã − 0 is ã)
            power = (self.eta * self.g * self.gamma_h2o) * h0
            power *= np.maximum(rel0 - self.q_mef if self.q_mef else rel0, 0.0)
            power /= 3.6e6
            np.minimum(np.subtract(power, self.w_hyd, out=power), 0.0, out=r[..., 2])
        if self.q >= 4:
            np.minimum(self.q_flo_d - rel0, 0.0, out=r[..., 3])
        if self.penalty == "printed":
            r += -np.maximum(a - a_hi, a_lo - a)
        elif self.penalty == "hinge":
            r += -np.abs(rel - a)
        if self.normalise:
            r /= self.scale
        return s_next, r
