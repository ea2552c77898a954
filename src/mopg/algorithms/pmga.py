"""Policy-manifold gradient algorithm — PMGA (paper V, equation (2); SPEC §9).

A manifold ``θ = φ_ρ(t)``, ``t ∈ T`` (the ``b``-simplex, ``b = q − 1``), is mapped by the returns
onto the approximate front ``J(φ_ρ(T))``. PMGA maximises (paper V-A)

    ``L(ρ) = ∫_T I(J(φ_ρ(t))) Vol(T(t)) dt``,   ``T = D_θJ · D_tφ_ρ``  (``q × b``),
    ``Vol(X) = √det(XᵀX)``,

with ``I`` a Pareto-optimality indicator (:mod:`mopg.indicators`, maximised), by normalised
gradient ascent on ``ρ``. The integral is a weighted sum over nodes ``t_n``:
``L ≈ Σ_n w_n I_n Vol_n`` — a deterministic quadrature (exact setting) or ``n_points`` random
points per iteration (sampled setting), :func:`mopg.manifolds.simplex_points` / ``simplex_sample``.

Gradient, equation (2) of the paper, for each ``ρ_i``::

    ∂L/∂ρ_i = ∫ ∂/∂ρ_i (I∘J∘φ_ρ) Vol(T) dt
            + ∫ (I∘J∘φ_ρ) Vol(T) vec((TᵀT)⁻ᵀ)ᵀ N_b (I_b ⊗ Tᵀ) D_ρi T dt

    D_ρi T = (D_tφᵀ ⊗ I_q) D_θ(DJ) D_ρi φ + (I_b ⊗ D_θJ) D_ρi(D_tφ)

with ``N_b = ½(I_{b²} + K_bb)`` (``K_bb`` the commutation matrix, ``K vec(A) = vec(Aᵀ)``),
``D_ρi T`` and ``D_ρi(D_tφ)`` column-major vectorised (``vec``), and ``D_θ(DJ)`` the
``(q·d × d)`` Jacobian of ``vec(DJ)``: row ``i + q·(m − 1)`` holds ``∂²J_i/∂θ_m∂θ_·`` (objective
index fastest, :func:`stack_hessian`). The reference toolbox's sampled code stacked the Hessians
block-wise per objective, which is wrong whenever ``q > 1`` and ``d > 1`` (SPEC §9, §14).

The first term is ``(dI/dθ) · D_ρi φ`` where ``dI/dθ = (dI/dJ) · D_θJ`` for the indicators of
``J`` only; :class:`~mopg.indicators.ParetoNorm` also depends on ``D_θJ`` and gives ``dI/dθ``
through the Hessian (``value_and_grad_theta(J, DJ, HJ)``), so every indicator takes one path.

Update (SPEC §9): ``ρ ← ρ + α ∇L/‖∇L‖`` (``step="normalized"``) with the reference's in-learning
step-size tuning (``tuning="revert_halve"``: when ``L`` at the trial point is lower than at the
current point, the trial is rejected, ``ρ`` stays, ``α`` is halved and the step is retried with
the stored gradient), or Adam (``step="adam"``). See :func:`pmga` for exactly what is counted.

Shapes (batch axis first): ``t[N, b]``, ``rho[k]``, ``theta[N, d]``, ``J[N, q]``,
``DJ[N, q, d]``, ``HJ[N, q, d, d]``.
"""

from __future__ import annotations

import time
from collections.abc import Mapping
from dataclasses import asdict, dataclass
from typing import Any, Literal

import numpy as np

from mopg import indicators as ind
from mopg.manifolds import ManifoldJet, PolynomialManifold, simplex_points, simplex_sample
from mopg.oracles import Estimate, Oracle
from mopg.results import Result

__all__ = [
    "PMGAInfo",
    "commutation_matrix",
    "describe_indicator",
    "describe_manifold",
    "equation2",
    "evaluate_pmga",
    "front_at",
    "front_nodes",
    "indicator_from_description",
    "manifold_from_description",
    "objective_and_gradient",
    "pmga",
    "pmga_defaults",
    "run_pmga",
    "stack_hessian",
    "volume",
]

