"""Where each algorithm runs and with which values: the one table of defaults per (domain
family, algorithm, setting).

Three questions, each answered per domain class (:func:`functools.singledispatch`; a new family
answers them with :func:`register_family`; the generic answers serve any simulator with a
fixed-σ policy, such as a :class:`~mopg.domains.base.DomainBase`):

* :func:`settings` — the settings (``exact``, ``sampled``) an algorithm runs in, first the default;
* :func:`protocol_config` — the typed sampling protocol (:mod:`mopg.experiments.protocols`);
* :func:`algorithm_defaults` — the values that differ from the config classes' own defaults
  (which are those of a generic domain).

What ``mopg run ... --show-config`` prints is the config class's defaults overridden by these,
and that is exactly what the algorithm receives (tests/test_defaults.py). The presets were tuned
on seeds 100 and above; docs/results.md reports seeds 0-9.
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from typing import Any

import numpy as np

from mopg.domains.gym import GymDomain, default_budget
from mopg.domains.lqg import LQG
from mopg.domains.reservoir import THETA0, VERTICES, Reservoir
from mopg.experiments import protocols as P
from mopg.metrics import check_weights
from mopg.params import Config
from mopg.simulator import ExactOracle

GRADIENT_ALGORITHMS = ("ra", "pfa", "pmga")


def settings(domain_cls: type, algorithm: str) -> tuple[str, ...]:
    """Settings ``algorithm`` runs in on domains of class ``domain_cls``, first the default;
    ``()`` when it does not run there."""
    return _settings.dispatch(domain_cls)(domain_cls, algorithm)


def protocol_config(domain_cls: type, algorithm: str, setting: str) -> type[Config] | None:
    """The config class of the domain-specific part of a run (sampling, policy, evaluation), or
    ``None`` when the algorithm's own config is complete."""
    return _protocol.dispatch(domain_cls)(domain_cls, algorithm, setting)


def algorithm_defaults(domain: Any, algorithm: str, setting: str) -> dict[str, Any]:
    """Defaults on the built ``domain`` for fields of the algorithm's and the protocol's configs."""
    return _defaults(domain, algorithm, setting)


def parameter_defaults(domain: Any, algorithm: str, setting: str) -> dict[str, Any]:
    """The presets of parameter-space exploration (``exploration = parameter``), over
    :func:`algorithm_defaults`: ``mopg run D A --set exploration=parameter`` runs them."""
    return _parameter(domain, algorithm, setting)


def register_family(
    domain_cls: type,
    *,
    settings: Callable[[type, str], tuple[str, ...]] | None = None,
    protocol: Callable[[type, str, str], type[Config] | None] | None = None,
    defaults: Callable[[Any, str, str], dict[str, Any]] | None = None,
    parameter: Callable[[Any, str, str], dict[str, Any]] | None = None,
) -> None:
    """Answer the three questions for ``domain_cls`` (and its subclasses); ``None`` keeps the
    generic answer. ``defaults(domain, algorithm, setting)`` may start from
    :func:`generic_defaults`."""
    for table, fn in ((_settings, settings), (_protocol, protocol), (_defaults, defaults),
                      (_parameter, parameter)):  # fmt: skip
        if fn is not None:
            table.register(domain_cls, fn)


# ------------------------------------------------------------------------------ settings
@functools.singledispatch
def _settings(domain_cls: Any, algorithm: str) -> tuple[str, ...]:
    """Generic domains: the gradient algorithms, exact too when the class has closed forms."""
    if algorithm not in GRADIENT_ALGORITHMS:
        return ()
    # the class object itself carries the capability's members
    return ("exact", "sampled") if isinstance(domain_cls, ExactOracle) else ("sampled",)


@_settings.register
def _(domain_cls: LQG, algorithm: str) -> tuple[str, ...]:
    if algorithm == "ws":
        return ("exact",)
    return ("exact", "sampled") if algorithm in GRADIENT_ALGORITHMS else ()


@_settings.register
def _(domain_cls: Reservoir, algorithm: str) -> tuple[str, ...]:
    if algorithm == "sdp":
        return ("exact",)
    if algorithm in ("ra", "pfa", "pmga", "fqi", "mofqi", "limit"):
        return ("sampled",)
    return ()


@_settings.register
def _(domain_cls: GymDomain, algorithm: str) -> tuple[str, ...]:
    """RA, PFA and PMGA, sampled (PMGA pinned at single-objective optima found first)."""
    return ("sampled",) if algorithm in GRADIENT_ALGORITHMS else ()


# ------------------------------------------------------------------------------ protocols
@functools.singledispatch
def _protocol(domain_cls: Any, algorithm: str, setting: str) -> type[Config] | None:
    return P.SampledProtocol if setting == "sampled" else None


@_protocol.register
def _(domain_cls: LQG, algorithm: str, setting: str) -> type[Config] | None:
    return P.LQGSampling if setting == "sampled" and algorithm != "ws" else None


@_protocol.register
def _(domain_cls: Reservoir, algorithm: str, setting: str) -> type[Config] | None:
    return {"ra": P.ReservoirLearning, "pfa": P.ReservoirLearning,
            "pmga": P.ReservoirPMGALearning}.get(algorithm)  # fmt: skip


@_protocol.register
def _(domain_cls: GymDomain, algorithm: str, setting: str) -> type[Config] | None:
    return P.GymPMGAProtocol if algorithm == "pmga" else P.GymProtocol


