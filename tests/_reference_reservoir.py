"""Slow, obvious twin of ``mopg.domains.reservoir.Reservoir``: one storage at a time, plain floats.

Written from docs/methods.md §2 line by line (no numpy in the arithmetic), to test the batched simulator
bit for bit on the same inflow draws.
"""

from __future__ import annotations

import numpy as np


def reference_transition(dom, s: float, a: float, eps: float) -> tuple[float, list[float]]:
    """One step of one reservoir: storage ``s``, raw release ``a``, inflow ``eps`` -> (s', r)."""
    a_lo = max(s - dom.s_min_rel, 0.0)
    a_hi = s
    rel = min(max(a, a_lo), a_hi)  # ã = clip(a, a_lo, a_hi); a_lo <= a_hi since s >= 0
    s_next = max(s + eps - rel, 0.0)
    h = s_next / dom.S
    rewards = [
        -max(h - dom.h_flo, 0.0),  # upstream flooding
        -max(dom.w_irr - rel, 0.0),  # irrigation deficit
    ]
    if dom.q >= 3:
        power = dom.eta * dom.g * dom.gamma_h2o * h * max(rel - dom.q_mef, 0.0) / 3.6e6
        rewards.append(-max(dom.w_hyd - power, 0.0))  # hydropower deficit
    if dom.q >= 4:
        rewards.append(-max(rel - dom.q_flo_d, 0.0))  # downstream flooding
    if dom.penalty == "printed":
        p = -max(a - a_hi, a_lo - a)
        rewards = [r + p for r in rewards]
    elif dom.penalty == "hinge":
        p = -abs(rel - a)
        rewards = [r + p for r in rewards]
    if dom.normalise:
        scale = [20.0, 20.0, 2.0, 1.0][: dom.q]
        rewards = [r / c for r, c in zip(rewards, scale, strict=True)]
    return s_next, rewards


def reference_step(
    dom, s: np.ndarray, a: np.ndarray, rng: np.random.Generator
) -> tuple[np.ndarray, np.ndarray]:
    """``Reservoir.step`` one element at a time, each inflow a scalar draw ``N(40, 10²)``."""
    n = s.shape[0]
    s_next = np.empty((n, 1))
    r = np.empty((n, dom.q))
    for i in range(n):
        eps = float(rng.normal(dom.inflow_mean, dom.inflow_std))
        s_next[i, 0], r[i] = reference_transition(dom, float(s[i, 0]), float(a[i, 0]), eps)
    return s_next, r


def reference_trajectories(
    dom, s0: np.ndarray, actions: np.ndarray, inflows: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """States ``(H + 1, n)`` and rewards ``(H, n, q)`` of ``n`` episodes under given releases
    ``actions[H, n]`` and inflows ``inflows[H, n]``, looping over episodes, then steps."""
    H, n = actions.shape
    states = np.empty((H + 1, n))
    rewards = np.empty((H, n, dom.q))
    for i in range(n):
        s = float(s0[i])
        states[0, i] = s
        for t in range(H):
            s, r = reference_transition(dom, s, float(actions[t, i]), float(inflows[t, i]))
            states[t + 1, i] = s
            rewards[t, i] = r
    return states, rewards