Integration = Literal["quadrature", "monte_carlo"]
Step = Literal["normalized", "adam"]
Tuning = Literal["revert_halve", "none"]


# --------------------------------------------------------------------------------- linear algebra
def stack_hessian(HJ: np.ndarray, *, layout: str = "interleaved") -> np.ndarray:
    """The stacked Hessian ``D_θ(DJ)[N, q·d, d]`` of ``HJ[N, q, d, d]`` (paper V-A).

    ``layout="interleaved"`` (correct): row ``i + q·m`` (0-based) holds ``∂²J_i/∂θ_m∂θ_·``, i.e.
    the Jacobian of the column-major ``vec(DJ)``. ``layout="blockwise"`` reproduces the reference
    toolbox's sampled code (row ``m + d·i``), kept only to show that it is wrong (SPEC §14).
    """
    HJ = np.asarray(HJ, dtype=float)
    N, q, d, _ = HJ.shape
    if layout == "interleaved":
        return HJ.transpose(0, 2, 1, 3).reshape(N, d * q, d)
    if layout == "blockwise":
        return HJ.reshape(N, q * d, d)
    raise ValueError(f"unknown Hessian layout {layout!r}; expected 'interleaved' or 'blockwise'")


def commutation_matrix(b: int) -> np.ndarray:
    """``K_bb`` (``b² × b²``): ``K vec(A) = vec(Aᵀ)`` for ``A`` of shape ``b × b``."""
    K = np.zeros((b * b, b * b))
    for i in range(b):
        for j in range(b):
            K[i * b + j, j * b + i] = 1.0
    return K


def _vec(M: np.ndarray) -> np.ndarray:
    """Column-major ``vec`` of a batch ``M[N, r, c] -> [N, r·c]`` (index ``row + r·col``)."""
    return M.transpose(0, 2, 1).reshape(M.shape[0], -1)


def _kron(A: np.ndarray, B: np.ndarray) -> np.ndarray:
    """Batched Kronecker product ``A[N, a, c] ⊗ B[N, i, j] -> [N, a·i, c·j]`` (either may be 2-D)."""
    A = A if A.ndim == 3 else A[None]
    B = B if B.ndim == 3 else B[None]
    N = max(A.shape[0], B.shape[0])
    out = np.einsum("nac,nij->naicj", A, B)
    return out.reshape(N, A.shape[1] * B.shape[1], A.shape[2] * B.shape[2])


def volume(T: np.ndarray) -> np.ndarray:
    """``Vol(T) = √det(TᵀT)`` for a batch ``T[N, q, b]``."""
    G = np.einsum("nqa,nqc->nac", T, T)
    return np.sqrt(np.maximum(np.linalg.det(G), 0.0))


# --------------------------------------------------------------------------------- equation (2)
@dataclass(frozen=True)
class PMGAInfo:
    """Per-node quantities of one evaluation of ``L`` (``info`` of :func:`objective_and_gradient`)."""

    t: np.ndarray  # [N, b]
    weights: np.ndarray  # [N]
    theta: np.ndarray  # [N, d]
    J: np.ndarray  # [N, q]
    I: np.ndarray  # [N] indicator values
    vol: np.ndarray  # [N] Vol(T)
    grad_nodes: np.ndarray  # [N, k] integrand of ∂L/∂ρ
    samples: int  # environment steps spent by the oracle