# ------------------------------------------------------------------------------ defaults
def _points(domain: Any, algorithm: str) -> dict[str, Any]:
    """PMGA's indicator points default to the domain's utopia and antiutopia."""
    if algorithm == "pmga" and domain.utopia is not None and domain.antiutopia is not None:
        return {"p_U": np.asarray(domain.utopia, float).tolist(),
                "p_AU": np.asarray(domain.antiutopia, float).tolist()}  # fmt: skip
    return {}


def generic_defaults(domain: Any, algorithm: str, setting: str) -> dict[str, Any]:
    """Generic domains: PMGA's indicator points from the domain's utopia and antiutopia."""
    return _points(domain, algorithm)


_defaults = functools.singledispatch(generic_defaults)


@_defaults.register
def _(domain: LQG, algorithm: str, setting: str) -> dict[str, Any]:
    if algorithm == "ws":
        return {"divisions": domain.default_ws_divisions()}
    return {**_points(domain, algorithm),
            **_lqg_presets(domain.q, algorithm, setting, domain.horizon)}  # fmt: skip


@_defaults.register
def _(domain: Reservoir, algorithm: str, setting: str) -> dict[str, Any]:
    return {**_points(domain, algorithm), **_reservoir_presets(domain.q, algorithm)}


@_defaults.register
def _(domain: GymDomain, algorithm: str, setting: str) -> dict[str, Any]:
    out = {**_points(domain, algorithm), **_gym_presets(domain.n_obj, algorithm)}
    if algorithm == "pmga" and 0.0 in (domain.utopia or ()):
        out.pop("p_U", None)  # the indicators divide by p_U: a zero entry is no default
    out["max_steps"] = default_budget(domain.horizon)
    return out


# ------------------------------------------------------------------------------ parameter space
@functools.singledispatch
def _parameter(domain: Any, algorithm: str, setting: str) -> dict[str, Any]:
    """Generic domains: the action-space values stand (no preset tuned)."""
    return {"exploration": "parameter"}


@_parameter.register
def _(domain: LQG, algorithm: str, setting: str) -> dict[str, Any]:
    out: dict[str, Any] = {"exploration": "parameter"}
    if algorithm == "pmga" and setting == "sampled" and domain.q == 2:
        # the hyper-policy's mean on the manifold, σ = 0.1 fixed, the nodes' hypervolume (an
        # indicator of J and DJ alone: PGPE gives no Hessian) and its reuse over the last 6
        # iterations' hyper-policies; the action preset's 10 trapezoid nodes, 5 episodes (2
        # antithetic pairs) of 50 steps and decaying unit steps otherwise. Tuned on seeds
        # 100-109 (Table III protocol, target loss 5e-4): 10/10 runs, 8,000 samples each
        # (σ = 0.05: 8,400); docs/results.md reports seeds 0-9
        out.update(param_sigma=0.1, learn_param_sigma=False, indicator="hypervolume",
                   reuse="importance", reuse_iterations=6)  # fmt: skip
    if algorithm in ("ra", "pfa") and setting == "sampled" and domain.q == 2:
        # deterministic 50-step episodes from s0 + N(0, γΣ/(1−γ)): their returns are the scored
        # Gaussian policy's up to a constant (from the fixed s0 the symmetric trajectories leave
        # the gain unidentified: RA plateaued at 2.4e-4 whatever the pairs), 10 antithetic pairs
        # at σ = 0.03 fixed (0.02: 1.2e-4, slower), KL-bounded natural steps σ·√(2α) long, the
        # statistical stopping off (the estimates' spread grows as 1/σ). Tuned on seeds 100-109;
        # docs/results.md reports seeds 0-9
        out.update(param_starts="noise_equivalent", param_sigma=0.03, learn_param_sigma=False,
                   step="kl", episodes=20, stop_z=0.0)  # fmt: skip
        if algorithm == "ra":
            # 101 chains of at most 100 steps, each the average of its iterates (β = 0.9): 5.3e-5
            # ± 3e-6 with 7.3e6 samples (learned σ from 0.1 diverged: 2.5e-3)
            out.update(alpha=0.2, max_iter=100, average=0.9)
        else:
            # the weighted correction over 101 weights, each a warm-started chain of 100 KL steps
            # of 0.05 (0.1: 5.8e-5), after 100 steps on objective 1: 4.2e-5 ± 1e-6 with 1.03e7
            # samples (with the min-norm correction the stopping tests ended the walk at a tenth
            # of the front)
            out.update(correction="weighted", divisions=100, alpha_opt=0.2, max_opt_iter=100,
                       tol_opt=0.0, alpha_corr=0.05, max_corr_iter=100, tol_corr=0.0,
                       require_improvement=False)  # fmt: skip
    return out


