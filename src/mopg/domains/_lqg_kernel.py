"""Compiled step of the LQG's component-major rollout (numba): the linear-Gaussian policy's
noise, action and score, and the LQG transition and costs (docs/methods.md §1), in one call.

It replaces about fifteen numpy operations per step of :func:`mopg.estimators.rollout`'s fast
path (``LinearGaussianPolicy.score_transposed`` and ``LQG.step_transposed``) with the same
operations on the same operands in the same order, no fused multiply-adds, so the numbers are
the same bit for bit (``tests/test_estimators.py``). The release of the mean (``np.matmul``)
and the normal draws stay in numpy.
"""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(nogil=True, error_model="numpy")
def policy_step(
    mu: np.ndarray,
    z: np.ndarray,
    sd: np.ndarray,
    v: np.ndarray,
    dv: np.ndarray,
    s: np.ndarray,
    C: np.ndarray,
    R: np.ndarray,
    r: np.ndarray,
    consts: np.ndarray,
    full: bool,
    d_var: bool,
) -> None:
    """One step of every episode, in place.

    ``mu[P, m, N]``: the action means at the states ``s[P, m, N]``; ``z[P, N, m]``: standard
    normal draws, scaled by ``sd[P, m]`` (``e = sd z``, ``a = μ + e``). The score of ``(s, a)``
    is added to ``C[P, d, N]`` (full mean ``∂/∂M_aj = s_j (e_a / v_a)``, index ``a + m j``, or
    diagonal ``(s_a e_a) / v_a``; with ``d_var`` the variance terms
    ``(0.5 e² / v² − 0.5 / v) v'``). Then ``s ← s + a`` and the costs
    ``r_i = −(ξ Σs² + (1 − 2ξ) s_i² + (1 − ξ) Σa² + (2ξ − 1) a_i²)`` times ``ω`` are written
    to ``r[P, q, N]`` and added to ``R``. ``consts = (ξ, 1 − 2ξ, 1 − ξ, 2ξ − 1, ω)``; the sums
    over the components run left to right (numpy's order below eight components).
    """
    xi, c_ss, c_saa, c_aa, omega = consts[0], consts[1], consts[2], consts[3], consts[4]
    P, m, N = mu.shape
    dm = m * m if full else m
    e, act = np.empty((m, N)), np.empty((m, N))
    sum_ss, sum_aa = np.empty(N), np.empty(N)
    for p in range(P):
        for a in range(m):
            sda, er, ar, mr = sd[p, a], e[a], act[a], mu[p, a]
            for n in range(N):
                er[n] = sda * z[p, n, a]
                ar[n] = mr[n] + er[n]
        if full:
            for j in range(m):
                sj = s[p, j]
                for a in range(m):
                    va, cr, er = v[p, a], C[p, a + m * j], e[a]
                    for n in range(N):
                        cr[n] = cr[n] + sj[n] * (er[n] / va)
        else:
            for a in range(m):
                va, cr, er, sa = v[p, a], C[p, a], e[a], s[p, a]
                for n in range(N):
                    cr[n] = cr[n] + (sa[n] * er[n]) / va
        if d_var:
            for a in range(m):
                va, dva, cr, er = v[p, a], dv[p, a], C[p, dm + a], e[a]
                for n in range(N):
                    u = ((0.5 * er[n]) * er[n]) / (va * va) - 0.5 / va
                    cr[n] = cr[n] + u * dva
        s0, a0 = s[p, 0], act[0]
        for n in range(N):
            sum_ss[n] = s0[n] * s0[n]
            sum_aa[n] = a0[n] * a0[n]
        for c in range(1, m):
            sc, ac = s[p, c], act[c]
            for n in range(N):
                sum_ss[n] = sum_ss[n] + sc[n] * sc[n]
                sum_aa[n] = sum_aa[n] + ac[n] * ac[n]
        for c in range(m):
            sc, ac, rc, Rc = s[p, c], act[c], r[p, c], R[p, c]
            for n in range(N):
                x, y = sc[n], ac[n]
                t = c_ss * (x * x)
                t = (xi * sum_ss[n]) + t
                t = t + c_saa * sum_aa[n]
                t = t + c_aa * (y * y)
                t = -t
                t = t * omega
                rc[n] = t
                Rc[n] = Rc[n] + t
                sc[n] = x + y
