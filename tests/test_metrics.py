"""Tests of mopg.metrics (docs/methods.md §12) against hand-computed values and slow twins."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from mopg import metrics
from mopg.metrics import hypervolume, igd, loss, nondominated, nondominated_mask

try:  # tests/ is a rootless directory today; keep working if it becomes a package
    from _reference import (
        slow_hypervolume,
        slow_hypervolume_inclusion_exclusion,
        slow_igd,
        slow_loss,
        slow_nondominated_mask,
    )
except ImportError:  # pragma: no cover
    from tests._reference import (
        slow_hypervolume,
        slow_hypervolume_inclusion_exclusion,
        slow_igd,
        slow_loss,
        slow_nondominated_mask,
    )

# Deterministic, bounded property tests; no example database is written to the tree.
PROPS = settings(
    derandomize=True,
    database=None,
    max_examples=40,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow],
)

# Mix of a coarse integer grid (ties, duplicates, dominated copies) and arbitrary floats.
_ELEMENTS = st.one_of(
    st.integers(-6, 0).map(float),
    st.floats(-10.0, 0.0, allow_nan=False, allow_infinity=False),
)


@st.composite
def fronts(draw, *, q=None, min_n=1, max_n=12, elements=_ELEMENTS):
    qq = draw(st.integers(2, 4)) if q is None else q
    n = draw(st.integers(min_n, max_n))
    return draw(arrays(np.float64, (n, qq), elements=elements))


def _with_positive_span(F):
    """Make every objective of ``F`` have a positive range (keeps the loss normaliser > 0)."""
    F = np.array(F, dtype=float)
    for k in np.flatnonzero(np.ptp(F, axis=0) == 0):
        F[0, k] -= 1.0
    return F


def _simplex_weights(q, n_w, seed, *, vertices=True):
    rng = np.random.default_rng(seed)
    W = rng.dirichlet(np.ones(q), size=n_w)
    if vertices:
        W = np.vstack([W, np.eye(q)])
    return W


# ------------------------------------------------------------------------------------------
# nondominated
# ------------------------------------------------------------------------------------------
def test_nondominated_hand_example_duplicates_keep_first():
    J = np.array([[1.0, 1.0], [0.0, 2.0], [1.0, 1.0], [0.0, 0.0], [0.0, 2.0], [-1.0, 2.0]])
    expected = np.array([True, True, False, False, False, False])
    np.testing.assert_array_equal(nondominated_mask(J), expected)
    np.testing.assert_array_equal(nondominated(J), J[expected])


def test_nondominated_empty_and_single():
    assert nondominated_mask(np.zeros((0, 3))).shape == (0,)
    np.testing.assert_array_equal(nondominated_mask([[-1.0, -2.0]]), [True])


@PROPS
@given(
    fronts(max_n=15, elements=st.integers(-3, 0).map(float))
    | fronts(q=1, max_n=6)
    | fronts(max_n=15)
)
def test_nondominated_mask_matches_slow(J):
    mask = nondominated_mask(J)
    assert mask.dtype == bool
    np.testing.assert_array_equal(mask, slow_nondominated_mask(J))
    np.testing.assert_array_equal(nondominated(J), J[mask])


# ------------------------------------------------------------------------------------------
# loss
# ------------------------------------------------------------------------------------------
@PROPS
@given(fronts(min_n=2), st.integers(1, 40), st.integers(0, 2**32 - 1))
def test_loss_of_reference_against_itself_is_zero(F, n_w, seed):
    F = _with_positive_span(F)
    W = _simplex_weights(F.shape[1], n_w, seed)
    assert abs(loss(F, F, W)) <= 1e-12


@PROPS
@given(
    st.integers(2, 4).flatmap(
        lambda q: st.tuples(fronts(q=q), fronts(q=q, min_n=2), st.integers(1, 30))
    ),
    st.integers(0, 2**32 - 1),
)
def test_loss_matches_slow(fronts_and_nw, seed):
    F_hat, F_star, n_w = fronts_and_nw
    F_star = _with_positive_span(F_star)
    W = _simplex_weights(F_star.shape[1], n_w, seed)
    assert loss(F_hat, F_star, W) == pytest.approx(slow_loss(F_hat, F_star, W), rel=1e-9, abs=1e-12)


def test_loss_hand_example_negative_when_approximation_beats_reference():
    F_star = np.array([[0.0, -1.0], [-1.0, 0.0]])  # span (1, 1)
    W = np.array([[1.0, 0.0], [0.0, 1.0], [0.5, 0.5]])
    better = np.array([[0.0, 0.0]])  # ties on the vertices, beats the knee by 0.5
    assert loss(better, F_star, W) == pytest.approx(-1.0 / 6.0, abs=1e-15)
    worse = np.array([[-1.0, -1.0]])  # (1 + 1 + 0.5) / 3
    assert loss(worse, F_star, W) == pytest.approx(2.5 / 3.0, abs=1e-15)


def test_loss_hand_example_unequal_spans():
    F_star = np.array([[0.0, -10.0], [-2.0, 0.0]])  # span (2, 10)
    F_hat = np.array([[-1.0, -10.0]])
    W = np.array([[1.0, 0.0], [0.5, 0.5]])
    # w=(1,0): (0 - (-1)) / 2 = 0.5 ; w=(.5,.5): (-1 - (-5.5)) / 6 = 0.75
    assert loss(F_hat, F_star, W) == pytest.approx((0.5 + 0.75) / 2, abs=1e-15)


def test_loss_chunking_gives_same_result(monkeypatch):
    rng = np.random.default_rng(7)
    F_star = -rng.random((30, 3))
    F_hat = -rng.random((25, 3))
    W = rng.dirichlet(np.ones(3), size=500)
    full = loss(F_hat, F_star, W)
    monkeypatch.setattr(metrics, "_LOSS_BLOCK_ENTRIES", 70)  # chunks of 2 weight rows
    assert loss(F_hat, F_star, W) == pytest.approx(full, rel=1e-12)
    assert full == pytest.approx(slow_loss(F_hat, F_star, W), rel=1e-9)


# ------------------------------------------------------------------------------------------
# dominated points change nothing
# ------------------------------------------------------------------------------------------
@PROPS
@given(
    st.integers(2, 3).flatmap(
        lambda q: st.tuples(
            fronts(q=q),
            fronts(q=q, min_n=2),
            st.integers(0, 100),
            arrays(np.float64, (q,), elements=st.sampled_from([0.0, 0.5, 1.0, 3.0])),
        )
    ),
    st.integers(0, 2**32 - 1),
)
def test_adding_dominated_point_changes_neither_loss_nor_hypervolume(data, seed):
    F_hat, F_star, i, delta = data
    F_star = _with_positive_span(F_star)
    q = F_hat.shape[1]
    W = _simplex_weights(q, 20, seed)
    extra = F_hat[i % F_hat.shape[0]] - delta  # weakly dominated (delta may be 0: duplicate)
    F_plus = np.vstack([F_hat, extra])
    assert loss(F_plus, F_star, W) == pytest.approx(loss(F_hat, F_star, W), rel=1e-12, abs=1e-12)
    box = {"utopia": np.zeros(q) - 1.0, "antiutopia": np.full(q, -8.0)}
    assert hypervolume(F_plus, **box) == pytest.approx(
        hypervolume(F_hat, **box), rel=1e-12, abs=1e-15
    )


# ------------------------------------------------------------------------------------------
# hypervolume
# ------------------------------------------------------------------------------------------
def test_hypervolume_hand_values():
    u2, au2 = np.array([0.0, 0.0]), np.array([-10.0, -10.0])
    assert hypervolume([[0.0, 0.0]], utopia=u2, antiutopia=au2) == pytest.approx(1.0)
    assert hypervolume([[-10.0, -10.0]], utopia=u2, antiutopia=au2) == 0.0
    assert hypervolume([[5.0, 3.0]], utopia=u2, antiutopia=au2) == pytest.approx(1.0)  # clipped
    assert hypervolume([[-20.0, 0.0]], utopia=u2, antiutopia=au2) == 0.0  # beyond antiutopia
    assert hypervolume(np.zeros((0, 2)), utopia=u2, antiutopia=au2) == 0.0
    # normalised (0.5, 0.8) and (0.8, 0.4): 0.5*0.8 + (0.8-0.5)*0.4 = 0.52
    two = [[-5.0, -2.0], [-2.0, -6.0]]
    assert hypervolume(two, utopia=u2, antiutopia=au2) == pytest.approx(0.52, rel=1e-12)
    # LQG 2-obj box (docs/methods.md §1): utopia −150, antiutopia −310; (−230, −190) -> (0.5, 0.75)
    lqg = {"utopia": [-150.0, -150.0], "antiutopia": [-310.0, -310.0]}
    assert hypervolume([[-230.0, -190.0]], **lqg) == pytest.approx(0.375, rel=1e-12)
    # 3-D: single point at the box centre -> 1/8; utopia -> 1
    u3, au3 = np.zeros(3), np.full(3, -10.0)
    assert hypervolume([[-5.0, -5.0, -5.0]], utopia=u3, antiutopia=au3) == pytest.approx(0.125)
    assert hypervolume([[0.0, 0.0, 0.0]], utopia=u3, antiutopia=au3) == pytest.approx(1.0)


_BOX_ELEMENTS = st.one_of(
    st.integers(-12, 1).map(float),  # grid incl. points beyond both ends of the box
    st.floats(-12.0, 1.0, allow_nan=False, allow_infinity=False),
)


@PROPS
@given(fronts(q=2, min_n=0, max_n=20, elements=_BOX_ELEMENTS))
def test_hypervolume_matches_slow_2d(F):
    box = {"utopia": np.array([0.0, -1.0]), "antiutopia": np.array([-10.0, -11.0])}
    assert hypervolume(F, **box) == pytest.approx(slow_hypervolume(F, **box), rel=1e-9, abs=1e-15)


@PROPS
@given(fronts(q=3, min_n=0, max_n=10, elements=_BOX_ELEMENTS))
def test_hypervolume_matches_slow_3d(F):
    box = {"utopia": np.array([0.0, -1.0, 0.5]), "antiutopia": np.array([-10.0, -11.0, -9.0])}
    assert hypervolume(F, **box) == pytest.approx(slow_hypervolume(F, **box), rel=1e-9, abs=1e-15)


@PROPS
@given(st.integers(2, 3).flatmap(lambda q: fronts(q=q, min_n=1, max_n=7, elements=_BOX_ELEMENTS)))
def test_slow_hypervolume_twins_agree(F):
    q = F.shape[1]
    box = {"utopia": np.zeros(q), "antiutopia": np.full(q, -10.0)}
    assert slow_hypervolume(F, **box) == pytest.approx(
        slow_hypervolume_inclusion_exclusion(F, **box), rel=1e-9, abs=1e-12
    )


# ------------------------------------------------------------------------------------------
# igd
# ------------------------------------------------------------------------------------------
def test_igd_hand_example_mean_over_reference_points():
    front = np.array([[0.0, 0.0]])
    ref = np.array([[3.0, 4.0], [0.0, 1.0]])
    assert igd(front, ref) == pytest.approx(3.0)  # (5 + 1) / 2: averaged over the reference
    assert igd(ref, front) == pytest.approx(1.0)  # swapped roles
    assert igd(ref, ref) == 0.0


@PROPS
@given(st.integers(2, 4).flatmap(lambda q: st.tuples(fronts(q=q), fronts(q=q))))
def test_igd_matches_slow(pair):
    F, R = pair
    assert igd(F, R) == pytest.approx(slow_igd(F, R), rel=1e-9, abs=1e-12)


# ------------------------------------------------------------------------------------------
# input validation
# ------------------------------------------------------------------------------------------
_F = np.array([[0.0, -1.0], [-1.0, 0.0]])
_W = np.array([[0.5, 0.5]])
_BOX = {"utopia": [0.0, 0.0], "antiutopia": [-2.0, -2.0]}


@pytest.mark.parametrize(
    ("call", "match"),
    [
        (lambda: nondominated_mask([1.0, 2.0]), "2-D"),
        (lambda: nondominated_mask(np.zeros((2, 2, 2))), "2-D"),
        (lambda: nondominated([[0.0, np.nan]]), "non-finite"),
        (lambda: loss(_F[:, :1], _F, _W), "q="),
        (lambda: loss(np.zeros((0, 2)), _F, _W), "at least one point"),
        (lambda: loss(_F, [[np.inf, 0.0]], _W), "non-finite"),
        (lambda: loss(_F, _F, [[0.5, 0.4]]), "sum to 1"),
        (lambda: loss(_F, _F, [[1.5, -0.5]]), "non-negative"),
        (lambda: loss(_F, _F, [[0.5, 0.5, 0.0]]), "columns"),
        (lambda: loss(_F, _F, [0.5, 0.5]), "2-D"),
        (lambda: loss(_F, _F, [[np.nan, 0.5]]), "non-finite"),
        (lambda: loss(_F, [[0.0, 0.0]], _W), "normaliser"),
        (lambda: hypervolume(_F[0], **_BOX), "2-D"),
        (lambda: hypervolume([[np.nan, 0.0]], **_BOX), "non-finite"),
        (lambda: hypervolume(_F, utopia=[0.0, 0.0, 0.0], antiutopia=[-2.0, -2.0]), "shape"),
        (lambda: hypervolume(_F, utopia=[0.0, np.nan], antiutopia=[-2.0, -2.0]), "non-finite"),
        (lambda: hypervolume(_F, utopia=[-2.0, 0.0], antiutopia=[-2.0, -2.0]), "strictly"),
        (lambda: igd(_F, _F[:, :1]), "q="),
        (lambda: igd(_F, np.zeros((0, 2))), "at least one point"),
        (lambda: igd([["a", "b"]], _F), "numeric"),
    ],
)
def test_bad_input_raises_value_error(call, match):
    with pytest.raises(ValueError, match=match) as excinfo:
        call()
    assert "\n" not in str(excinfo.value)