@_parameter.register
def _(domain: Reservoir, algorithm: str, setting: str) -> dict[str, Any]:
    out: dict[str, Any] = {"exploration": "parameter"}
    if algorithm == "ra":
        # deterministic linear releases from a hyper-policy in whitened coordinates (one σ in
        # release units for every direction: the radial features are nearly collinear and the
        # best weights are in the hundreds with opposite signs), σ = 0.1 fixed (a larger σ
        # smooths the kinked irrigation deficit: σ = 3 gives 0.13-0.28), fixed natural steps
        # σ²·α·∇J from a flat release θ0 = (50, 0, 0, 0, 0), 50 antithetic pairs of 10-step
        # episodes and each chain's exponential average of its iterates (β = 0.95). The action
        # preset's box preferences and direction-stopping test stand. Tuned on seeds 100-109:
        # dam2 0.0071 ± 0.0011 at 1.76e7 samples (no averaging 0.0097; one noise stream for
        # every estimate, param_fixed_noise, 0.0097); docs/results.md reports seeds 0-9
        out.update(param_basis="whitened", param_sigma=0.1, learn_param_sigma=False,
                   step="fixed", theta0=[50.0, 0.0, 0.0, 0.0, 0.0], alpha=2700.0,
                   episodes=100, average=0.95)  # fmt: skip
        if domain.q == 2:
            out.update(horizon=10, max_iter=1600)
        elif domain.q == 3:
            # the chains warm-started from their neighbours (warm_start=neighbour): the
            # hydropower vertex's chain from θ0 (1,500 steps), every other one from the end of
            # its neighbour one grid step nearer that vertex (766 steps), 8 pairs of whole
            # 100-step episodes, α 8000 (σ²α = 80), 3.55e7 samples. Independent chains from θ0
            # never reached the irrigation/hydropower edge (0.0093-0.0105 with 10-step
            # episodes, 0.0080 with 50 on seeds 100-101), and 10- or 20-step episodes are
            # biased there (the policy-class limit itself, learned on them, is 0.0088 / 0.0060
            # on seed 100 against 0.0043 on 50 steps and 0.0035 on 100). Seeds 100-109: 0.0044;
            # 25 pairs of 50-step episodes and 470 steps a chain (the earlier preset) 0.0050,
            # with 20 pairs 0.0049, 21 or 36 chains 0.0053 / 0.0054, α 10000 or β 0.9 / 0.97
            # 0.0050; on 100 steps 15 / 10 / 5 pairs 0.0049 / 0.0044 / 0.0046, 10 pairs at
            # α 5000 0.0048
            out.update(warm_start="neighbour", root=3, horizon=100, episodes=16, alpha=8000.0,
                       max_iter=1500, warm_iter=766, stop_z=0.0)  # fmt: skip
    if algorithm == "pfa":
        # the action preset's weighted walk from the irrigation optimum over the 11 grid weights,
        # with RA's hyper-policy and steps: 700 steps of phase 1, then corrections of 800 steps,
        # each the average of its iterates (β = 0.95; the last iterate: 0.0093 on seeds
        # 100-103, 200 episodes and half the steps 0.0092), no variance to widen or floor, the
        # statistical stopping off. Tuned on seeds 100-109: dam2 0.0075 ± 0.0013 at 9.5e6
        # samples; docs/results.md reports seeds 0-9
        out.update(param_basis="whitened", param_sigma=0.1, learn_param_sigma=False,
                   step="fixed", theta0=[50.0, 0.0, 0.0, 0.0, 0.0], episodes=100,
                   alpha_opt=2700.0, alpha_corr=2700.0, average=0.95, stop_z=0.0,
                   widen_variance=False, widen_every=False, sigma_min=0.0)  # fmt: skip
        if domain.q == 2:
            out.update(horizon=10, max_opt_iter=700, max_corr_iter=800)
        elif domain.q == 3:
            # 50-step episodes (25 pairs) and steps of α 8000, as dam3's RA preset: the short
            # objectives are biased (the policy-class limit learned on 20-step episodes is
            # 0.0060 on seed 100, on 50 steps 0.0043), and the longer episodes' returns are
            # less noisy, which the larger step needs. 1,500 steps from θ0 to the hydropower
            # optimum, then 65 corrections of 370 steps over the weight grid of step 1/10
            # (6.5e7 samples). Seeds 100-109: 0.0046 (100-103 0.0056, 104-109 0.0039), against
            # 0.0053 for the 20-step walk of α 2700 (450 steps a correction) it replaced
            out.update(horizon=50, episodes=50, alpha_opt=8000.0, alpha_corr=8000.0,
                       max_opt_iter=1500, max_corr_iter=370, divisions=10)  # fmt: skip
    if algorithm == "pmga" and domain.q == 2:
        # the manifold of the hyper-policy's mean, in RA's whitened coordinates (σ = 0.1 fixed)
        # and 10-step episodes, scored by the weighted-sum node indicator (docs/methods.md §9):
        # its gradient needs no J, where the hypervolume's follows each node's noisy J (0.0196
        # to 0.0275 on seed 100). A cubic pinned at the paper's vertices from the straight
        # segment between them (ρ0 = 0; the pinned quadratic: 0.0136 on seed 100), the 21
        # trapezoid nodes × 50 antithetic pairs, 1,500 natural KL steps of 0.3: 3.15e7 samples.
        # Tuned on seeds 100-109: 0.0066 ± 0.0012 (KL 0.1: 0.0069, 0.03: 0.0079; a quartic at
        # 0.03: 0.0069); docs/results.md reports seeds 0-9
        # (learn_sigma, the action preset's exploring release noise, has no part here)
        out.update(indicator="weighted_sum", param_basis="whitened", param_sigma=0.1,
                   learn_param_sigma=False, degree=3, rho0=None, horizon=10, episodes=100,
                   iterations=1500, alpha=0.3, learn_sigma=0.0)  # fmt: skip
    if algorithm == "pmga" and domain.q == 3:
        # the weighted-sum indicator on the 28 grid nodes counted alike (node_weights=equal:
        # by their cubature weights the vertices, which hold the front's ends, would step 6×
        # slower), fixed natural steps σ²·α·∇L as RA's and the average of the iterates
        # (β 0.95); a sextic with free vertices, started as the affine map of the paper's
        # vertices (ρ0 = 0): on the 28 nodes of step 1/6 it can take any policy at each node.
        # 50 antithetic pairs of 50-step episodes (the 10-step objectives are biased here, see
        # RA), 1,200 steps: 1.68e8 samples. Seed 100: KL steps of 0.1 on quadrature weights, a
        # cubic, 0.0116; equal weights, fixed α 8000, β 0.95: cubic 0.0065, quartic 0.0050,
        # sextic 0.0049; the sextic at α 5000 0.0045, 3000 0.0042, 2000 0.0043, 1200 0.0049
        # (β 0.98 about the same); the preset with the cubature weights 0.0042, with the last
        # iterate 0.0041: neither choice matters there, the fixed steps did. Tuned on seeds
        # 100-109: 0.0042 ± 0.0032 (the spread is mostly each seed's evaluation draws);
        # docs/results.md reports seeds 0-9
        out.update(indicator="weighted_sum", node_weights="equal", param_basis="whitened",
                   param_sigma=0.1, learn_param_sigma=False, degree=6, pin_vertices=False,
                   rho0=None, horizon=50, episodes=100, iterations=1200, step="fixed",
                   alpha=3000.0, alpha_decay=0.0, average=0.95, learn_sigma=0.0)  # fmt: skip
    return out


