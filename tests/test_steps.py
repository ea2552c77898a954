"""The step rules of ``mopg.steps`` against their formulas, on hand-computed values.

(``KL`` in a Fisher metric, ``½ ΔᵀFΔ = ε/2``, is tested in ``tests/test_natural.py``.)
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mopg.steps import KL, STEP_RULES, Adam, Fixed, Unit, step_rule

#: zero or of magnitude in [1e-3, 1e3] (below ~1e-154 a squared norm underflows to 0 and both
#: rules treat the direction as zero)
finite = st.one_of(st.just(0.0), st.floats(1e-3, 1e3), st.floats(-1e3, -1e-3))


def test_step_rule_builds_every_named_rule_and_refuses_others() -> None:
    kinds = {"fixed": Fixed, "unit": Unit, "kl": KL, "adam": Adam}
    assert set(STEP_RULES) == set(kinds)
    for name in STEP_RULES:
        assert type(step_rule(name)) is kinds[name]
    assert step_rule("adam", beta1=0.5, eps=1e-3) == Adam(beta1=0.5, beta2=0.999, eps=1e-3)
    with pytest.raises(ValueError, match=r"unknown step rule 'sgd'; expected one of fixed, unit"):
        step_rule("sgd")


def test_fixed_is_alpha_times_the_direction_and_keeps_the_state() -> None:
    g = np.array([[3.0, -4.0], [0.5, 0.0]])
    state = object()
    delta, new = Fixed().update(g, state, 0.25)
    np.testing.assert_array_equal(delta, [[0.75, -1.0], [0.125, 0.0]])
    assert new is state and Fixed().init(g) is None


def test_unit_steps_have_length_alpha_and_zero_directions_stay_zero() -> None:
    rule = Unit()
    delta, _ = rule.update(np.array([3.0, -4.0]), None, 0.5)  # ‖g‖ = 5
    np.testing.assert_allclose(delta, [0.3, -0.4], rtol=1e-15)
    np.testing.assert_array_equal(rule.update(np.zeros(3), None, 0.5)[0], np.zeros(3))
    batch = np.array([[3.0, -4.0], [0.0, 0.0], [0.0, 2.0]])
    delta, _ = rule.update(batch, None, 0.5)
    np.testing.assert_allclose(delta, [[0.3, -0.4], [0.0, 0.0], [0.0, 0.5]], rtol=1e-15)


def test_unit_keeps_the_two_documented_orders_of_operations_bit_for_bit() -> None:
    """One direction: ``(α g)/‖g‖``; a batch: ``α (g/‖g‖)`` row by row."""
    rng = np.random.default_rng(0)
    alpha = 0.1 * math.pi
    for g in rng.standard_normal((50, 7)):
        np.testing.assert_array_equal(
            Unit().update(g, None, alpha)[0], alpha * g / np.linalg.norm(g)
        )
    G = rng.standard_normal((50, 7))
    expected = alpha * (G / np.linalg.norm(G, axis=-1, keepdims=True))
    np.testing.assert_array_equal(Unit().update(G, None, alpha)[0], expected)


@given(
    g=st.lists(st.tuples(finite, finite, finite), min_size=1, max_size=5),
    alpha=st.floats(1e-3, 10.0),
)
@settings(max_examples=40, derandomize=True, deadline=None)
def test_unit_and_kl_fix_the_length_and_keep_the_direction(g, alpha: float) -> None:
    """Row by row: ``‖Δ‖ = α`` (Unit) and ``‖Δ‖ = √α`` (KL with ``F = I``), ``Δ`` a non-negative
    multiple of ``g``; a zero row gives a zero step."""
    G = np.array(g, dtype=float)
    n = np.linalg.norm(G, axis=1)
    for rule, length in ((Unit(), alpha), (KL(), math.sqrt(alpha))):
        delta, _ = rule.update(G, None, alpha)
        nonzero = n > 0
        np.testing.assert_allclose(np.linalg.norm(delta[nonzero], axis=1), length, rtol=1e-12)
        np.testing.assert_allclose(
            delta[nonzero], length * G[nonzero] / n[nonzero, None], rtol=1e-12, atol=1e-300
        )
        np.testing.assert_array_equal(delta[~nonzero], 0.0)


def test_kl_uses_the_given_metric_norm_and_accepts_a_single_direction() -> None:
    """``Δ = √(ε / norm2) g``: with ``norm2 = 4`` given for ``g = (3, 4)`` the scale is
    ``√(0.09/4) = 0.15`` whatever ``‖g‖``; a single direction ``g[d]`` works too."""
    g = np.array([[3.0, 4.0], [1.0, 0.0]])
    delta, state = KL().update(g, "s", 0.09, norm2=np.array([4.0, 0.0]))
    np.testing.assert_allclose(delta, [[0.45, 0.6], [0.0, 0.0]], rtol=1e-15)  # norm2 = 0: no step
    assert state == "s"
    single, _ = KL().update(np.array([3.0, 4.0]), None, 0.09)
    np.testing.assert_allclose(single, [0.18, 0.24], rtol=1e-15)  # √0.09/5 = 0.06


def test_adam_first_two_steps_by_hand() -> None:
    """``g1 = (2, −0.5)``, ``g2 = (−1, −0.5)``, ``β = (0.9, 0.999)``:

    step 1: ``m̂ = g1``, ``v̂ = g1²``, so ``Δ1 = α g1 / (|g1| + ε) ≈ α sign(g1)``;
    step 2: ``m = 0.9·0.1 g1 + 0.1 g2 = (0.08, −0.095)``, ``v = 0.999·0.001 g1² + 0.001 g2²
    = (0.004996, 0.00049975)``, ``m̂ = m / 0.19``, ``v̂ = v / 0.001999``.
    """
    rule = Adam()
    state = rule.init(np.zeros(2))
    m0, v0, k0 = state
    np.testing.assert_array_equal(m0, 0.0)
    np.testing.assert_array_equal(v0, 0.0)
    assert k0 == 0 and m0.shape == (2,)
    alpha = 0.01
    d1, state = rule.update(np.array([2.0, -0.5]), state, alpha)
    np.testing.assert_allclose(d1, alpha * np.array([2.0, -0.5]) / (np.array([2.0, 0.5]) + 1e-8),
                               rtol=1e-14)  # fmt: skip
    d2, state = rule.update(np.array([-1.0, -0.5]), state, alpha)
    m, v, k = state
    np.testing.assert_allclose(m, [0.08, -0.095], rtol=1e-13)
    np.testing.assert_allclose(v, [0.004996, 0.00049975], rtol=1e-13)
    assert k == 2
    m_hat = np.array([0.08, -0.095]) / 0.19
    v_hat = np.array([0.004996, 0.00049975]) / 0.001999
    np.testing.assert_allclose(d2, alpha * m_hat / (np.sqrt(v_hat) + 1e-8), rtol=1e-12)
    np.testing.assert_allclose(d2, alpha * np.array([0.26633, -1.0]), rtol=1e-4)


def test_adam_update_is_pure_so_a_rejected_trial_just_drops_its_state() -> None:
    rule = Adam(beta1=0.8, beta2=0.99)
    _, state = rule.update(np.array([1.0, -2.0, 0.5]), rule.init(np.zeros(3)), 0.1)
    snapshot = [np.copy(x) for x in state[:2]]
    trial, trial_state = rule.update(np.array([5.0, 5.0, 5.0]), state, 0.1)  # rejected
    for before, after in zip(snapshot, state[:2], strict=True):
        np.testing.assert_array_equal(before, after)  # the old state is untouched
    assert trial_state[2] == state[2] + 1
    again, _ = rule.update(np.array([5.0, 5.0, 5.0]), state, 0.1)
    np.testing.assert_array_equal(again, trial)  # the same state, the same step


def test_adam_is_invariant_to_the_scale_of_the_gradients_and_acts_per_coordinate() -> None:
    """With ``ε → 0`` Adam's steps do not change when every gradient is multiplied by ``c > 0``;
    a batch ``g[P, d]`` is the rows run separately."""
    rng = np.random.default_rng(1)
    gs = rng.standard_normal((6, 3, 4))
    rule = Adam(eps=0.0)

    def run(scale: float, rows: slice) -> np.ndarray:
        state = rule.init(np.zeros((3, 4))[rows])
        steps = []
        for g in gs:
            d, state = rule.update(scale * g[rows], state, 0.05)
            steps.append(d)
        return np.array(steps)

    np.testing.assert_allclose(run(1e3, slice(None)), run(1.0, slice(None)), rtol=1e-12)
    whole = run(1.0, slice(None))
    for p in range(3):
        np.testing.assert_array_equal(run(1.0, slice(p, p + 1))[:, 0], whole[:, p])
