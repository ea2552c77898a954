"""Water reservoir (docs/methods.md §2, paper VI-A-2; Castelletti, Pianosi & Restelli 2012).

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

from dataclasses import dataclass, field, fields, replace
from typing import Any, Literal

import numpy as np

from mopg.domains.base import DomainBase
from mopg.estimators import Batch, rollout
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

ProtocolName = Literal["learning", "evaluation"]
Penalty = Literal["none", "printed", "hinge"]
FeatureSet = Literal["paper", "alt"]


#: The release noise of a deterministic linear release (the policy-class limit, parameter-space
#: exploration): small enough that the policy is its mean release, docs/methods.md §10.
DETERMINISTIC_SIGMA = 1e-6

#: Reservoir policy start of the reference code: bias 50, radial weights (−50, 0, 0, 50), and the
#: logistic-variance parameter w = 1 with maximum variance τ = 50.
THETA0 = [50.0, -50.0, 0.0, 0.0, 50.0, 1.0]

#: Release policies that pin the PMGA manifolds near the single-objective extremes: 5 mean
#: weights on the paper's features ``[1, e^{−|s−c_i|/w_i}]`` (``c = (0, 50, 120, 160)``,
#: ``w = (50, 20, 40, 50)``), fixed ``σ = 0.1``. How they were chosen (evaluation protocol returns,
#: 4,000 episodes; the SDP extremes of the reference front beside them):
#:
#: * flooding (objective 1): release everything, i.e. any ``a ≥ s``; least-squares fit of
#:   ``a(s) = s + 20`` on ``s ∈ [0, 160]`` (321 nodes) → ``J ≈ (−0.832, −10.79, −0.62)``
#:   (SDP 2-obj extreme ``(−0.835, −10.79)``);
#: * irrigation (objective 2): release exactly the demand, ``a = 50`` (water kept is never lost
#:   below 100 and inflow 40 < demand 50, so releasing more only costs future supply)
#:   → ``J ≈ (−2.35, −9.65, −0.55)`` (SDP ``(−2.37, −9.63)``);
#: * hydropower (objective 3): keep the level near 70 so that head × release stays above the
#:   1,600 that ``P ≥ 4.36`` needs: fit of ``a(s) = max(s − 30, 0)``, then refined by 400 Adam
#:   steps (step 1) of G(PO)MDP ascent on ``J3/0.699 + 0.01 (J1/64.5 + J2/3)`` (200 episodes ×
#:   100 steps, learning protocol, seed 0), rounded → ``J ≈ (−30.0, −10.48, −0.018)``.
#:
#: Row ``i`` pins vertex ``v_i`` (``t = 0``, ``t = e_1``, ``t = e_2``) to objective ``i + 1``.
_FLOOD = [93.8, -83.8, -8.2, 18.2, 87.0]
_IRRIGATION = [50.0, 0.0, 0.0, 0.0, 0.0]
_HYDRO = [29.6, -53.3, -2.4, 13.5, 82.1]
VERTICES: dict[int, list[list[float]]] = {
    2: [_FLOOD, _IRRIGATION],
    3: [_FLOOD, _IRRIGATION, _HYDRO],
}


@dataclass(frozen=True)
class Reservoir(DomainBase):
    """The ``q``-objective reservoir (``q`` = 2, 3, 4) as a batched, stateless simulator."""

    q: int = 2
    protocol: ProtocolName = "evaluation"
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
                "the evaluation protocol has no penalty and no normalisation (docs/methods.md §2)"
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

    #: chosen per algorithm by its protocol (docs/methods.md §2), not run options
    hidden_options = ("q", "protocol", "penalty", "normalise")

    # ----------------------------------------------------------------------------- metadata
    def options(self) -> dict[str, Any]:
        """Physics and features; the protocol, penalty and scaling are chosen per algorithm."""
        hidden = ("name", *self.hidden_options)
        return {f.name: getattr(self, f.name) for f in fields(self) if f.name not in hidden}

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
        """Returns are per-step averages ``(1/H) Σ_t r_t`` (docs/methods.md §2)."""
        return True

    @property
    def utopia(self) -> np.ndarray:
        """Utopia point (raw units); docs/methods.md §2 (the 4th objective's value is mopg's choice)."""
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
        """Radial features ``[1, exp(−|s − c_i|/w_i)]`` of docs/methods.md §3, ``s[..., 1] -> φ[..., 5]``."""
        # feature-major buffer: every operation runs over the contiguous batch axis (a trailing
        # axis of length 4 makes numpy's inner loops short and slow); returned as a (..., 5) view
        x = np.asarray(s, dtype=float)[..., 0]
        out = np.empty((5, *x.shape))
        out[0] = 1.0
        c, neg_w = _RBF[self.features]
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
        crn: bool = False,
    ) -> np.ndarray:
        """Returns ``J[n, q]`` of the policies ``theta[n, d]`` under the evaluation protocol of
        docs/methods.md §2 (``episodes`` × 100 steps from the ten storages, raw per-step averages,
        no penalty), in batches of at most ``max_steps`` simulated steps.

        ``crn=False`` (default): every policy gets its own initial storages and inflows, the draws
        of :func:`mopg.estimators.rollout` (the numbers are those of ``rollout(..., scores=False)``
        on each batch, bit for bit). ``crn=True``: common random numbers, as the SDP and fitted-Q
        evaluations use (docs/fqi.md): one draw of the initial storages and of the inflow
        sequences, shared by every policy, and the policy noise of policy ``i`` from its own
        stream, so ``J[i]`` depends on ``theta[i]``, ``i`` and ``rng`` only, not on the other
        policies or the batching. The means are the same in expectation
        (``tests/test_reservoir_crn.py``); differences between policies have a smaller variance,
        and the inflows are drawn once per batch instead of once per policy.
        """
        ev = self.evaluation()
        theta = policy.check_theta(np.atleast_2d(theta))
        if episodes < 1:
            raise ValueError(f"episodes must be >= 1, got {episodes}")
        J = np.empty((len(theta), self.n_obj))
        chunk = max(1, max_steps // (episodes * ev.horizon))
        fused = type(ev) is Reservoir and type(policy) is LinearGaussianPolicy
        fused = fused and policy.n_actions == 1
        if crn:
            if not fused:
                raise ValueError("common random numbers need a one-action linear-Gaussian policy")
            shared_seed, noise_seed = (int(x) for x in rng.integers(2**63 - 1, size=2))
        for i in range(0, len(theta), chunk):
            th = theta[i : i + chunk]
            if crn:
                shared = np.random.default_rng(shared_seed)  # the same draws for every batch
                noise = [np.random.default_rng([noise_seed, i + p]) for p in range(len(th))]
                R = ev._simulate(policy, th, episodes, shared, noise)
            elif fused:
                R = ev._simulate(policy, th, episodes, rng, None)
            else:
                R = rollout(
                    ev, policy, th, episodes=episodes, horizon=ev.horizon, rng=rng, scores=False
                ).returns
            J[i : i + chunk] = R.mean(1)
        return J

    def simulate_returns(
        self, policy: Any, theta: np.ndarray, *, episodes: int, horizon: int,
        rng: np.random.Generator,
    ) -> np.ndarray | None:  # fmt: skip
        """The fast path of :func:`mopg.estimators.rollout` with ``scores=False``: the returns
        ``R[P, N, q]`` of ``rollout(self, policy, theta, ...)`` bit for bit (the same draws from
        ``rng``, :meth:`_simulate`), or ``None`` when ``policy`` is not a one-action
        :class:`LinearGaussianPolicy` (or the domain a subclass): then rollout steps itself."""
        return self._fast_path(policy, theta, int(episodes), int(horizon), rng, scores=False)

    def simulate_with_scores(
        self, policy: Any, theta: np.ndarray, *, episodes: int, horizon: int,
        rng: np.random.Generator, gpomdp: bool = False, contributions: bool = False,
    ) -> Any:  # fmt: skip
        """The fast path of :func:`mopg.estimators.rollout` with scores (no ``per_step`` or
        ``hessian``): the :class:`~mopg.estimators.Batch` of ``rollout(self, policy, theta,
        ...)`` bit for bit (returns, trajectory scores and, with ``gpomdp``, the online G(PO)MDP
        estimate and, with ``contributions``, its per-episode terms); or ``None`` unless
        ``policy`` is a one-action :class:`LinearGaussianPolicy` on this domain's own features
        (then rollout steps itself)."""
        return self._fast_path(
            policy, theta, int(episodes), int(horizon), rng, scores=True, gpomdp=gpomdp,
            contributions=contributions,
        )  # fmt: skip

    def _fast_path(
        self, policy: Any, theta: np.ndarray, episodes: int, horizon: int,
        rng: np.random.Generator, *, scores: bool, gpomdp: bool = False,
        contributions: bool = False,
    ) -> Any:  # fmt: skip
        """:meth:`_simulate` for rollout's fast paths, or ``None`` where they do not apply."""
        if type(self) is not Reservoir or type(policy) is not LinearGaussianPolicy:
            return None
        if policy.n_actions != 1 or (scores and not self._own_features(policy)):
            return None
        dom = self if horizon == self.horizon else replace(self, horizon=horizon)
        return dom._simulate(policy, theta, episodes, rng, None, scores=scores, gpomdp=gpomdp,
                             contributions=contributions)  # fmt: skip

    def _own_features(self, policy: LinearGaussianPolicy) -> bool:
        """Whether ``policy`` acts on this domain's radial features (:meth:`phi`)."""
        return (
            getattr(policy.features, "__func__", None) is Reservoir.phi
            and getattr(policy.features.__self__, "features", None) == self.features
        )

    def _simulate(
        self,
        policy: LinearGaussianPolicy,
        theta: np.ndarray,
        episodes: int,
        rng: np.random.Generator,
        noise: list[np.random.Generator] | None,
        scores: bool = False,
        gpomdp: bool = False,
        contributions: bool = False,
    ) -> Any:
        """Returns ``R[P, N, q]`` (``Σ_t r_t / H``) of ``N = episodes`` episodes per policy, or
        with ``scores`` (the policy on this domain's features, ``noise=None``) the
        :class:`~mopg.estimators.Batch` of :func:`mopg.estimators.rollout`: the returns, the
        trajectory scores and, with ``gpomdp``, the online G(PO)MDP estimate (with
        ``contributions`` also its per-episode terms).

        ``noise=None``: the draws of :func:`mopg.estimators.rollout` from ``rng`` (``s0[P·N]``,
        then per step the policy noise ``[P, N]`` and the inflows ``[P·N]``), and the same
        arithmetic, so the same returns bit for bit. Otherwise common random numbers: ``s0[N]``
        and per step the inflows ``[N]`` from ``rng``, shared by all policies, and the policy
        noise of policy ``p`` from ``noise[p]``.

        One Python loop over the steps. The normal draws of :data:`DRAW_BLOCK` steps come from
        one call per generator (a generator's stream does not depend on how its draws are split
        into calls, so the numbers are those of one call per step). Per step numpy computes the
        radial features' exponential and the release mean (``matmul``, or the policy's own
        features and mean), and one call of the compiled kernel
        (:func:`mopg.domains._reservoir_kernel.step_kernel`) does the rest element by element
        (the noise and inflow scaling, the physics, the rewards, their sums, the next features'
        exponents) with the same operations in the same order.
        """
        from mopg._gpomdp_kernel import gpomdp_step  # deferred: numba, compiled on first use
        from mopg.domains import _reservoir_kernel as kernel  # deferred: numba, likewise

        P, N, H, q = theta.shape[0], int(episodes), self.horizon, self.q
        shared = noise is not None
        s0 = self.reset(N if shared else P * N, rng)[:, 0]
        own_phi = self._own_features(policy)
        if scores and (shared or not own_phi):
            raise ValueError("scores need the policy on the domain's features and no CRN")
        c, neg_w = _RBF[self.features]
        x = np.empty((P, N))
        x[...] = s0.reshape(1 if shared else P, N)
        if own_phi:
            feat = np.empty((policy.n_features, P, N))
            feat[0] = 1.0
            phi = feat.transpose(1, 2, 0)  # (P, N, 5) view of the feature-major buffer
            D = np.empty((len(c), P, N))  # the radial features' exponents
            kernel.exponents(x, c, neg_w, D)
        else:
            D = np.empty((0, 1, 1))
        Mm = theta[:, : policy.d_mean].reshape(P, -1, 1)
        sd = np.sqrt(policy.variance_terms(theta)[0][:, 0])  # e = sqrt(v) z, as policy.sample
        mu3 = np.empty((P, N, 1))
        mu = mu3[..., 0]
        K = max(1, min(DRAW_BLOCK, H, DRAW_VALUES // (2 * P * N)))
        if shared:
            Z = np.empty((P, K, N))  # policy p's noise, K steps
            ZT = np.empty((K, P, N))  # the same, step-major: each step's noise is contiguous
            E = np.empty((K, 1, N))  # the shared inflows
        else:
            ZE = np.empty((K, 2, P, N))  # per step: the noise [P, N], then the inflows [P·N]
        R = np.zeros((q, P, N))
        consts = np.array(
            [self.s_min_rel, self.S, self.h_flo, self.w_irr, self.eta * self.g * self.gamma_h2o,
             self.q_mef, self.w_hyd, self.q_flo_d, 1.0 / H,  # ω: estimators.step_weights
             self.inflow_std, self.inflow_mean]
        )  # fmt: skip
        scale = np.ascontiguousarray(self.scale, dtype=float)
        penalty = {"none": kernel.NONE, "printed": kernel.PRINTED, "hinge": kernel.HINGE}
        code = kernel.NO_SCORES
        if scores:
            code = kernel.ALL_SCORES if policy.d_var else kernel.MEAN_SCORES
        gpomdp = gpomdp and scores
        flags = (penalty[self.penalty], bool(self.normalise), self.S != 1.0, bool(self.q_mef))
        step = kernel.step_kernel(q, *flags, code, gpomdp)
        vt = policy.variance_terms(theta)
        v = np.ascontiguousarray(vt[0][:, 0], dtype=float)
        dv = np.ascontiguousarray(vt[1][:, 0], dtype=float)
        G = np.zeros((P, policy.d, N)) if scores else np.empty((0, 1, 1))
        rt = np.empty((P, q, N) if gpomdp else (P, q, 1))  # the step's weighted rewards
        g_online = np.zeros((P, q, policy.d)) if gpomdp else None
        g_episodes = np.zeros((P, N, q, policy.d) if gpomdp and contributions else (0, 0, 0, 0))
        if not own_phi:
            feat = np.empty((0, 1, 1))
        for t in range(H):
            j = t % K
            if j == 0:  # draw the normals of the next n steps
                n = min(K, H - t)
                if shared:
                    for p, g in enumerate(noise):
                        g.standard_normal(out=Z[p, :n])
                    ZT[:n] = Z[:, :n].transpose(1, 0, 2)
                    rng.standard_normal(out=E[:n, 0])
                else:
                    rng.standard_normal(out=ZE[:n])
            z, eps = (ZT[j], E[j]) if shared else (ZE[j, 0], ZE[j, 1])
            if own_phi:
                np.exp(D, out=feat[1:])
                np.matmul(phi, Mm, out=mu3)
            else:
                mu3[...] = policy.action_mean(theta, policy.phi(x[..., None]))
            step(mu, own_phi, x, z, sd, eps, R, D, c, neg_w, consts, scale, feat, G, v, dv, rt)
            if gpomdp:  # the loop's G(PO)MDP sums, the same numbers (mopg._gpomdp_kernel)
                gpomdp_step(G, rt, g_online, g_episodes, contributions)
        R = np.ascontiguousarray(R.transpose(1, 2, 0))
        if not scores:
            return R
        if g_online is not None:
            g_online /= N  # as rollout divides its online sum
        return Batch(
            returns=R, score_sum=np.ascontiguousarray(G.transpose(0, 2, 1)),
            gpomdp_grad=g_online, gpomdp_episodes=g_episodes if gpomdp and contributions else None,
        )  # fmt: skip

    def _rewards_into(
        self, h: np.ndarray, rel: np.ndarray, r: list[np.ndarray], tmp: np.ndarray
    ) -> None:
        """Raw rewards of docs/methods.md §2 into the arrays ``r[0..q−1]`` (shaped like ``h``).

        Each reward ``−max(y, 0)`` is computed as ``min(−y, 0)``, with ``−y`` the reversed
        (exactly negated) subtraction (0 may come out as +0.0).
        """
        np.subtract(self.h_flo, h, out=r[0])
        np.subtract(rel, self.w_irr, out=r[1])
        if self.q >= 3:
            # P = η g γ h max(ã − Q_MEF, 0) / 3.6e6, evaluated left to right
            power = r[2]
            np.multiply(self.eta * self.g * self.gamma_h2o, h, out=power)
            m = np.subtract(rel, self.q_mef, out=tmp) if self.q_mef else rel
            power *= np.maximum(m, 0.0, out=tmp)
            power /= 3.6e6
            np.subtract(power, self.w_hyd, out=power)
        if self.q >= 4:
            np.subtract(self.q_flo_d, rel, out=r[3])
        for k in range(self.q):
            np.minimum(r[k], 0.0, out=r[k])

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
        # mean + std · z is what rng.normal(mean, std) computes, bit for bit, without its
        # per-element overhead
        eps = rng.standard_normal(s.shape)
        eps *= self.inflow_std
        eps += self.inflow_mean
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
        r = np.empty((*s.shape[:-1], self.q))
        h0, rel0 = h[..., 0], rel[..., 0]
        self._rewards_into(h0, rel0, [r[..., k] for k in range(self.q)], np.empty(h0.shape))
        if self.penalty == "printed":
            r += -np.maximum(a - a_hi, a_lo - a)
        elif self.penalty == "hinge":
            r += -np.abs(rel - a)
        if self.normalise:
            r /= self.scale
        return s_next, r


#: steps whose normal draws :meth:`Reservoir._simulate` makes in one call per generator (4 was
#: the fastest of 1–25 for 10⁴ episodes: fewer calls, the draws still near the cache), fewer when
#: a block would hold more than ``DRAW_VALUES`` numbers (8 MB)
DRAW_BLOCK = 4
DRAW_VALUES = 2**20
