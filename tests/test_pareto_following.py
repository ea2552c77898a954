"""PFA (``mopg.algorithms.pareto_following``) on concave quadratics with a known Pareto set.

With identity curvatures the Pareto set of ``J_i = −‖θ − c_i‖²`` is the convex hull of the
centres, and the min-norm Pareto direction at ``θ`` has norm ``2 dist(θ, hull)``; the move (1)
``θ + α ∇J_2`` from a point of the segment ``[c1, c2]`` stays on it and covers a fraction ``2α``
of what is left to ``c2``, so the whole walk is known in closed form. Unequal curvatures bend the
Pareto set into the curve ``θ*(λ)`` (``tests/_toy.py``), which the correction has to find.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from _toy import Quadratics, distance_to_pareto_curve, distance_to_segment, project_to_simplex
from mopg.algorithms.pareto_following import Geometry, correct, pareto_following
from mopg.oracles import Tally
from mopg.simplex import simplex_grid

C2 = np.array([[1.0, 0.0], [0.0, 1.0]])
THETA0 = np.array([-1.0, -1.0])
KW = {"alpha_opt": 0.2, "alpha": 0.1, "alpha_corr": 0.2, "tol_opt": 1e-3, "tol_corr": 1e-6}
#: curvatures that bend the Pareto set of the two centres into a curve
BENT = np.array([np.diag([1.0, 4.0]), np.diag([4.0, 1.0])])


def test_points_are_kept_in_frozen_coordinates() -> None:
    """``archive_coordinates = (freeze, thaw)``: every point is frozen when found and thawed at
    the end; the walk itself (its estimates, its points' returns) is unchanged."""
    plain = pareto_following(Quadratics(C2), THETA0, **KW)
    frozen: list[np.ndarray] = []
    coords = (lambda t: frozen.append(t.copy()) or 2.0 * t, lambda t: t / 2.0 + 0.5)
    moved = pareto_following(Quadratics(C2), THETA0, archive_coordinates=coords, **KW)
    np.testing.assert_array_equal(moved.J, plain.J)
    np.testing.assert_allclose(moved.theta, plain.theta + 0.5)
    np.testing.assert_array_equal(np.concatenate(frozen), plain.theta)


def test_the_walk_along_a_segment_front_is_the_closed_form_one() -> None:
    """From ``c1`` the k-th point is ``c1 + (1 − 0.8^k)(c2 − c1)`` (``α = 0.1``), every point lies
    on the segment within ``tol_corr/2``, and the walk ends at the first point optimal for
    ``J_2`` (``2‖θ − c2‖ < tol_opt``): ``1 + ⌈log(tol_opt / 2√2) / log 0.8⌉`` points."""
    oracle = Quadratics(C2)
    res = pareto_following(oracle, THETA0, **KW)
    assert res.iterations == sum(oracle.calls)  # PFA keeps the estimates of its points
    K = math.ceil(math.log(KW["tol_opt"] / (2.0 * math.sqrt(2.0))) / math.log(0.8))
    assert res.n_solutions == 1 + K
    np.testing.assert_allclose(res.theta[:, 1], 1.0 - 0.8 ** np.arange(K + 1), atol=2e-4)
    assert distance_to_segment(res.theta, C2[0], C2[1]).max() < KW["tol_corr"] / 2
    grad2 = 2.0 * np.linalg.norm(res.theta - C2[1], axis=1)
    assert grad2[-1] < KW["tol_opt"] <= grad2[-2]
    # the points are ordered along the front: mutually non-dominated
    assert np.all(np.diff(res.J[:, 0]) < 0) and np.all(np.diff(res.J[:, 1]) > 0)
    np.testing.assert_allclose(res.J, oracle(res.theta, order=0).J, rtol=1e-12, atol=1e-15)
    assert res.algorithm == "pfa" and res.samples == 0
    assert [(h["expanded"], h["kept"]) for h in res.history] == [(1, 1)] * K


@pytest.mark.parametrize("first", [0, 1, 2])
def test_phase_one_reaches_the_optimum_of_objective_first(first: int) -> None:
    """``first`` is the objective of phase 1 (``‖∇J_first‖ = 2‖θ − c_first‖ < tol_opt`` at its
    end, the first point); ``J`` is returned in the oracle's order, and every point lies on the
    simplex spanned by the three centres."""
    oracle = Quadratics(np.eye(3))
    res = pareto_following(oracle, -np.ones(3), max_points=40, first=first, **KW)
    assert res.n_solutions == 40
    assert np.linalg.norm(res.theta[0] - np.eye(3)[first]) < KW["tol_opt"] / 2
    assert int(np.argmax(res.J[0])) == first and res.J[0, first] > -(KW["tol_opt"] ** 2)
    np.testing.assert_allclose(res.J, oracle(res.theta, order=0).J, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(project_to_simplex(res.theta), res.theta, atol=KW["tol_corr"])


@pytest.mark.parametrize("first", [-1, 2])
def test_first_outside_the_objectives_is_refused(first: int) -> None:
    oracle = Quadratics(C2)
    with pytest.raises(ValueError, match="first must be an objective index"):
        pareto_following(oracle, THETA0, first=first, **KW)
    assert oracle.calls == []


def test_unit_step_spaces_the_points_evenly_in_parameter_space() -> None:
    res = pareto_following(Quadratics(C2), THETA0, unit_step=True, **KW)
    gaps = np.linalg.norm(np.diff(res.theta, axis=0), axis=1)
    np.testing.assert_allclose(gaps[:-1], KW["alpha"], rtol=1e-6)
    assert gaps[-1] <= KW["alpha"] and res.n_solutions == math.ceil(math.sqrt(2.0) / 0.1) + 1
    assert distance_to_segment(res.theta, C2[0], C2[1]).max() < KW["tol_corr"] / 2


def test_the_correction_brings_every_point_back_to_a_curved_front() -> None:
    """Unequal curvatures: the move (1) leaves the curve ``θ*(λ)``; the corrected points are
    within ``tol_corr`` of it (and far from it without correction), ordered along it from ``c1``
    to ``c2``."""
    oracle = Quadratics(C2, BENT)
    kw = {**KW, "alpha_opt": 0.1, "alpha": 0.05, "alpha_corr": 0.05, "tol_corr": 1e-5}
    res = pareto_following(oracle, THETA0, max_corr_iter=1000, **kw)
    assert distance_to_pareto_curve(oracle, res.theta).max() < kw["tol_corr"]
    assert np.all(np.diff(res.J[:, 0]) < 0) and np.all(np.diff(res.J[:, 1]) > 0)
    assert np.linalg.norm(res.theta[0] - C2[0]) < 1e-3
    assert np.linalg.norm(res.theta[-1] - C2[1]) < 1e-3
    raw = pareto_following(oracle, THETA0, max_corr_iter=0, max_points=10, **kw)
    assert distance_to_pareto_curve(oracle, raw.theta[1:]).min() > 100 * kw["tol_corr"]


def test_require_improvement_ends_a_worse_branch_and_max_points_caps_the_rest() -> None:
    """``α = 1.5`` overshoots ``c2`` by twice the distance and, uncorrected, lowers ``J_2``: the
    branch ends at once; without the check it goes on until ``max_points``."""
    kw = {**KW, "alpha": 1.5}
    ended = pareto_following(Quadratics(C2), THETA0, max_corr_iter=0, **kw)
    assert ended.n_solutions == 1 and ended.history[0]["kept"] == 0
    on = pareto_following(
        Quadratics(C2), THETA0, max_corr_iter=0, require_improvement=False, max_points=4, **kw
    )
    assert on.n_solutions == 4 and np.all(np.diff(on.J[:, 1]) < 0)
    np.testing.assert_array_equal(on.theta[0], ended.theta[0])


def test_max_points_keeps_the_first_points_of_the_walk() -> None:
    full = pareto_following(Quadratics(C2), THETA0, **KW)
    cut = pareto_following(Quadratics(C2), THETA0, max_points=5, **KW)
    assert cut.n_solutions == 5
    np.testing.assert_array_equal(cut.theta, full.theta[:5])


@pytest.mark.parametrize("every", [False, True])
def test_widen_maps_the_end_of_phase_one_and_with_widen_every_each_childs_start(
    every: bool,
) -> None:
    """A shift ``(0.2, 0.4)`` off the segment: the correction takes the widened end of phase 1 to
    its foot ``(0.9, 0.1)``; ``widen_every`` shifts every child's start too (one call per
    generation), and the correction still ends every point on the front."""
    calls: list[np.ndarray] = []

    def widen(theta: np.ndarray) -> np.ndarray:
        calls.append(theta.copy())
        return theta + np.array([0.2, 0.4])

    res = pareto_following(Quadratics(C2), THETA0, widen=widen, widen_every=every, **KW)
    assert np.linalg.norm(calls[0] - C2[0]) < KW["tol_opt"] / 2  # the end of phase 1
    np.testing.assert_allclose(res.theta[0], [0.9, 0.1], atol=1e-3)
    assert distance_to_segment(res.theta, C2[0], C2[1]).max() < KW["tol_corr"] / 2
    assert len(calls) == (1 + len(res.history) if every else 1)
    if every:  # y ← y + 0.2 (1 − y) + 0.1: the shift moves each child 0.1 further along
        y = res.theta[:, 1]
        np.testing.assert_allclose(y[1:-1], y[:-2] + 0.2 * (1.0 - y[:-2]) + 0.1, atol=1e-6)
        np.testing.assert_allclose(res.theta[-1], C2[1], atol=1e-6)  # the last shift overshoots


@pytest.mark.parametrize("first", [0, 1, 2])
def test_weighted_correction_visits_each_grid_weight_once_at_its_weighted_optimum(
    first: int,
) -> None:
    """Three objectives of curvatures ``1, 2, 4``: ``divisions = 3`` visits the 10 weights of
    ``simplex_grid(3, 3)`` once each, phase 1 at ``e_first``, and every point (boundary weights
    included) is the maximiser of its weighted objective."""
    oracle = Quadratics.scaled(np.eye(3), [1.0, 2.0, 4.0])
    kw = {**KW, "alpha_opt": 0.1, "alpha_corr": 0.1, "tol_opt": 1e-8, "tol_corr": 1e-8}
    res = pareto_following(oracle, -np.ones(3), divisions=3, first=first, max_corr_iter=1000,
                           require_improvement=False, **kw)  # fmt: skip
    lam = res.extra["lam"]
    grid = simplex_grid(3, 3)
    assert len(lam) == len(grid)
    np.testing.assert_allclose(
        lam[np.lexsort(lam.T[::-1])], grid[np.lexsort(grid.T[::-1])], atol=1e-12
    )
    np.testing.assert_array_equal(lam[0], np.eye(3)[first])
    np.testing.assert_allclose(res.theta, oracle.optimum(lam), atol=1e-8)


def test_weights_map_the_grid_weights_to_the_weights_learned() -> None:
    oracle = Quadratics.scaled(np.eye(3), [1.0, 2.0, 4.0])
    factor = np.array([1.0, 3.0, 0.5])

    def weights(w: np.ndarray) -> np.ndarray:
        out = w * factor
        return out / out.sum(axis=1, keepdims=True)

    kw = {**KW, "alpha_opt": 0.1, "alpha_corr": 0.1, "tol_opt": 1e-8, "tol_corr": 1e-8}
    res = pareto_following(oracle, -np.ones(3), divisions=2, weights=weights, max_corr_iter=1000,
                           require_improvement=False, **kw)  # fmt: skip
    lam = res.extra["lam"]  # the grid weights, not the mapped ones
    assert len(lam) == 6 and set(np.round(lam * 2).ravel().tolist()) <= {0.0, 1.0, 2.0}
    np.testing.assert_allclose(res.theta, oracle.optimum(weights(lam)), atol=1e-8)


def test_natural_geometry_finds_the_same_front_and_the_argument_overrides_unit_gradients() -> None:
    """A constant Fisher ``diag(1, 4)`` changes the path, not the Pareto set (the tests are on
    norms in the metric: ``dist ≤ tol · √λ_max(F) / 2``). ``geometry.unit_gradients`` is replaced
    by the argument ``unit_gradients``."""
    F = np.diag([1.0, 4.0])
    kw = {**KW, "alpha_opt": 0.4, "alpha_corr": 0.4}
    res = pareto_following(Quadratics(C2, fisher=F), THETA0, geometry=Geometry(natural=True), **kw)
    assert np.linalg.norm(res.theta[0] - C2[0]) < KW["tol_opt"]
    assert distance_to_segment(res.theta, C2[0], C2[1]).max() < KW["tol_corr"]
    with pytest.raises(ValueError, match="Fisher information"):
        pareto_following(Quadratics(C2), THETA0, geometry=Geometry(natural=True), **kw)
    kw = {**KW, "max_opt_iter": 50}
    plain = pareto_following(Quadratics(C2), THETA0, **kw)
    ignored = pareto_following(Quadratics(C2), THETA0, geometry=Geometry(unit_gradients=True),
                               **kw)  # fmt: skip
    np.testing.assert_array_equal(ignored.theta, plain.theta)
    unit = pareto_following(Quadratics(C2), THETA0, unit_gradients=True, **kw)
    assert unit.iterations != plain.iterations


def test_correct_returns_the_estimates_of_its_final_points_and_counts_its_evaluations() -> None:
    """``Γ`` alone, from points off the curved front: each row ends within ``tol_corr`` of the
    front (or after ``max_corr_iter`` steps), with ``J`` and ``H`` of its final θ (no second
    evaluation), and the tally counts one iteration per θ evaluated."""
    oracle = Quadratics(C2, BENT)
    start = np.array([[0.5, 0.9], [0.2, 0.1], [1.2, -0.3]])
    for max_corr_iter, close in ((1000, True), (3, False)):
        tally = Tally()
        oracle.calls.clear()
        pts = correct(oracle, start, alpha_corr=0.05, tol_corr=1e-6, max_corr_iter=max_corr_iter,
                      geometry=Geometry(), rng=None, tally=tally)  # fmt: skip
        est = oracle(pts.theta)
        np.testing.assert_array_equal(pts.J, est.J)
        np.testing.assert_array_equal(pts.H, est.DJ)
        assert tally.iterations == sum(oracle.calls[:-1]) and pts.chol is None
        assert (distance_to_pareto_curve(oracle, pts.theta).max() < 1e-6) == close
        np.testing.assert_array_equal(start, np.array([[0.5, 0.9], [0.2, 0.1], [1.2, -0.3]]))
    assert tally.iterations == 4 * len(start)  # three steps, then the last evaluation
