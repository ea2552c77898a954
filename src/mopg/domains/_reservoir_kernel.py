"""Compiled per-step kernel of :meth:`mopg.domains.reservoir.Reservoir._simulate` (numba).

One call per simulated step does, element by element, what the numpy loop did in about twenty
array operations: the transition and the raw rewards of docs/methods.md §2 (with the learning
protocol's penalties and scaling), their accumulation into the per-step-average returns, and the
exponents of the next step's radial features; when asked, also the policy's trajectory score and
each step's weighted rewards (for G(PO)MDP). Three things stay in numpy: the normal draws, the
exponential (``np.exp`` is vectorised; a scalar ``exp`` per element costs more than the whole
kernel) and the release mean (``np.matmul``, whose summation order a loop would not reproduce).
Every operation is the numpy loop's, on the same operands and in the same order, with no fused
multiply-add (numba does not contract without ``fastmath``), so the numbers are the same bit for
bit (``tests/test_reservoir_crn.py``).
"""

from __future__ import annotations

import functools
from collections.abc import Callable

import numpy as np
from numba import njit

#: penalty codes of :func:`step_kernel`
NONE, PRINTED, HINGE = 0, 1, 2
#: score codes of :func:`step_kernel`: none, the mean weights' only, and the variance's too
NO_SCORES, MEAN_SCORES, ALL_SCORES = 0, 1, 2


@njit(nogil=True, error_model="numpy")
def exponents(x: np.ndarray, centres: np.ndarray, neg_widths: np.ndarray, D: np.ndarray) -> None:
    """``D[i, p, n] = |x[p, n] − c_i| / (−w_i)``: the exponents of the radial features."""
    P, N = x.shape
    for i in range(centres.shape[0]):
        c, w = centres[i], neg_widths[i]
        for p in range(P):
            for n in range(N):
                D[i, p, n] = abs(x[p, n] - c) / w