def equation2(
    jet: ManifoldJet,
    est: Estimate,
    indicator: Any,
    *,
    D_theta_DJ: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Integrands of ``L`` and of its gradient at the nodes: ``(I[N], Vol[N], f[N], g[N, k])``
    with ``f = I·Vol`` and ``g[n, i]`` the integrand of ``∂L/∂ρ_i`` in equation (2).

    ``D_theta_DJ[N, q·d, d]`` overrides the stacked Hessian (default ``stack_hessian(est.HJ)``).
    """
    DJ, HJ = est.DJ, est.HJ
    if DJ is None or HJ is None:
        raise ValueError(
            "PMGA needs the Jacobian and the Hessian of J: call the oracle with order=2"
        )
    N, q, d = DJ.shape
    b = jet.D_t.shape[2]
    D_t_phi, D_rho_phi = jet.D_t, jet.D_rho  # [N, d, b], [N, d, k]
    if D_theta_DJ is None:
        D_theta_DJ = stack_hessian(HJ)  # [N, q·d, d], row i + q·m

    # T = D_θJ · D_tφ_ρ  (q × b) and its volume
    T = np.einsum("nqd,ndb->nqb", DJ, D_t_phi)
    TtT = np.einsum("nqa,nqc->nac", T, T)  # TᵀT (b × b)
    vol = np.sqrt(np.maximum(np.linalg.det(TtT), 0.0))

    # indicator and its θ-gradient (dI/dJ · D_θJ, or through HJ for ParetoNorm)
    I, dI_dtheta = indicator.value_and_grad_theta(est.J, DJ, HJ)  # [N], [N, d]

    # first term of (2): ∂/∂ρ_i (I∘J∘φ_ρ) Vol(T) = (dI/dθ · D_ρi φ) Vol
    first = np.einsum("nd,ndk->nk", dI_dtheta, D_rho_phi) * vol[:, None]

    # D_ρi T = (D_tφᵀ ⊗ I_q) D_θ(DJ) D_ρi φ + (I_b ⊗ D_θJ) D_ρi(D_tφ)   (vec'd, q·b × k)
    kron_Dt_Iq = _kron(D_t_phi.transpose(0, 2, 1), np.eye(q))  # [N, q·b, q·d]
    kron_Ib_DJ = _kron(np.eye(b), DJ)  # [N, q·b, d·b]
    vec_D_rho_D_t = jet.D_rho_D_t.transpose(0, 2, 1, 3).reshape(N, d * b, -1)  # [N, d·b, k]
    D_rho_T = kron_Dt_Iq @ (D_theta_DJ @ D_rho_phi) + kron_Ib_DJ @ vec_D_rho_D_t

    # second term of (2): I Vol vec((TᵀT)⁻ᵀ)ᵀ N_b (I_b ⊗ Tᵀ) D_ρi T
    N_b = 0.5 * (np.eye(b * b) + commutation_matrix(b))
    # (pseudo-inverse: where Vol = 0 the term vanishes anyway, and TᵀT is symmetric)
    vec_inv = _vec(np.linalg.pinv(TtT, hermitian=True).transpose(0, 2, 1))  # vec((TᵀT)⁻ᵀ) [N, b²]
    kron_Ib_Tt = _kron(np.eye(b), T.transpose(0, 2, 1))  # I_b ⊗ Tᵀ  [N, b², b·q]
    row = np.einsum("na,ac,ncx->nx", vec_inv, N_b, kron_Ib_Tt)  # [N, q·b]
    second = (I * vol)[:, None] * np.einsum("nx,nxk->nk", row, D_rho_T)

    return I, vol, I * vol, first + second


def objective_and_gradient(
    manifold: Any,
    rho: np.ndarray,
    t: np.ndarray,
    weights: np.ndarray,
    oracle: Oracle,
    indicator: Any,
    *,
    rng: np.random.Generator | None = None,
) -> tuple[float, np.ndarray, PMGAInfo]:
    """``L(ρ) ≈ Σ_n w_n I(J(φ_ρ(t_n))) Vol(T_n)`` and ``∂L/∂ρ`` from equation (2).

    ``t[N, b]`` and ``weights[N]`` are integration nodes (a quadrature, or random points with
    Monte-Carlo weights ``vol(T)/N``); the oracle is asked for ``J``, ``DJ`` and ``HJ`` at
    ``θ_n = φ_ρ(t_n)`` in one batch (``order=2``). Returns ``(L, dL/dρ[k], info)``.
    """
    rho = np.asarray(rho, dtype=float)
    t = np.asarray(t, dtype=float)
    weights = np.asarray(weights, dtype=float)
    if weights.shape != (t.shape[0],):
        raise ValueError(f"weights must have shape ({t.shape[0]},), got {weights.shape}")
    jet = manifold.jet(rho, t)
    est = oracle(jet.theta, order=2, rng=rng)
    I, vol, f, g = equation2(jet, est, indicator)
    L = float(weights @ f)
    dL = weights @ g
    info = PMGAInfo(
        t=t, weights=weights, theta=jet.theta, J=est.J, I=I, vol=vol, grad_nodes=g,
        samples=int(est.samples),
    )  # fmt: skip
    return L, dL, info


def front_at(
    manifold: Any,
    rho: np.ndarray,
    t: np.ndarray,
    oracle: Oracle,
    *,
    rng: np.random.Generator | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """The continuous front queried at ``t[N, b]``: ``(θ = φ_ρ(t) [N, d], J(θ) [N, q])``."""
    theta = manifold.phi(np.asarray(rho, dtype=float), np.asarray(t, dtype=float))
    return theta, oracle(theta, order=0, rng=rng).J


def front_nodes(b: int) -> np.ndarray:
    """Default discretisation of ``T`` for the returned front: 1001 equispaced points on ``[0, 1]``
    (``b = 1``); the triangular grid of step 1/44 (1035 points) for ``b = 2``; a Sobol' set of
    1024 points otherwise."""
    if b == 1:
        return np.linspace(0.0, 1.0, 1001)[:, None]
    if b == 2:
        return simplex_points(2, 1035, "grid")[0]
    return simplex_points(b, 1024, "sobol")[0]


# --------------------------------------------------------------------------------- algorithm
def pmga(
    oracle: Oracle,
    manifold: Any,
    rho0: np.ndarray,
    indicator: Any,
    *,
    alpha: float,
    iterations: int,
    integration: Integration = "quadrature",
    n_points: int | None = None,
    quadrature: str | None = None,
    step: Step = "normalized",
    tuning: Tuning = "revert_halve",
    tol: float = 0.0,
    min_alpha: float = 1e-10,
    adam_betas: tuple[float, float] = (0.9, 0.999),
    adam_eps: float = 1e-8,
    front_t: np.ndarray | None = None,
    rng: np.random.Generator | None = None,
) -> Result:
    """Run PMGA from ``rho0`` for ``iterations`` updates of ``ρ`` (SPEC §9).

    Integration of ``L`` and ``∇L`` over ``T``:

    * ``"quadrature"`` (exact setting): fixed nodes ``simplex_points(b, n_points, quadrature)``
      — default ``b = 1`` the trapezoid rule on 512 nodes (the reference code), ``b = 2`` the
      piecewise-linear cubature on the triangular grid of step 1/50 (1326 nodes). (A Gauss rule
      is no better on the triangle: near its optimum the 3-objective LQG manifold folds, and
      ``Vol = |det|^{1/2}`` has a kink along the fold, so every rule converges slowly there;
      ``b ≥ 3``: 1024 Sobol' points);
    * ``"monte_carlo"`` (sampled setting): ``n_points`` (default 5) fresh uniform points per
      iteration, ``simplex_sample``. The oracle's ``L`` and ``∇L`` are then estimated at random
      ``t``; it is the same code path for the exact and the sampled oracle.

    Update of ``ρ`` (ascent, ``L`` is maximised):

    * ``step="normalized"``: ``ρ ← ρ + α g/‖g‖``;
    * ``step="adam"``: Adam on ``+g`` with step ``α`` (``adam_betas``, ``adam_eps``), bias-corrected.

    ``tuning="revert_halve"`` (the reference's in-learning tuning, exact PMGA): after a step, if
    ``L`` at the new ``ρ`` is lower than at the previous one, the step is rejected (``ρ`` reverts),
    ``α`` is halved and the step is retried from the previous ``ρ`` with its stored gradient.
    (The reference sets a step of length ``√lrate`` and halves ``lrate``; here ``α`` is the step
    length itself and is halved.) ``tuning="none"``: every step is taken with a fixed ``α``.
    Under Monte-Carlo integration the two values of ``L`` are estimated at different random
    nodes, so ``"revert_halve"`` then compares noisy estimates.

    The run stops after ``iterations`` accepted updates, or earlier when ``‖∇L‖ < tol`` or
    ``α < min_alpha`` (which also bounds the number of consecutive rejections).

    Counters (SPEC §8): ``iterations`` = accepted ``ρ`` updates; ``samples`` = environment steps
    spent by the oracle during learning (every evaluation, rejected trials included; the final
    front's evaluation is not learning and is not counted); ``extra["evaluations"]`` = oracle
    calls during learning. ``history[j]`` (one per accepted update, then the final point) has
    ``L`` and ``grad_norm`` at the point the update started from (``rho``), the step size ``alpha``
    used, and the cumulative ``samples``.

    Output: ``theta``/``J`` the front discretised at ``front_t`` (default :func:`front_nodes`),
    evaluated with the oracle; ``extra`` = ``rho`` (final, a list), ``manifold`` and
    ``indicator`` (JSON-able descriptions, see :func:`manifold_from_description`), ``t``
    (the nodes of the returned front), ``evaluations``, ``rejected`` (count of rejected trials).
    ``wall_seconds`` covers the whole call, the front's evaluation included.
    """
    if rng is None:
        rng = np.random.default_rng()
    if iterations < 0:
        raise ValueError(f"iterations must be >= 0, got {iterations}")
    if not alpha > 0:
        raise ValueError(f"alpha must be > 0, got {alpha}")
    if step not in ("normalized", "adam"):
        raise ValueError(f"unknown step {step!r}; expected 'normalized' or 'adam'")
    if tuning not in ("revert_halve", "none"):
        raise ValueError(f"unknown tuning {tuning!r}; expected 'revert_halve' or 'none'")
    b = manifold.b
    if integration == "quadrature":
        n = n_points if n_points is not None else {1: 512, 2: 1326}.get(b, 1024)
        kind = quadrature if quadrature is not None else {1: "trapezoid", 2: "grid"}.get(b, "sobol")
        t_fixed, w_fixed = simplex_points(b, n, kind)

        def nodes() -> tuple[np.ndarray, np.ndarray]:
            return t_fixed, w_fixed

    elif integration == "monte_carlo":
        n = n_points if n_points is not None else 5

        def nodes() -> tuple[np.ndarray, np.ndarray]:
            return simplex_sample(b, n, rng)

    else:
        raise ValueError(
            f"unknown integration {integration!r}; expected 'quadrature' or 'monte_carlo'"
        )

    # independent streams: learning draws (oracle, random t) and the final front's evaluation
    learn_rng, front_rng = rng, np.random.default_rng(rng.integers(2**63 - 1))
    samples = evaluations = rejected = 0

    def evaluate(r: np.ndarray) -> tuple[float, np.ndarray]:
        nonlocal samples, evaluations
        t, w = nodes()
        L, g, info = objective_and_gradient(manifold, r, t, w, oracle, indicator, rng=learn_rng)
        samples += info.samples
        evaluations += 1
        if not (np.isfinite(L) and np.all(np.isfinite(g))):
            raise FloatingPointError(f"PMGA: non-finite L or gradient at rho = {r.tolist()}")
        return L, g

    t0 = time.perf_counter()
    rho = np.asarray(rho0, dtype=float).copy()
    L, g = evaluate(rho)
    m = np.zeros_like(rho)
    v = np.zeros_like(rho)
    history: list[dict[str, Any]] = []
    done = 0
    while done < iterations:
        g_norm = float(np.linalg.norm(g))
        if g_norm < tol or alpha < min_alpha or g_norm == 0.0:
            break
        if step == "normalized":
            delta = alpha * g / g_norm
        else:  # Adam (Kingma & Ba 2015, Algorithm 1), ascent on L
            beta1, beta2 = adam_betas
            m_new = beta1 * m + (1.0 - beta1) * g
            v_new = beta2 * v + (1.0 - beta2) * g * g
            m_hat = m_new / (1.0 - beta1 ** (done + 1))
            v_hat = v_new / (1.0 - beta2 ** (done + 1))
            delta = alpha * m_hat / (np.sqrt(v_hat) + adam_eps)
        rho_new = rho + delta
        L_new, g_new = evaluate(rho_new)
        if tuning == "revert_halve" and L_new < L:
            rejected += 1
            alpha *= 0.5  # reject: keep ρ and its gradient, retry with half the step
            continue
        history.append(
            {"L": L, "grad_norm": g_norm, "alpha": alpha, "samples": samples, "rho": rho.tolist()}
        )
        if step == "adam":
            m, v = m_new, v_new
        rho, L, g = rho_new, L_new, g_new
        done += 1
    history.append(
        {"L": L, "grad_norm": float(np.linalg.norm(g)), "alpha": alpha, "samples": samples,
         "rho": rho.tolist()}
    )  # fmt: skip

    t_front = front_nodes(b) if front_t is None else np.asarray(front_t, dtype=float)
    theta, J = front_at(manifold, rho, t_front, oracle, rng=front_rng)
    wall = time.perf_counter() - t0
    return Result(
        algorithm="pmga",
        theta=theta,
        J=np.asarray(J, dtype=float),
        iterations=done,
        samples=samples,
        wall_seconds=wall,
        history=tuple(history),
        extra={
            "rho": rho.tolist(),
            "manifold": describe_manifold(manifold),
            "indicator": describe_indicator(indicator),
            "t": t_front.tolist(),
            "evaluations": evaluations,
            "rejected": rejected,
        },
    )


# --------------------------------------------------------------------------------- descriptions
def describe_manifold(manifold: Any) -> dict[str, Any]:
    """JSON-able ``{"class": name, "args": constructor keywords}`` of a :class:`PolynomialManifold`."""
    if not isinstance(manifold, PolynomialManifold):
        return {"class": type(manifold).__name__, "args": None}
    V = manifold.vertex_theta
    return {
        "class": "PolynomialManifold",
        "args": {
            "b": int(manifold.b),
            "degree": int(manifold.degree),
            "dim": int(manifold.dim),
            "squash": str(manifold.squash),
            "vertex_theta": None if V is None else [list(map(float, r)) for r in V],
        },
    }


def manifold_from_description(desc: Mapping[str, Any]) -> PolynomialManifold:
    """Rebuild the manifold described by :func:`describe_manifold`."""
    if desc.get("class") != "PolynomialManifold" or desc.get("args") is None:
        raise ValueError(f"cannot rebuild manifold {desc.get('class')!r}")
    return PolynomialManifold(**desc["args"])


_INDICATORS = {
    "Utopia": ind.Utopia,
    "Antiutopia": ind.Antiutopia,
    "Mixed": ind.Mixed,
    "AntiutopiaUtopia": ind.AntiutopiaUtopia,
    "ParetoNorm": ind.ParetoNorm,
}


def describe_indicator(indicator: Any) -> dict[str, Any]:
    """JSON-able ``{"class": name, "args": fields}`` of an indicator of :mod:`mopg.indicators`."""
    name = type(indicator).__name__
    try:
        args = asdict(indicator)
    except TypeError:
        return {"class": name, "args": None}
    args.pop("min_norm_weights", None)  # a function: rebuilt from mopg.directions
    return {
        "class": name,
        "args": {k: (list(v) if isinstance(v, tuple) else v) for k, v in args.items()},
    }


def indicator_from_description(desc: Mapping[str, Any]) -> Any:
    """Rebuild the indicator described by :func:`describe_indicator`."""
    cls = _INDICATORS.get(str(desc.get("class")))
    if cls is None or desc.get("args") is None:
        raise ValueError(f"cannot rebuild indicator {desc.get('class')!r}")
    args = dict(desc["args"])
    if cls is ind.ParetoNorm and len(args["p_AU"]) != 2:
        args["min_norm_weights"] = _min_norm_solver
    return cls(**args)


def _min_norm_solver(G: np.ndarray) -> np.ndarray:
    from mopg.directions import min_norm_weights

    return min_norm_weights(G)


# --------------------------------------------------------------------------------- presets
#: Release policies that pin the reservoir manifolds near the single-objective extremes: 5 mean
#: weights on the paper's features ``[1, e^{−|s−c_i|/w_i}]`` (``c = (0, 50, 120, 160)``,
#: ``w = (50, 20, 40, 50)``), fixed ``σ = 0.1``. How they were chosen (evaluation protocol returns,
#: 4,000 episodes; the SDP extremes of :func:`mopg.algorithms.sdp.reference_front` beside them):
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
_DAM_FLOOD = [93.8, -83.8, -8.2, 18.2, 87.0]
_DAM_IRRIGATION = [50.0, 0.0, 0.0, 0.0, 0.0]
_DAM_HYDRO = [29.6, -53.3, -2.4, 13.5, 82.1]
DAM_VERTICES: dict[int, list[list[float]]] = {
    2: [_DAM_FLOOD, _DAM_IRRIGATION],
    3: [_DAM_FLOOD, _DAM_IRRIGATION, _DAM_HYDRO],
}


def reservoir_vertices(q: int) -> list[list[float]]:
    """Vertex policies of the reservoir manifold for ``q`` objectives (see ``DAM_VERTICES``)."""
    if q not in DAM_VERTICES:
        raise ValueError(f"no reservoir vertex policies for q = {q}; known: {sorted(DAM_VERTICES)}")
    return [list(r) for r in DAM_VERTICES[q]]


_INDICATOR_NAMES = ("mixed", "utopia", "antiutopia", "antiutopia_utopia", "pareto")


def _make_indicator(cfg: Mapping[str, Any], q: int) -> Any:
    name = str(cfg["indicator"])
    p_U, p_AU = list(cfg["p_U"]), list(cfg["p_AU"])
    if name == "mixed":
        return ind.Mixed(p_U, p_AU, beta1=float(cfg["beta1"]), beta2=float(cfg["beta2"]))
    if name == "utopia":
        return ind.Utopia(p_U)
    if name == "antiutopia":
        return ind.Antiutopia(p_AU)
    if name == "antiutopia_utopia":
        return ind.AntiutopiaUtopia(p_U, p_AU, beta=float(cfg["beta"]))
    if name == "pareto":
        return ind.ParetoNorm(
            p_AU, beta=float(cfg["beta"]), min_norm_weights=None if q == 2 else _min_norm_solver
        )
    raise ValueError(f"unknown indicator {name!r}; expected one of {', '.join(_INDICATOR_NAMES)}")


def pmga_defaults(domain: Any, setting: str) -> dict[str, Any]:
    """Defaults of PMGA (SPEC §9, §13) for ``lqgQ`` (exact, sampled) and ``damQ`` (sampled)."""
    from mopg.domains.lqg import LQG
    from mopg.domains.reservoir import Reservoir

    q = domain.n_obj
    common: dict[str, Any] = {
        "indicator": "mixed",
        "p_U": np.asarray(domain.utopia, dtype=float).tolist(),
        "p_AU": np.asarray(domain.antiutopia, dtype=float).tolist(),
        "beta1": 1.0,
        "beta2": 1.0,
        "beta": 1.0,
    }
    if isinstance(domain, LQG):
        if q not in (2, 3):
            raise ValueError(f"PMGA presets exist for lqg2 and lqg3, not lqg{q}")
        cfg = {
            **common,
            # Fig. 7: ρ0 = [2, 2]ᵀ (2-obj, pinned form with one ρ per gain), ρ0 = 0 (3-obj)
            "rho0": [2.0, 2.0] if q == 2 else [0.0] * 9,
            "alpha": 1.0,
            "iterations": 46 if q == 2 else 141,  # Table I, PMGA ex.
            "integration": "quadrature",
            "n_points": 512 if q == 2 else 1326,
            "quadrature": "trapezoid" if q == 2 else "grid",
            "step": "normalized",
            "tuning": "revert_halve",
            "tol": 0.0,
            "min_alpha": 1e-10,
        }
        if setting == "sampled":
            cfg.update(
                iterations=141 if q == 2 else 151,  # Table I, PMGA apx.
                integration="monte_carlo", n_points=5, quadrature="", tuning="none",
                alpha=0.1, estimator="gpomdp", episodes=30, horizon=domain.horizon,
            )  # fmt: skip
        return cfg
    if isinstance(domain, Reservoir):
        if q not in (2, 3):
            raise ValueError(f"PMGA presets exist for dam2 and dam3, not dam{q}")
        return {
            **common,
            "vertex_theta": reservoir_vertices(q),
            "rho0": [-20.0] * 5 if q == 2 else [0.0] * 15,  # paper VI-B
            # σ = 0.1 makes the estimated ∇L very noisy (cos ≈ 0.1–0.2 between one estimate and
            # the mean of 20 at ρ0); with α = 1 the estimated L drifts down on dam2, α = 0.1 rises
            "alpha": 0.1,
            "iterations": 401 if q == 2 else 81,  # Table II
            "integration": "monte_carlo",
            "n_points": 5,
            "quadrature": "",
            "step": "normalized",
            "tuning": "none",
            "tol": 0.0,
            "min_alpha": 1e-10,
            "estimator": "gpomdp",
            "episodes": 100,  # SPEC §2: PMGA learns on 100 episodes x 100 steps
            "horizon": 100,
            "sigma": 0.1,
            "eval_episodes": 10_000,
        }
    raise ValueError(
        f"PMGA runs on the LQG and the reservoir, not on {getattr(domain, 'name', domain)!r}"
    )


def _build(domain: Any, cfg: Mapping[str, Any], setting: str) -> tuple[Oracle, PolynomialManifold]:
    from mopg import manifolds
    from mopg.domains.lqg import LQG
    from mopg.domains.reservoir import Reservoir
    from mopg.oracles import ExactLQGOracle, SampledOracle, lqg_policy

    q = domain.n_obj
    if isinstance(domain, LQG):
        manifold = manifolds.lqg2_pinned() if q == 2 else manifolds.lqg3_pinned()
        if setting == "exact":
            return ExactLQGOracle(domain, "diagonal"), manifold
        oracle = SampledOracle(
            domain, lqg_policy(domain, "diagonal"), episodes=int(cfg["episodes"]),
            horizon=int(cfg["horizon"]), estimator=str(cfg["estimator"]),
        )  # fmt: skip
        return oracle, manifold
    if isinstance(domain, Reservoir):
        if setting == "exact":
            raise ValueError(f"{domain.name} has no exact oracle; use --setting sampled")
        learn = domain.learning(penalty="none", normalise=False, horizon=int(cfg["horizon"]))
        oracle = SampledOracle(
            learn, domain.policy(sigma=float(cfg["sigma"])), episodes=int(cfg["episodes"]),
            horizon=int(cfg["horizon"]), estimator=str(cfg["estimator"]),
        )  # fmt: skip
        return oracle, manifolds.reservoir(q, np.asarray(cfg["vertex_theta"], dtype=float))
    raise ValueError(f"no PMGA oracle for domain {domain!r}")


def run_pmga(domain: Any, cfg: Mapping[str, Any], *, setting: str, seed: int) -> Result:
    """Build the oracle, manifold and indicator of ``cfg`` (see :func:`pmga_defaults`) and run."""
    oracle, manifold = _build(domain, cfg, setting)
    indicator = _make_indicator(cfg, domain.n_obj)
    rho0 = np.asarray(cfg["rho0"], dtype=float)
    if rho0.shape != (manifold.n_params,):
        raise ValueError(f"rho0 must have {manifold.n_params} values, got {rho0.size}")
    res = pmga(
        oracle, manifold, rho0, indicator, alpha=float(cfg["alpha"]),
        iterations=int(cfg["iterations"]), integration=cfg["integration"],
        n_points=int(cfg["n_points"]), quadrature=str(cfg["quadrature"]) or None,
        step=cfg["step"], tuning=cfg["tuning"], tol=float(cfg["tol"]),
        min_alpha=float(cfg["min_alpha"]), rng=np.random.default_rng(seed),
    )  # fmt: skip
    res.extra["structure"] = "diagonal" if manifold.squash == "lqg_sigmoid" else "policy"
    return res


def evaluate_pmga(domain: Any, cfg: Mapping[str, Any], result: Result, seed: int) -> np.ndarray:
    """Returns of the discretised front for the metrics: LQG exact closed form (diagonal ``K``);
    reservoir the evaluation protocol of SPEC §2 with PMGA's fixed-σ policy (``eval_episodes`` ×
    100 steps from the ten evaluation storages, raw units, no penalty), on its own random stream."""
    from mopg.domains.lqg import LQG
    from mopg.domains.reservoir import Reservoir

    theta = result.theta
    if isinstance(domain, LQG):
        return domain.exact(theta, "diagonal", order=0)[0]
    if isinstance(domain, Reservoir):
        return domain.evaluate_policies(
            domain.policy(sigma=float(cfg["sigma"])), theta,
            episodes=int(cfg.get("eval_episodes", 10_000)), rng=np.random.default_rng([seed, 1]),
        )  # fmt: skip
    raise ValueError(f"no PMGA evaluation for domain {domain!r}")  # pragma: no cover