@_parameter.register
def _(domain: GymDomain, algorithm: str, setting: str) -> dict[str, Any]:
    out: dict[str, Any] = {"exploration": "parameter"}
    if algorithm == "ra":
        # natural steps in the hyper-policy's metric (σ²∇J), bounded in KL: the step shrinks
        # with σ, so a chain whose objective is best at a deterministic policy (mountain car's
        # fuel) lets σ collapse and converges instead of jittering by a fixed step length
        out.update(gradient="natural", unit_gradients=False, step="kl", alpha=0.4)
        if domain.env_id == "mo-mountaincarcontinuous-v0":
            # tuned on seeds 100-102, ~8e6 steps: the fuel chain's end is best at θ0 = 0, and
            # from sigma 1 its first steps follow the smoothed objective into a valley of
            # controllers that are still at rest (fuel -0.05 to -0.26 on 2 of 3 seeds); from
            # sigma 0.5 with KL steps of 0.8, fuel >= -0.007 and time >= -71.2 on all three
            # (sigma 0.3: fuel -0.018). docs/results.md reports seed 0
            out.update(directions=4, episodes=20, max_iter=300, max_steps=10_000_000,
                       alpha=0.8, param_sigma=0.5)  # fmt: skip
        if domain.env_id in HOPPER_2D + HOPPER_3D:
            # deterministic linear controllers on running-normalised observations (ARS-like:
            # Mania et al. 2018), σ = 0.025 fixed, 8 antithetic pairs per chain and KL steps of
            # 4 (a normalised step 2σ long in the mean), three chains (λ = 0, ½, 1), 5e6 steps.
            # Learned on what MORL-Baselines scores: with the domain options returns=discounted
            # (γ 0.99) and horizon=300 (0.99^300 = 0.05) — undiscounted 1,000-step sums make
            # standing still the first optimum (HV 32,000-35,000 at 3e6-6e6 steps). Tuned on
            # seed 100: HV 105,912 at 3e6 steps (106,070 with the healthy reward removed while
            # learning)
            # (step_tol: once the budget is spent the gradients are zero and so are the KL
            # steps, which ends every chain instead of idling to max_iter)
            out.update(param_sigma=0.025, learn_param_sigma=False, alpha=4.0, directions=2,
                       episodes=16, max_iter=100_000, max_steps=5_000_000,
                       step_tol=1e-12)  # fmt: skip
        if domain.env_id in HOPPER_3D:
            # the same on (forward, height, energy): the grid of 2 divisions is 6 chains (the
            # vertices and the edges' midpoints), 10^6 steps a chain. Run on seed 100 only
            # (HV 16.0e6 against (-100, -100, -100), docs/results.md); not tuned further
            out.update(max_steps=6_000_000)
        if domain.env_id in HALFCHEETAH:
            # the hopper's controllers and KL steps with σ = 0.05, 16 antithetic pairs a chain and
            # 5 chains on the raw weights (forward, energy) ∝ (1, 1), (3, 5), (1, 3), (1, 5),
            # (1, 15); 10^7 steps (2·10^6 a chain), and an archive of every chain's iterates
            # (below; the front is filtered from them). A chain's end is a lottery between gaits
            # (forward 234-440 discounted); the chains that weigh the energy too ended at the
            # faster gaits more often than the pure-forward one (5 of 6 box runs on seed 100),
            # and the zero action's corner is covered by the archive's first iterates, so every
            # chain weighs both. Tuned on seeds 100-101 (docs/results.md): HV 46,724 / 47,166
            # (σ 0.025 on these weights 44,979 / 45,388; the earlier weights (1, 0) … (0, 1)
            # 43,545 / 47,573 at σ 0.025, 45,158 / 40,680 at σ 0.05; seed 102 46,469; with every
            # 2nd iterate archived, seed 100 46,967; with every iterate, below).
            # On v5 (the energy in units 10× v4's, _halfcheetah_energy_scale) the weights are
            # v4's with the energy's share divided by the scale: the same chains
            weights = HALFCHEETAH_WEIGHTS
            scale = _halfcheetah_energy_scale(domain.env_id)
            if scale != 1.0:
                rows = [(f, e / scale) for f, e in HALFCHEETAH_WEIGHTS]
                weights = tuple(map(tuple, check_weights(rows, 2, normalise=True).tolist()))
            # The archive keeps every iterate (about 1,045 policies): a chain's fast end moves
            # by ±25 forward from one KL step to the next, and the front takes the best of the
            # iterates it is shown (the archive of every 2nd is a subset; seeds 100-102, the
            # same chains: 47,093 / 47,646 / 46,208 against 46,872 / 47,218 / 45,861 with every
            # 2nd, +332 on average; every 10th on seed 100: 45,541, see docs/results.md); each
            # policy is evaluated on 10 episodes (deterministic controllers, only the initial
            # states vary), the protocol's 5 apart
            out.update(param_sigma=0.05, learn_param_sigma=False, alpha=4.0, episodes=32,
                       weights=weights, archive_every=1, max_iter=100_000,
                       max_steps=10_000_000, step_tol=1e-12, eval_episodes=10)  # fmt: skip
    if algorithm == "pfa" and domain.env_id in HOPPER_2D:
        # RA's hopper controllers and steps (σ = 0.025 fixed, 8 antithetic pairs, natural KL
        # steps of 4) for phase 1 (400 steps towards the forward optimum) and the corrections (3
        # a point), moves of KL 2 along the front, up to 300 points within 5·10⁶ steps; each point
        # evaluated on 10 episodes (the controllers are deterministic: only the initial states
        # vary; 100 for 300 points cost as long as the learning). Seed 100: HV 104,193 under the
        # protocol (47 of 300 points non-dominated), 613 s learning on one worker beside another
        # run (docs/results.md)
        out.update(_PFA_HOPPER)
    if algorithm == "pfa" and domain.env_id in HOPPER_3D:
        # the 2-objective hopper's PFA on (forward, height, energy), RA's 3-objective budget
        # (6·10⁶ steps): from phase 1's forward optimum each point follows the height or the
        # energy, a triangle of points (a point that followed the height branches to both, one
        # that followed the energy goes on along it; docs/methods.md §7), moves of KL 4 along
        # the front (twice the 2-objective hopper's: the triangle of 300 points then spans more
        # of the front). Seed 100 (docs/results.md): HV 15,777,829 under the protocol (moves of
        # KL 2: 14,805,670; phase 1 on the height, first = 2: 12,776,871; RA 16,044,504)
        out.update(_PFA_HOPPER, max_steps=6_000_000, alpha=4.0)
    if algorithm == "pfa" and domain.env_id in HALFCHEETAH:
        # the hopper's PFA with RA's half-cheetah controllers (σ = 0.05 fixed, 16 pairs): phase 1
        # is a chain on the forward objective, and the front is only as fast as the gait it
        # ends at, so it gets 600 steps (5.76·10⁶ env steps of the cell's 300-step episodes);
        # the walk then moves towards the energy by unit steps of length α = 0.5 in the Fisher
        # metric (a mean shift of ασ, KL α²/2 = 0.125; with the hopper's α = 2 it reached the
        # zero action's corner within 6 points and spent the rest of its 300 there), 10⁷ steps
        # in all. Seed 100: 400 phase-1 steps, α 2: 41,300; 600, α 2: 42,226; 600, α 0.5:
        # 44,722 (docs/results.md)
        out.update(_PFA_HOPPER, alpha=0.5, max_opt_iter=600, param_sigma=0.05, episodes=32,
                   max_steps=10_000_000)  # fmt: skip
    if algorithm == "pmga" and domain.env_id in HOPPER_2D:
        # the vertices by RA's hopper steps (200 unit steps of 2σ, σ = 0.025 fixed, 8 antithetic
        # pairs, per objective; 1.46·10⁶ steps on seed 100), then the pinned quadratic between
        # them by the weighted-sum indicator on the raw objectives (p_U = (1, 1), p_AU = 0) at 5
        # trapezoid nodes counted alike, natural KL steps of 2 (the middle node moves about 2σ),
        # 3·10⁶ steps; the front returned at 21 points, each evaluated on 5 episodes. Seed 100:
        # HV 106,054 under the protocol, 4,445,644 steps, 476 s learning on one worker while the
        # test suite shared the cores (docs/results.md)
        out.update(_PMGA_HOPPER)
    if algorithm == "pmga" and domain.env_id in HOPPER_3D:
        # the 2-objective hopper's PMGA on (forward, height, energy): 3 vertices by RA's steps,
        # the quadratic on the triangle pinned at them (3 free coefficients per weight) by the
        # weighted-sum indicator on the raw objectives at the 6 nodes of the triangular grid of
        # 2 divisions (the vertices and the edges' midpoints) counted alike; the front at the 28
        # points of the grid of 6 divisions. The vertices take about 2.5·10⁶ steps (6.5·10⁶ in
        # all). Seed 100: HV 18,234,314 under the protocol, 14 of the 28 points non-dominated
        # (docs/results.md); not tuned further
        out.update(_PMGA_HOPPER, p_U=(1.0, 1.0, 1.0), p_AU=(0.0, 0.0, 0.0), quadrature="grid",
                   n_points=6, max_steps=4_000_000, front_points=28)  # fmt: skip
    if algorithm == "pmga" and domain.env_id in HALFCHEETAH:
        # the hopper's PMGA with RA's half-cheetah controllers (σ = 0.05 fixed, 16 pairs;
        # vertex steps of 2σ): vertices 3.84·10⁶ steps, the quadratic 6·10⁶ (≤ 10⁷ in all, on the
        # cell's 300-step episodes). The energy is scored 3× in v4's units in the weighted-sum
        # indicator (p_U = (1, 1/3)): the nodes' weights λ(t) = (1 − t, t) are then the raw
        # weights (1 − t, 3t), whose forward shares (1 − t)/(1 + 2t) span RA's chains' (1/2 at
        # t = 1/4 … 1/16 at t = 5/6) along the curve; with p_U = (1, 1) the nodes
        # chase the forward objective alone (seed 100: 41,591 against 46,021, 13.8·10⁶ steps
        # each). The front is returned at 81 points (a superset of 21's: the curve's fast end
        # and its drop to the zero action want more than 21); on v5 p_U's energy entry is
        # multiplied by _halfcheetah_energy_scale. Tuned on seeds 100-102 (docs/results.md;
        # their vertex searches then drew from one stream whatever the seed)
        energy = _halfcheetah_energy_scale(domain.env_id) / 3
        out.update(_PMGA_HOPPER, param_sigma=0.05, p_U=(1.0, energy), vertex_alpha=0.1,
                   episodes=32, max_steps=6_000_000, front_points=81)  # fmt: skip
    return out