@functools.cache
def step_kernel(
    q: int,
    penalty: int,
    normalise: bool,
    divide_S: bool,
    mef: bool,
    scores: int = NO_SCORES,
    per_step: bool = False,
) -> Callable[..., None]:
    """The compiled step for one configuration of the domain: the flags are constants of the
    compiled code, so its loop has no branches on them and vectorises (a division by a neutral
    ``S = 1`` or scale costs as much as the rest of the step). Compiled once per process and
    configuration (numba's on-disk cache is not used: its index is written without a lock, so
    concurrent processes could attach one configuration's code to another's key).

    ``step(mu, own_phi, x, z, sd, eps, R, D, centres, neg_widths, consts, scale, feat, G, v,
    dv, rt)`` advances every episode ``(p, n)`` in place. ``mu[p, n]``: the release mean at the
    storages ``x[p, n]``; ``z[p, n]``: standard normal policy noise, scaled by ``sd[p]``; ``eps``:
    standard normal draws of the inflows, ``[p, n]`` or ``[0, n]`` shared by the policies
    (``mean + std·ε``, as ``rng.normal`` computes it). ``R[k, p, n] += r_k · ω``; ``x`` becomes
    the next storages and, with ``own_phi``, ``D`` their features' exponents
    (:func:`exponents`). ``consts`` = ``(s_min_rel, S, h_flo, w_irr, η g γ, q_mef, w_hyd,
    q_flo_d, ω, std, mean)``. With ``scores`` (:data:`MEAN_SCORES`, or :data:`ALL_SCORES` for a
    policy with a variance parameter) the trajectory score of the linear-Gaussian policy on the
    radial features ``feat[j, p, n]`` (``feat[0] = 1``) is added to ``G[p, j, n]`` as
    ``LinearGaussianPolicy.score_and_hessian`` computes it: ``φ_j (e / v)`` for the mean
    weights and ``(0.5 e e / (v v) − 0.5 / v) v'`` for the variance parameter, ``e = sd z``,
    ``v, v'`` = ``v[p], dv[p]``. With ``per_step`` each weighted reward ``ω r_k`` of the step
    is also written to ``rt[p, k, n]`` (what G(PO)MDP needs). Each ``max``/``min`` is numpy's
    for finite operands and for a NaN first operand, so a NaN release mean gives NaN returns
    (numpy's also propagate a NaN second operand, which only NaN physics constants could make).
    """
    printed, hinge, pens = penalty == PRINTED, penalty == HINGE, penalty != NONE
    k2, k3 = min(2, q - 1), q - 1

    @njit(nogil=True, error_model="numpy", inline="always")
    def add(Rk, rk, n, y, pen, sk, omega):
        """``Rk[n] += ω · (min(y, 0) + penalty) / scale``: one reward into its sum (and, for
        G(PO)MDP, the weighted reward itself into ``rk[n]``)."""
        v = y if not y > 0.0 else 0.0
        if pens:
            v = v + pen
        if normalise:
            v = v / sk
        v = v * omega
        if per_step:
            rk[n] = v
        Rk[n] = Rk[n] + v

    @njit(nogil=True, error_model="numpy")
    def step(
        mu, own_phi, x, z, sd, eps, R, D, centres, neg_widths, consts, scale, feat, G, v, dv, rt
    ):
        s_min_rel, S, h_flo, w_irr, c_pow = consts[0], consts[1], consts[2], consts[3], consts[4]
        q_mef, w_hyd, q_flo_d, omega = consts[5], consts[6], consts[7], consts[8]
        std, mean = consts[9], consts[10]
        P, N = x.shape
        shared = eps.shape[0] == 1
        s0, s1, s2, s3 = scale[0], scale[1], scale[k2], scale[k3]
        for p in range(P):  # one contiguous row at a time, so that the loop over n vectorises
            xr, mur, zr, er, sdp = x[p], mu[p], z[p], eps[0 if shared else p], sd[p]
            R0, R1, R2, R3 = R[0, p], R[1, p], R[k2, p], R[k3, p]
            r0, r1, r2, r3 = (
                (rt[p, 0], rt[p, 1], rt[p, k2], rt[p, k3]) if per_step else (R0, R1, R2, R3)
            )
            if scores:
                f1, f2, f3, f4 = feat[1, p], feat[2, p], feat[3, p], feat[4, p]
                G0, G1, G2, G3, G4 = G[p, 0], G[p, 1], G[p, 2], G[p, 3], G[p, 4]
                G5 = G[p, 5] if scores == ALL_SCORES else G[p, 4]
                vp, dvp = v[p], dv[p]
            for n in range(N):
                s = xr[n]
                e = sdp * zr[n]
                a = mur[n] + e
                if scores:
                    ev = e / vp
                    G0[n] = G0[n] + ev  # the constant feature: 1 · (e / v) is e / v
                    G1[n] = G1[n] + f1[n] * ev
                    G2[n] = G2[n] + f2[n] * ev
                    G3[n] = G3[n] + f3[n] * ev
                    G4[n] = G4[n] + f4[n] * ev
                    if scores == ALL_SCORES:
                        u = ((0.5 * e) * e) / (vp * vp) - 0.5 / vp
                        G5[n] = G5[n] + u * dvp
                inflow = er[n] * std
                inflow = inflow + mean
                # numpy's maximum(u, w) is u unless u < w, its minimum(u, w) u unless u > w
                a_lo = s - s_min_rel
                a_lo = a_lo if not a_lo < 0.0 else 0.0
                rel = a if not a < a_lo else a_lo
                rel = rel if not rel > s else s
                t = (s + inflow) - rel
                s_next = t if not t < 0.0 else 0.0
                h = s_next / S if divide_S else s_next
                pen = 0.0
                if printed:
                    u, w = a - s, a_lo - a
                    pen = -(u if not u < w else w)
                elif hinge:
                    pen = -abs(rel - a)
                add(R0, r0, n, h_flo - h, pen, s0, omega)
                add(R1, r1, n, rel - w_irr, pen, s1, omega)
                if q >= 3:
                    power = c_pow * h
                    if mef:
                        g = rel - q_mef
                        power = power * (g if not g < 0.0 else 0.0)
                    else:
                        power = power * rel
                    power = power / 3.6e6
                    add(R2, r2, n, power - w_hyd, pen, s2, omega)
                if q >= 4:
                    add(R3, r3, n, q_flo_d - rel, pen, s3, omega)
                xr[n] = s_next
        if own_phi:
            exponents(x, centres, neg_widths, D)

    return step