#: PFA's 2-objective hopper preset (its comment in ``_parameter``); the half-cheetah's is this one
#: with RA's half-cheetah controllers and a longer phase 1
_PFA_HOPPER: dict[str, Any] = dict(
    gradient="natural", unit_gradients=False, step="kl", alpha_opt=4.0, alpha_corr=4.0,
    alpha=2.0, max_opt_iter=400, max_corr_iter=3, tol_opt=0.0, tol_corr=0.0,
    require_improvement=False, max_points=300, param_sigma=0.025, learn_param_sigma=False,
    episodes=16, max_steps=5_000_000, eval_episodes=10,
)  # fmt: skip
#: PMGA's 2-objective hopper preset (its comment in ``_parameter``); the half-cheetah's is this
#: one with RA's half-cheetah controllers, the energy weighed 3x and a longer curve
_PMGA_HOPPER: dict[str, Any] = dict(
    learn_param_sigma=False, param_sigma=0.025, indicator="weighted_sum", p_U=(1.0, 1.0),
    p_AU=(0.0, 0.0), vertex_iters=200, vertex_alpha=0.05, episodes=16, degree=2,
    integration="quadrature", quadrature="trapezoid", n_points=5, node_weights="equal",
    gradient="natural", step="kl", alpha=2.0, iterations=100_000, max_steps=3_000_000,
    eval_episodes=5, front_points=21,
)  # fmt: skip
#: The 2-objective hopper ids of MO-Gymnasium (v4, the published runs', and its v5 twin)
HOPPER_2D = ("mo-hopper-2d-v4", "mo-hopper-2obj-v5")
#: The 3-objective hopper ids (forward, height, energy)
HOPPER_3D = ("mo-hopper-v4", "mo-hopper-v5")
#: The half-cheetah ids (v4, the published runs', and its v5 twin)
HALFCHEETAH = ("mo-halfcheetah-v4", "mo-halfcheetah-v5")


def _halfcheetah_energy_scale(env_id: str) -> float:
    """How many of v4's energy units one of ``env_id``'s is: v5 scores the half-cheetah's energy
    without v4's factor 0.1 (MO-Gymnasium's version history), so its presets' energy weights and
    scales are v4's tuned ones divided or multiplied by 10."""
    return 10.0 if env_id == "mo-halfcheetah-v5" else 1.0


#: The half-cheetah preset's chains: raw weights (forward, energy), every one on both objectives
#: (the forward share 1/2, 3/8, 1/4, 1/6, 1/16)
HALFCHEETAH_WEIGHTS = ((0.5, 0.5), (0.375, 0.625), (0.25, 0.75), (1 / 6, 5 / 6), (0.0625, 0.9375))


# ------------------------------------------------------------------------------ the presets
def _theta0(q: int) -> list[float]:
    """``vec(−0.5 I)``: Fig. 6's start for RA and PFA (column-major full gain)."""
    return (-0.5 * np.eye(q)).reshape(-1, order="F").tolist()


def _lqg_presets(q: int, algorithm: str, setting: str, horizon: int) -> dict[str, Any]:
    """RA/PFA/PMGA defaults on ``lqgQ``. The paper gives θ0 (Fig. 6) and the numbers of
    directions; step sizes and tolerances are not printed and were tuned on the exact LQG."""
    sampled = setting == "sampled"
    natural = {"gradient": "natural", "fisher_reg": 1e-6}
    if algorithm == "ra":
        # natural steps (the Fisher of the discounted state distribution when exact, the
        # estimated trajectory Fisher when sampled); tuned on the exact LQG and, sampled, on
        # seeds 100-101 (docs/results.md reports seeds 0-9)
        cfg: dict[str, Any] = {
            "theta0": _theta0(q), "directions": {2: 100, 3: 100}.get(q, 10), "alpha": 0.5,
            "tol": 0.01, "step_tol": 0.0, "max_iter": 1000, "unit_gradients": False, **natural,
        }  # fmt: skip
        if sampled:
            # a chain stops when its Pareto direction is within 0.5 standard errors of zero
            cfg.update(stop_z=0.5, max_iter=30, episodes=400, horizon=horizon)
            if q == 3:
                # retuned on seeds 100-109 (issue 10): 7.10e-4 → 2.3e-4 with 1.19e8 samples. The
                # Pareto test stopped ~30% of the chains at θ0, far from their λ-optimum; each
                # chain now tests its own direction (stop_on="direction": three consecutive
                # estimates within 0.5 standard errors of zero; on seeds 100-101 it does not fire
                # within max_iter) and returns the average of its iterates (the end-point noise,
                # mostly off-diagonal gains, moves points inside the front). 20-step episodes buy
                # 2.5× the episodes per sample: the truncation moves the weighted-sum optima by
                # ~1e-6 regret
                cfg.update(
                    directions=43, tol=0.0, stop_on="direction", stop_z=0.5, stop_patience=3,
                    max_iter=20, episodes=300, average=0.97, horizon=min(horizon, 20),
                )  # fmt: skip
            elif q > 3:
                cfg.update(directions=43, episodes=250)
        return cfg
    if algorithm == "pfa":
        cfg = {
            "theta0": _theta0(q), "alpha_opt": 0.3, "alpha": 0.05 if q == 2 else 0.3,
            "alpha_corr": 0.3, "tol_opt": 0.01, "tol_corr": 0.01, "unit_step": True,
            "unit_gradients": False, "require_improvement": True, "max_opt_iter": 10_000,
            "max_corr_iter": 100, "max_points": 20_000, **natural,
        }  # fmt: skip
        if sampled:
            cfg.update(
                stop_z=0.7, improve_z=3.0, max_corr_iter=5, max_points=400 if q == 2 else 2_000,
                episodes=400 if q == 2 else 550, horizon=horizon,
            )  # fmt: skip
            if q == 3:  # retuned on seeds 100-101: 3.71e-4 (1.40e8 samples) → 3.22e-4 (1.43e8)
                cfg.update(stop_z=0.6, max_points=1_700, episodes=500)
        return cfg
    if algorithm == "pmga":
        if q not in (2, 3):
            raise ValueError(f"PMGA presets exist for lqg2 and lqg3, not lqg{q}")
        # Fig. 7: ρ0 = [2, 2]ᵀ (2-obj, pinned form with one ρ per gain), ρ0 = 0 (3-obj). The
        # exact runs stop on the relative-improvement test (iterations is only a cap); 3-obj
        # uses D_AU(1 − β D_U), which stays positive, instead of the mixed indicator, whose
        # negative values make I·Vol fold the manifold (docs/methods.md §9)
        cfg = {
            "rho0": [2.0, 2.0] if q == 2 else [0.0] * 9, "alpha": 1.0, "iterations": 1000,
            "rel_tol": 1e-6, "integration": "quadrature",
            "n_points": 512 if q == 2 else 1326, "quadrature": "trapezoid" if q == 2 else "grid",
            "step": "unit", "tuning": "revert_halve",
        }  # fmt: skip
        if q == 3:
            cfg.update(indicator="antiutopia_utopia", beta=1.0)
        if sampled and q == 2:
            # tuned on seeds 100-129: 10 fixed trapezoid nodes × 5 episodes, decaying unit
            # steps; reuse=importance pools the last 6 iterations (docs/methods.md §9)
            cfg.update(
                iterations=400, rel_tol=0.0, integration="quadrature", n_points=10,
                quadrature="trapezoid", tuning="none", alpha=0.5, alpha_decay=0.2,
                episodes=5, horizon=horizon, reuse_iterations=6,
            )  # fmt: skip
        elif sampled:
            # tuned on seeds 100-102: small steps and 100 episodes (fewer bias the volume)
            cfg.update(
                iterations=200, rel_tol=0.0, integration="monte_carlo", n_points=5,
                quadrature="", tuning="none", alpha=0.02, episodes=100, horizon=horizon,
            )  # fmt: skip
        return cfg
    return {}


def _reservoir_presets(q: int, algorithm: str) -> dict[str, Any]:
    """RA/PFA/PMGA defaults on ``damQ`` (learning protocols of docs/methods.md §2)."""
    if algorithm == "ra":
        # natural steps from eNAC with the estimated Fisher, KL-bounded; each chain runs to the
        # stationary point of its own λ-weighted objective (stop_on="direction", eight consecutive
        # estimates within 0.6 standard errors of zero), with preferences on the SDP's
        # box-normalised objectives so that the chains are the reference front's weights; no
        # learning penalty (the hinge slows the chains: 0.065 against 0.029 on dam2). Tuned on
        # seeds 100-105 (docs/results.md reports seeds 0-9); the budgets stay within the
        # previous presets' samples (dam2 1.79e7, dam3 3.56e7).
        cfg: dict[str, Any] = {
            "theta0": list(THETA0), "gradient": "natural", "step": "kl", "estimator": "enac",
            "unit_gradients": False, "tol": 0.0, "stop_on": "direction", "stop_z": 0.6,
            "stop_patience": 8, "step_tol": 0.0, "penalty": "none", "tau": 50.0,
            "preferences": "box", "episodes": 250,
        }  # fmt: skip
        if q == 2:
            cfg.update(directions=10, max_iter=650, alpha=0.3, horizon=10)
        else:  # longer episodes: with 10 steps the hydropower trade-off is out of reach
            # dam3 retuned on seeds 100-109 (third session): 15-step episodes, 300 of them and a
            # wider start (τ = 100) against 20 × 250 and τ = 50: 0.0159 -> 0.0142 at 3.55e7
            cfg.update(directions=6 if q == 3 else 4, max_iter=282, alpha=0.5, horizon=15,
                       episodes=300, tau=100.0)  # fmt: skip
        return cfg
    if algorithm == "pfa":
        # the weighted correction (docs/methods.md §7): a walk over the SDP's box-normalised
        # weight grid from the irrigation (dam2) / hydropower (dam3) optimum — from the flooding
        # optimum every release is clipped and nothing moves — each point a warm-started,
        # eNAC/KL natural chain on its own weight, the variance reset to θ0's before every
        # correction (the policy phase 1 leaves is nearly deterministic, so KL steps would not
        # move its mean). Tuned on seeds 100-109 (dam2) / 100-103 (dam3); budgets within the
        # previous presets' samples (dam2 9.9e6, dam3 6.59e7).
        cfg = {
            "theta0": list(THETA0), "correction": "weighted", "preferences": "box",
            "gradient": "natural", "estimator": "enac", "step": "kl", "unit_gradients": False,
            "unit_step": True, "alpha": 0.1, "tol_opt": 0.0, "tol_corr": 0.0, "stop_z": 0.6,
            "stop_patience": 8, "require_improvement": False, "widen_variance": True,
            "widen_every": True, "sigma_min": 0.01, "penalty": "none", "tau": 50.0,
            "episodes": 250, "max_opt_iter": 300, "max_points": 100 if q == 2 else 1_000,
        }  # fmt: skip
        if q == 2:
            cfg.update(first=2, divisions=10, alpha_opt=0.3, alpha_corr=0.5, max_corr_iter=330,
                       horizon=10)  # fmt: skip
        else:
            cfg.update(first=3, divisions=7, alpha_opt=0.5, alpha_corr=0.5, max_corr_iter=356,
                       horizon=20)  # fmt: skip
        return cfg
    if algorithm == "pmga":
        if q not in VERTICES:
            raise ValueError(f"PMGA presets exist for dam2 and dam3, not dam{q}")
        # the hypervolume of the manifold's nodes (docs/methods.md §9): the integral of the
        # paper's indicators rewards a folded, oscillating front here, and at the paper's
        # σ = 0.1 the likelihood-ratio estimate of ∇L is pure noise (its sign is random at 1,000
        # episodes a node), so the updates did not move the loss (0.0456 after 250 updates,
        # 0.0456 with none). Exploring with σ = 3 while learning (evaluation keeps σ = 0.1) the
        # estimate agrees with the finite difference (cos 0.97-1.0), and natural KL steps follow
        # the ill-conditioned radial features. Tuned on seeds 100-109 (full evaluation):
        # dam2 0.0192 ± 0.0037 and dam3 0.0132 ± 0.0028, against 0.0456 / 0.0218 for the
        # mixed-indicator preset. The paper's ρ0, vertex policies and σ = 0.1 are kept.
        cfg = {
            "vertex_theta": [list(r) for r in VERTICES[q]],
            "rho0": [-20.0] * 5 if q == 2 else [0.0] * 15,  # paper VI-B
            "indicator": "hypervolume", "integration": "quadrature", "gradient": "natural",
            "step": "kl", "tuning": "none", "learn_sigma": 3.0, "horizon": 100,
        }  # fmt: skip
        if q == 2:  # 21 trapezoid nodes x 500 episodes x 100 steps, 30 updates: 3.26e7 steps
            cfg.update(quadrature="trapezoid", n_points=21, episodes=500, iterations=30,
                       alpha=0.2)  # fmt: skip
        else:  # the 28-node grid of step 1/6 x 1,000 episodes, 60 updates: 1.71e8 steps
            cfg.update(quadrature="grid", n_points=28, episodes=1000, iterations=60, alpha=0.3,
                       alpha_decay=0.05)  # fmt: skip
        return cfg
    if algorithm == "sdp":
        from mopg.algorithms import sdp  # deferred: scipy.sparse, which other runs do not need

        return {k: v for k, v in sdp.defaults(q).items() if k != "seed"}  # the run's seed
    if algorithm in ("fqi", "mofqi") and q >= 3:
        # the config classes hold dam2's sizes (docs/fqi.md); more objectives, more data: twice
        # the transitions, the SDP's weight grid, ten times MOFQI's tuples
        cfg = {"n_samples": 20_000, "weight_divisions": {3: 6}.get(q, 4)}
        if algorithm == "fqi":
            # 10 iterations of 30 trees instead of 20 of 50: 3.3 times less work, the same loss
            # within its noise (tuned on seeds 100+, docs/fqi.md "Faster dam3 FQI")
            cfg.update(n_iterations=10, n_estimators=30)
        else:
            # the compiled Extra-Trees, each tree grown anew every 4 fits and its leaves
            # refitted in between: MOFQI's 500,000 tuples in about 55 s instead of 270 s, the
            # loss within its noise (tuned on seeds 100-103, docs/fqi.md "Compiled trees")
            cfg.update(n_tuples=500_000, regressor="compiled", regrow_period=4)
        return cfg
    return {}


def _gym_presets(q: int, algorithm: str) -> dict[str, Any]:
    """RA/PFA/PMGA defaults on gym domains (θ0 from :meth:`GymDomain.theta0`). The tolerances
    are 0, so chains and corrections run their fixed iteration counts within the ``max_steps``
    budget: estimated Pareto norms are noise-dominated, and a zero gradient at θ0 (no episode
    reached a sparse reward yet) would otherwise stop every chain at once (docs/methods.md §15)."""
    if algorithm == "ra":
        return {"directions": {2: 10, 3: 5}.get(q, 3), "alpha": 0.2, "tol": 0.0,
                "step_tol": 0.0, "max_iter": 30, "unit_gradients": True}  # fmt: skip
    if algorithm == "pfa":
        return {
            "alpha_opt": 0.2, "alpha": 0.2, "alpha_corr": 0.2, "tol_opt": 0.0, "tol_corr": 0.0,
            "unit_step": True, "unit_gradients": True, "max_opt_iter": 30, "max_corr_iter": 5,
            "max_points": 30, "require_improvement": False,
        }  # fmt: skip
    if algorithm == "pmga":
        return {"alpha": 0.1, "iterations": 30, "integration": "monte_carlo", "n_points": 5,
                "quadrature": "", "step": "unit", "tuning": "none"}  # fmt: skip
    return {}
