"""RA (``mopg.algorithms.radial``) on concave quadratics, where every chain's path is known in
closed form.

With ``J_i = −a_i ‖θ − c_i‖²`` the chain of ``λ`` follows ``S(λ, θ) = −2 s (θ − θ*)``,
``s = Σ λ_i a_i`` and ``θ* = Σ λ_i a_i c_i / s`` the weighted-sum optimum: a fixed step ``α``
gives ``θ_k = θ* + r^k (θ0 − θ*)`` with ``r = 1 − 2αs``, a straight line that meets the Pareto set
(the segment, or the simplex, spanned by the centres) only at ``θ*``. The min-norm Pareto
direction at ``θ`` is ``−2 (θ − proj(θ))`` for identity curvatures, so its norm is twice the
distance to the Pareto set, and the number of steps every stopping rule takes is known.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from _toy import Quadratics, project_to_simplex
from mopg.algorithms.radial import radial
from mopg.simplex import simplex_grid
from mopg.steps import KL, Unit

C2 = np.array([[1.0, 0.0], [0.0, 1.0]])
LAM2 = np.array([[1.0, 0.0], [0.75, 0.25], [0.5, 0.5], [0.25, 0.75], [0.0, 1.0]])
THETA0 = np.array([-1.0, -1.0])


def _iterates(theta0: np.ndarray, star: np.ndarray, r: float, n: int) -> np.ndarray:
    """``θ_1 … θ_n`` of the fixed-step chain, ``θ_k = θ* + r^k (θ0 − θ*)``."""
    k = np.arange(1, n + 1)[:, None]
    return star + r**k * (theta0 - star)


def test_each_chain_ends_at_its_weighted_optimum_after_the_predicted_number_of_steps() -> None:
    """Identity curvatures: ``‖d_Pareto(θ_k)‖ = 2 dist(θ_k, segment) = 3√2 · 0.6^k`` for every
    ``λ`` from ``θ0 = (−1, −1)`` with ``α = 0.2``, so all chains stop after the first ``k`` with
    ``3√2 · 0.6^k < tol``, at ``θ* = λ`` (the λ-weighted mean of the centres)."""
    oracle = Quadratics(C2)
    tol = 1e-6
    res = radial(oracle, THETA0, LAM2, alpha=0.2, tol=tol)
    k = math.ceil(math.log(tol / (3.0 * math.sqrt(2.0))) / math.log(0.6))
    np.testing.assert_array_equal(res.extra["steps"], np.full(len(LAM2), k))
    assert res.extra["converged"].all()
    np.testing.assert_allclose(res.theta, LAM2, atol=tol)
    # every chain is evaluated once per step and once more where it stops
    assert res.iterations == len(LAM2) * (k + 1) == sum(oracle.calls[:-1])
    assert oracle.calls[-1] == len(LAM2)  # the final order-0 evaluation of the solutions
    assert res.samples == 0 and res.algorithm == "ra"
    assert len(res.history) == k + 1 and all(h["active"] == len(LAM2) for h in res.history)
    np.testing.assert_array_equal(res.J, oracle(res.theta, order=0).J)
    np.testing.assert_array_equal(res.extra["lam"], LAM2)


@pytest.mark.parametrize("stop_on", ["pareto", "direction"])
def test_unequal_curvatures_end_at_the_weighted_sum_optimum_not_the_weighted_mean(
    stop_on: str,
) -> None:
    """``a = (1, 4)``: chain ``λ`` maximises ``λ1 J1 + λ2 J2`` at ``(λ1 c1 + 4 λ2 c2)/(λ1 + 4λ2)``
    (``(0.2, 0.8)`` for equal weights), whichever stopping test ends it."""
    oracle = Quadratics.scaled(C2, [1.0, 4.0])
    star = oracle.optimum(LAM2)
    np.testing.assert_allclose(star[2], [0.2, 0.8], rtol=1e-12)
    res = radial(oracle, THETA0, LAM2, alpha=0.1, tol=1e-6, stop_on=stop_on)
    assert res.extra["converged"].all()
    np.testing.assert_allclose(res.theta, star, atol=1e-6)
    # the contraction r = 1 − 2αs is faster for the chains that weigh the steeper objective
    assert np.all(np.diff(res.extra["steps"]) < 0)


def test_three_objectives_reach_the_simplex_at_their_preference() -> None:
    """Centres ``e_1, e_2, e_3``: ``θ*(λ) = λ`` and the Pareto set is the probability simplex;
    ``‖d_Pareto‖ = 2 · dist = (8/√3) · 0.6^k`` from ``θ0 = −1``, for every ``λ`` of the grid
    (vertices, edges and interior)."""
    oracle = Quadratics(np.eye(3))
    lam = simplex_grid(3, 3)
    tol = 1e-6
    res = radial(oracle, -np.ones(3), lam, alpha=0.2, tol=tol)
    k = math.ceil(math.log(tol * math.sqrt(3.0) / 8.0) / math.log(0.6))
    np.testing.assert_array_equal(res.extra["steps"], np.full(len(lam), k))
    np.testing.assert_allclose(res.theta, lam, atol=tol)
    np.testing.assert_allclose(project_to_simplex(res.theta), res.theta, atol=tol)


def test_max_iter_cuts_every_chain_at_the_closed_form_iterate() -> None:
    oracle = Quadratics(C2)
    res = radial(oracle, THETA0, LAM2, alpha=0.2, tol=1e-6, max_iter=3)
    np.testing.assert_array_equal(res.extra["steps"], np.full(len(LAM2), 3))
    assert not res.extra["converged"].any()
    assert res.iterations == 3 * len(LAM2) and len(res.history) == 3
    expected = np.array([_iterates(THETA0, s, 0.6, 3)[-1] for s in LAM2])
    np.testing.assert_allclose(res.theta, expected, rtol=1e-12, atol=1e-15)


def test_step_tol_stops_each_chain_before_its_first_short_step() -> None:
    """``tol = 0`` (the Pareto test never passes): chain ``λ`` stops at the first ``k`` with
    ``‖Δ_k‖ = 2αs · |r|^k ‖θ0 − θ*‖ < step_tol`` and does not take that step."""
    oracle = Quadratics.scaled(C2, [1.0, 4.0])
    alpha, step_tol = 0.1, 1e-3
    star = oracle.optimum(LAM2)
    s = LAM2 @ np.array([1.0, 4.0])
    r = 1.0 - 2.0 * alpha * s
    D = np.linalg.norm(THETA0 - star, axis=1)
    expected = np.ceil(np.log(step_tol / (2.0 * alpha * s * D)) / np.log(np.abs(r))).astype(int)
    res = radial(oracle, THETA0, LAM2, alpha=alpha, tol=0.0, step_tol=step_tol)
    np.testing.assert_array_equal(res.extra["steps"], expected)
    assert len(set(expected.tolist())) == len(LAM2)  # the chains really stop at different times
    assert res.extra["converged"].all()
    for i in range(len(LAM2)):
        last = _iterates(THETA0, star[i], r[i], expected[i])[-1]
        np.testing.assert_allclose(res.theta[i], last, rtol=1e-10, atol=1e-12)


def test_average_returns_the_bias_corrected_exponential_average_of_each_chains_iterates() -> None:
    """``θ̄ = Σ_{t=1..n} (1 − β) β^(n−t) θ_t / (1 − β^n)`` with ``n`` the chain's own number of
    steps (they differ here), and a chain that never moved returns ``θ0``."""
    oracle = Quadratics.scaled(C2, [1.0, 4.0])
    alpha, beta = 0.1, 0.6
    star = oracle.optimum(LAM2)
    r = 1.0 - 2.0 * alpha * (LAM2 @ np.array([1.0, 4.0]))
    plain = radial(oracle, THETA0, LAM2, alpha=alpha, tol=0.0, step_tol=1e-3)
    res = radial(oracle, THETA0, LAM2, alpha=alpha, tol=0.0, step_tol=1e-3, average=beta)
    np.testing.assert_array_equal(res.extra["steps"], plain.extra["steps"])
    for i, n in enumerate(res.extra["steps"]):
        th = _iterates(THETA0, star[i], r[i], n)
        w = (1.0 - beta) * beta ** (n - np.arange(1, n + 1))
        np.testing.assert_allclose(res.theta[i], w @ th / (1.0 - beta**n), rtol=1e-10)
    assert not np.allclose(res.theta, plain.theta, atol=1e-4)  # the average lags the last iterate
    np.testing.assert_array_equal(res.J, oracle(res.theta, order=0).J)
    # every step too short: no chain moves, each returns θ0 (no 0/0 from the bias correction)
    still = radial(oracle, THETA0, LAM2, alpha=alpha, tol=0.0, step_tol=1e3, average=beta)
    np.testing.assert_array_equal(still.extra["steps"], np.zeros(len(LAM2), dtype=int))
    np.testing.assert_array_equal(still.theta, np.tile(THETA0, (len(LAM2), 1)))


def test_unit_gradients_make_the_chains_blind_to_the_scale_of_each_objective() -> None:
    """``J_2 → 10 J_2`` changes nothing when each gradient is scaled to unit length first, and
    changes the vanilla chains (their weighted optimum moves)."""
    kw = {"alpha": 0.05, "tol": 1e-6, "max_iter": 200}
    one = Quadratics.scaled(C2, [1.0, 1.0])
    ten = Quadratics.scaled(C2, [1.0, 10.0])
    a = radial(one, THETA0, LAM2, unit_gradients=True, **kw)
    b = radial(ten, THETA0, LAM2, unit_gradients=True, **kw)
    np.testing.assert_array_equal(a.extra["steps"], b.extra["steps"])
    np.testing.assert_allclose(a.theta, b.theta, rtol=1e-12, atol=1e-14)
    va = radial(one, THETA0, LAM2, **kw)
    vb = radial(ten, THETA0, LAM2, **kw)
    assert np.abs(va.theta - vb.theta).max() > 0.1


@pytest.mark.parametrize(("rule", "length"), [(Unit(), 0.1), (KL(), math.sqrt(0.1))])
def test_step_rules_set_the_length_of_every_step(rule, length: float) -> None:
    """``Unit``: steps of length ``α``; ``KL``: of length ``√ε`` (``F = I``), along the straight
    line to ``θ*``."""
    res = radial(Quadratics(C2), THETA0, LAM2, alpha=0.1, tol=0.0, max_iter=4, step=rule)
    direction = (LAM2 - THETA0) / np.linalg.norm(LAM2 - THETA0, axis=1, keepdims=True)
    np.testing.assert_allclose(res.theta, THETA0 + 4 * length * direction, rtol=1e-12)


@pytest.mark.parametrize("fisher_reg", [0.0, 1.0])
def test_natural_steps_follow_the_inverse_fisher_times_the_weighted_gradient(
    fisher_reg: float,
) -> None:
    """One natural step is ``α (F + reg·(tr F/d) I)⁻¹ S(λ, θ0)``; run to the end with the
    chain's own direction as test, it still stops at the weighted optimum (the metric moves the
    path, not the stationary point)."""
    F = np.diag([1.0, 4.0])
    oracle = Quadratics(C2, fisher=F)
    alpha = 0.1
    one = radial(oracle, THETA0, LAM2, alpha=alpha, tol=0.0, max_iter=1, natural=True,
                 fisher_reg=fisher_reg)  # fmt: skip
    Fr = F + fisher_reg * (np.trace(F) / 2) * np.eye(2)
    S = -2.0 * (THETA0 - LAM2)  # Σ λ_i ∇J_i(θ0)
    np.testing.assert_allclose(one.theta, THETA0 + alpha * np.linalg.solve(Fr, S.T).T, rtol=1e-12)
    full = radial(oracle, THETA0, LAM2, alpha=0.5, tol=1e-8, natural=True, stop_on="direction",
                  fisher_reg=fisher_reg)  # fmt: skip
    assert full.extra["converged"].all()
    # the test is on the norm in the metric: ‖S‖_{F⁻¹} = 2 √(δᵀ F⁻¹ δ) < tol, δ = θ − θ*
    delta = full.theta - LAM2
    assert np.all(2.0 * np.sqrt(np.einsum("pi,ij,pj->p", delta, np.linalg.inv(Fr), delta)) < 1e-8)
    np.testing.assert_allclose(full.theta, LAM2, atol=1e-7)
    with pytest.raises(ValueError, match="Fisher information"):
        radial(Quadratics(C2), THETA0, LAM2, alpha=alpha, tol=0.0, natural=True)


def test_stop_z_widens_the_test_by_z_standard_errors_of_the_direction() -> None:
    """Episodes ``DJ ± v`` (``N = 2``): the standard error of any direction ``Σ λ_i h_i`` with
    ``Σ λ_i = 1`` is ``‖v‖``, so the chains stop at the first ``k`` with
    ``3√2 · 0.6^k < tol + z ‖v‖``; without ``z`` the per-episode terms change nothing."""
    v = np.array([3e-4, 4e-4])  # ‖v‖ = 5e-4
    tol, z = 1e-6, 2.0
    oracle = Quadratics(C2, noise=v, samples_per_theta=7)
    for stop_on in ("pareto", "direction"):
        res = radial(oracle, THETA0, LAM2, alpha=0.2, tol=tol, stop_z=z, stop_on=stop_on)
        k = math.ceil(math.log((tol + z * 5e-4) / (3.0 * math.sqrt(2.0))) / math.log(0.6))
        np.testing.assert_array_equal(res.extra["steps"], np.full(len(LAM2), k))
        assert res.samples == 7 * res.iterations
    exact = radial(Quadratics(C2), THETA0, LAM2, alpha=0.2, tol=tol)
    noisy = radial(oracle, THETA0, LAM2, alpha=0.2, tol=tol)  # z = 0
    np.testing.assert_array_equal(noisy.extra["steps"], exact.extra["steps"])
    assert exact.extra["steps"][0] > k


def test_project_is_applied_after_every_step_to_the_moving_chains_only() -> None:
    """A cap ``x ≤ 0.2``: every chain whose optimum lies beyond it is held on it (``y`` still
    converges to ``λ2``) and never passes the Pareto test; the one whose optimum is feasible
    converges as without the cap."""
    seen: list[int] = []

    def cap(theta: np.ndarray) -> np.ndarray:
        seen.append(len(theta))
        return np.minimum(theta, [0.2, np.inf])

    res = radial(Quadratics(C2), THETA0, LAM2, alpha=0.2, tol=1e-6, max_iter=60, project=cap)
    assert res.theta[:, 0].max() <= 0.2
    np.testing.assert_array_equal(res.extra["converged"], [False, False, False, False, True])
    np.testing.assert_allclose(res.theta[:4], np.c_[np.full(4, 0.2), LAM2[:4, 1]], atol=1e-9)
    np.testing.assert_allclose(res.theta[4], LAM2[4], atol=1e-6)
    assert len(seen) == 60 and seen[0] == 5 and seen[-1] == 4  # the converged chain left


@pytest.mark.parametrize(
    ("options", "message"),
    [
        ({"average": 1.0}, "average must be in"),
        ({"average": -0.1}, "average must be in"),
        ({"stop_patience": 0}, "stop_patience must be"),
        ({"stop_on": "gradient"}, "unknown stop_on"),
    ],
)
def test_invalid_options_are_refused_before_any_evaluation(options: dict, message: str) -> None:
    oracle = Quadratics(C2)
    with pytest.raises(ValueError, match=message):
        radial(oracle, THETA0, LAM2, alpha=0.1, tol=1e-3, **options)
    assert oracle.calls == []


def test_warm_started_chains_start_from_their_parents_end_and_take_their_own_steps() -> None:
    """A path of parents 0 ← 1 ← 2 (chain 3, 4 roots as well): chain 0 takes ``max_iter = 3``
    steps from ``θ0``; chain 1 then starts from chain 0's end and takes ``warm_iter = 2``, chain
    2 from chain 1's end. With identity curvatures each is ``θ* + r^k (start − θ*)``, ``r = 0.6``,
    and the batch sizes show the waves."""
    oracle = Quadratics(C2)
    parents = np.array([-1, 0, 1, -1, -1])
    res = radial(oracle, THETA0, LAM2, alpha=0.2, tol=0.0, max_iter=3, parents=parents,
                 warm_iter=2)  # fmt: skip
    end0 = _iterates(THETA0, LAM2[0], 0.6, 3)[-1]
    end1 = _iterates(end0, LAM2[1], 0.6, 2)[-1]
    end2 = _iterates(end1, LAM2[2], 0.6, 2)[-1]
    np.testing.assert_allclose(res.theta[:3], [end0, end1, end2], rtol=1e-12, atol=1e-15)
    for i in (3, 4):
        np.testing.assert_allclose(res.theta[i], _iterates(THETA0, LAM2[i], 0.6, 3)[-1],
                                   rtol=1e-12)  # fmt: skip
    np.testing.assert_array_equal(res.extra["steps"], [3, 2, 2, 3, 3])
    assert [h["active"] for h in res.history] == [3, 3, 3, 1, 1, 1, 1]
    assert not res.extra["converged"].any()


def test_warm_started_chains_start_from_their_parents_average_and_stop_by_the_test() -> None:
    """With ``average = β`` a child starts from its parent's bias-corrected average, and a parent
    that the stopping test ends hands over at once (the direction test: ``‖S‖ = 2 · 0.6^k ·
    ‖θ0 − θ*‖`` below ``tol`` after ``k`` steps; the Pareto test would end the child at once, its
    start being on the Pareto segment)."""
    oracle = Quadratics(C2)
    beta, tol = 0.5, 1e-6
    parents = np.array([-1, 0, -1, -1, -1])
    res = radial(oracle, THETA0, LAM2, alpha=0.2, tol=tol, max_iter=200, parents=parents,
                 warm_iter=4, average=beta, stop_on="direction")  # fmt: skip
    k = math.ceil(math.log(tol / (2.0 * math.sqrt(5.0))) / math.log(0.6))
    assert res.extra["steps"][0] == k and res.extra["converged"][0]
    th = _iterates(THETA0, LAM2[0], 0.6, k)
    w = (1.0 - beta) * beta ** (k - np.arange(1, k + 1))
    start = w @ th / (1.0 - beta**k)
    th1 = _iterates(start, LAM2[1], 0.6, 4)
    w1 = (1.0 - beta) * beta ** (4 - np.arange(1, 5))
    np.testing.assert_allclose(res.theta[1], w1 @ th1 / (1.0 - beta**4), rtol=1e-10)
    assert res.extra["steps"][1] == 4 and not res.extra["converged"][1]


@pytest.mark.parametrize(
    ("parents", "warm_iter", "message"),
    [
        ([0, 0, 1, 2, 3], 0, "at least one chain must be a root"),
        ([-1, 0, 7, 2, 3], 0, "parents must hold one chain index"),
        ([-1, 0], 0, "parents must hold one chain index"),
        ([-1, 0, 1, 2, 3], -1, "warm_iter must be >= 0"),
    ],
)
def test_invalid_parents_are_refused_before_any_evaluation(
    parents: list, warm_iter: int, message: str
) -> None:
    oracle = Quadratics(C2)
    with pytest.raises(ValueError, match=message):
        radial(oracle, THETA0, LAM2, alpha=0.1, tol=1e-3, parents=np.array(parents),
               warm_iter=warm_iter)  # fmt: skip
    assert oracle.calls == []


# ------------------------------------------------------------------ explicit preference rows
def _ra_run(domain: str, setting: str, sets: tuple[str, ...], seed: int = 0):
    from mopg.experiments.algorithms import run_ra
    from mopg.experiments.configs import resolve

    rc = resolve(domain, "ra", setting=setting, seed=seed, sets=sets)
    return run_ra(rc.domain, rc.params, setting=rc.setting, seed=rc.seed)


def test_explicit_weights_equal_to_the_grid_repeat_the_grid_run_bit_for_bit() -> None:
    rows = (3.0 * simplex_grid(2, 4)).tolist()  # unnormalised: each row is scaled to sum 1
    grid = _ra_run("lqg2", "exact", ("directions=4", "max_iter=20"))
    explicit = _ra_run("lqg2", "exact", ("directions=7", "max_iter=20", f"weights={rows}"))
    np.testing.assert_array_equal(explicit.extra["lam"], simplex_grid(2, 4))
    np.testing.assert_array_equal(explicit.theta, grid.theta)
    np.testing.assert_array_equal(explicit.J, grid.J)


def test_explicit_box_weights_are_mapped_as_the_box_grid() -> None:
    from mopg.experiments.algorithms import preferences
    from mopg.experiments.configs import resolve

    rc = resolve("dam2", "ra", setting="sampled", seed=0)
    oracle = object()  # no learning scale: s = 1
    mapped = preferences(rc.domain, oracle, 1, "box", [[0.0, 5.0], [1.0, 1.0], [2.0, 0.0]])
    np.testing.assert_array_equal(mapped, preferences(rc.domain, oracle, 2, "box"))
    c = np.asarray(rc.domain.utopia) - np.asarray(rc.domain.antiutopia)
    np.testing.assert_allclose(mapped[1], (1 / c) / (1 / c).sum())  # λ'_j ∝ λ_j / c_j


def test_a_repeated_row_runs_as_its_own_chain_with_its_own_noise() -> None:
    res = _ra_run("lqg2", "sampled", ("weights=[[1,0],[1,0],[0,1]]", "max_iter=3"))
    assert res.theta.shape[0] == 3
    np.testing.assert_array_equal(res.extra["lam"][0], res.extra["lam"][1])
    assert not np.array_equal(res.theta[0], res.theta[1])  # the same weight, other episodes


@pytest.mark.parametrize(
    ("sets", "message"),
    [
        (("weights=[[1,0],[1]]",), r"weights must be a list of rows of 2 weights"),
        (("weights=[[1,0,0]]",), r"weights must be a list of rows of 2 weights"),
        (("weights=[[1,-1]]",), r"finite non-negative weights, not all zero"),
        (("weights=[[0,0]]",), r"finite non-negative weights, not all zero"),
        (("weights=[[1,0]]", "warm_start=neighbour"), r"cannot be used with explicit weights"),
    ],
)
def test_bad_explicit_weights_are_refused_before_any_step(sets: tuple, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        _ra_run("lqg2", "exact", sets)


def test_the_weights_option_is_described_as_a_list_of_lists() -> None:
    from mopg.experiments.configs import resolve

    with pytest.raises(ValueError, match="expected a list of lists of numbers or null"):
        resolve("lqg2", "ra", setting="exact", sets=("weights=1,0",))


# ------------------------------------------------------------------ ARS's top directions
class _PairOracle:
    """A fixed PGPE-like estimate: 4 antithetic pairs, 2 objectives, 2 parameters, whose
    per-pair terms and returns are set by hand."""

    n_obj, dim = 2, 2

    def __init__(self) -> None:
        self.terms = np.array([[[1.0, 0.0], [0.0, 1.0]], [[2.0, 0.0], [0.0, 2.0]],
                               [[3.0, 0.0], [0.0, 3.0]], [[4.0, 0.0], [0.0, 4.0]]])  # fmt: skip
        # (+ε, −ε) returns of each pair: for λ = (1, 0) the better episodes score 5, 1, 7, 3
        self.R = np.array([[[5.0, 0.0], [2.0, 9.0]], [[1.0, 0.0], [0.0, 0.0]],
                           [[0.0, 1.0], [7.0, 0.0]], [[3.0, 9.0], [3.0, 0.0]]])  # fmt: skip

    def __call__(self, theta, *, order=1, rng=None):
        from mopg.oracles import Estimate

        P = len(theta)
        terms = np.broadcast_to(self.terms, (P, 4, 2, 2)).copy()
        R = np.broadcast_to(self.R, (P, 4, 2, 2)).copy()
        return Estimate(J=np.zeros((P, 2)), DJ=terms.mean(1), samples=8 * P,
                        DJ_episodes=terms, R_pairs=R)  # fmt: skip


def test_top_pairs_keep_the_pairs_of_the_best_weighted_episode_per_chain() -> None:
    from mopg.algorithms.radial import top_pair_estimate

    oracle = _PairOracle()
    est = oracle(np.zeros((2, 2)))
    lam = np.array([[1.0, 0.0], [0.0, 1.0]])
    top = top_pair_estimate(est, lam, 2)
    # λ = (1, 0): pairs 2 (7) and 0 (5); λ = (0, 1): pairs 0 and 3 (9 each, in pair order)
    np.testing.assert_array_equal(top.DJ[0], (oracle.terms[0] + oracle.terms[2]) / 2)
    np.testing.assert_array_equal(top.DJ[1], (oracle.terms[0] + oracle.terms[3]) / 2)
    np.testing.assert_array_equal(top.R_pairs[1], oracle.R[[0, 3]])
    assert top.DJ_episodes.shape == (2, 2, 2, 2)
    np.testing.assert_array_equal(top_pair_estimate(est, lam, 4).DJ, est.DJ)  # all: unchanged


def test_radial_steps_along_the_top_pairs_mean() -> None:
    oracle = _PairOracle()
    lam = np.array([[1.0, 0.0], [0.5, 0.5]])
    res = radial(oracle, np.zeros(2), lam, alpha=0.1, tol=0.0, max_iter=1, top_pairs=1,
                 rng=np.random.default_rng(0))  # fmt: skip
    # λ = (1, 0): pair 2 (7); λ = (½, ½): pair 3 (6 against pair 0's 5.5); steps α·λ·terms
    np.testing.assert_allclose(res.theta[0], 0.1 * lam[0] @ oracle.terms[2])
    np.testing.assert_allclose(res.theta[1], 0.1 * lam[1] @ oracle.terms[3])


def test_top_pairs_are_refused_without_the_pairs() -> None:
    from mopg.algorithms.radial import top_pair_estimate
    from mopg.oracles import Estimate

    with pytest.raises(ValueError, match="per-pair terms and returns"):
        top_pair_estimate(Estimate(J=np.zeros((1, 2)), DJ=np.zeros((1, 2, 2))), np.ones((1, 2)), 1)
    with pytest.raises(ValueError, match="at most the 4 antithetic pairs"):
        top_pair_estimate(_PairOracle()(np.zeros((1, 2))), np.ones((1, 2)) / 2, 5)
    with pytest.raises(ValueError, match="set exploration=parameter"):
        _ra_run("lqg2", "sampled", ("top_pairs=2",))
    with pytest.raises(ValueError, match="at most the 10 antithetic pairs of episodes=20"):
        _ra_run("lqg2", "sampled", ("exploration=parameter", "top_pairs=11"))


def test_top_pairs_on_a_pgpe_run_use_the_oracles_pair_returns() -> None:
    """Every pair kept is the chain's best: through the runner on the LQG's PGPE oracle, with
    all pairs kept the run is the plain run bit for bit."""
    sets = ("exploration=parameter", "directions=2", "max_iter=3")
    plain = _ra_run("lqg2", "sampled", sets)
    every = _ra_run("lqg2", "sampled", (*sets, "top_pairs=10"))
    np.testing.assert_array_equal(every.theta, plain.theta)
    top = _ra_run("lqg2", "sampled", (*sets, "top_pairs=3"))
    assert not np.array_equal(top.theta, plain.theta)


def test_warm_start_first_starts_every_other_chain_from_the_first_chains_end() -> None:
    sets = ("weights=[[1,0],[0.5,0.5],[0,1]]", "max_iter=5", "warm_iter=3", "tol=0")
    star = _ra_run("lqg2", "exact", (*sets, "warm_start=first"))
    np.testing.assert_array_equal(star.extra["steps"], [5, 3, 3])
    first = _ra_run("lqg2", "exact", ("weights=[[1,0]]", "max_iter=5", "tol=0"))
    # each other chain: 3 steps of its own from the first chain's end
    for row, lam in ((1, "[[0.5,0.5]]"), (2, "[[0,1]]")):
        theta0 = ",".join(repr(float(x)) for x in first.theta[0])
        alone = _ra_run("lqg2", "exact", (f"weights={lam}", "max_iter=3", "tol=0",
                                          f"theta0={theta0}"))  # fmt: skip
        np.testing.assert_array_equal(star.theta[row], alone.theta[0])


def test_archive_every_keeps_each_chains_iterates_after_every_kth_step() -> None:
    sets = ("weights=[[1,0],[0,1]]", "tol=0")
    run = _ra_run("lqg2", "exact", (*sets, "max_iter=7", "archive_every=3"))
    np.testing.assert_array_equal(run.extra["chain"], [0, 1, 0, 1, 0, 1])
    for steps, rows in ((7, [0, 1]), (3, [2, 3]), (6, [4, 5])):
        alone = _ra_run("lqg2", "exact", (*sets, f"max_iter={steps}"))
        np.testing.assert_array_equal(run.theta[rows], alone.theta)
        np.testing.assert_array_equal(run.J[rows], alone.J)
    plain = _ra_run("lqg2", "exact", (*sets, "max_iter=7"))
    assert "chain" not in plain.extra and plain.theta.shape == (2, 4)


def test_the_archive_keeps_its_iterates_in_frozen_coordinates() -> None:
    """``archive_coordinates = (freeze, thaw)``: each archived iterate is frozen when kept and
    thawed at the end (the ends are not touched); the chains themselves are unchanged."""
    from mopg.algorithms.radial import radial
    from mopg.domains import LQG
    from mopg.domains.lqg_oracle import ExactLQGOracle

    oracle = ExactLQGOracle(LQG(2))
    lam = np.array([[1.0, 0.0], [0.0, 1.0]])
    kw = dict(alpha=0.01, tol=0.0, max_iter=7, archive_every=3, unit_gradients=True)
    theta0 = np.full(2, -0.5)
    plain = radial(oracle, theta0, lam, **kw)
    frozen = []
    coords = (lambda t: frozen.append(t.copy()) or 2.0 * t, lambda t: t / 2.0 + 0.01)
    moved = radial(oracle, theta0, lam, archive_coordinates=coords, **kw)
    np.testing.assert_array_equal(moved.theta[:2], plain.theta[:2])
    np.testing.assert_allclose(moved.theta[2:], plain.theta[2:] + 0.01)
    kept = np.concatenate(frozen)  # the archive at steps 3 and 6, then the ends at step 7
    np.testing.assert_array_equal(kept[:4], plain.theta[2:])
    np.testing.assert_array_equal(kept[4:], plain.theta[:2])


def test_a_chain_that_ends_before_the_others_is_thawed_from_its_end() -> None:
    """With warm starts the parent chain ends first; its end is frozen then and thawed at the
    end (the coordinates moved on while its child learned); the child's end, from the last
    generation, is returned as it is."""
    from mopg.algorithms.radial import radial
    from mopg.domains import LQG
    from mopg.domains.lqg_oracle import ExactLQGOracle

    oracle = ExactLQGOracle(LQG(2))
    lam = np.array([[1.0, 0.0], [0.0, 1.0]])
    kw = dict(alpha=0.01, tol=0.0, max_iter=5, unit_gradients=True, parents=np.array([-1, 0]),
              warm_iter=3)  # fmt: skip
    plain = radial(oracle, np.full(2, -0.5), lam, **kw)
    coords = (lambda t: 2.0 * t, lambda t: t / 2.0 + 0.01)
    moved = radial(oracle, np.full(2, -0.5), lam, archive_coordinates=coords, **kw)
    np.testing.assert_allclose(moved.theta[0], plain.theta[0] + 0.01)
    np.testing.assert_array_equal(moved.theta[1], plain.theta[1])


def test_a_chains_last_step_is_not_archived_twice() -> None:
    run = _ra_run("lqg2", "exact", ("weights=[[1,0],[0,1]]", "tol=0", "max_iter=6",
                                    "archive_every=3"))  # fmt: skip
    np.testing.assert_array_equal(run.extra["chain"], [0, 1, 0, 1])  # the ends, then step 3


def test_top_pairs_step_from_the_top_pairs_but_stop_by_every_pair() -> None:
    """With one pair kept, that pair's gradients are all multiples of one perturbation, whose
    min-norm Pareto direction is 0 where the objectives disagree: the test must not see it."""
    sets = ("exploration=parameter", "directions=2", "max_iter=20")
    one = _ra_run("lqg2", "sampled", (*sets, "top_pairs=1"))
    assert (one.extra["steps"] > 0).all()
    with pytest.raises(ValueError, match="set learn_param_sigma=false"):
        _ra_run("lqg2", "sampled", (*sets, "top_pairs=3", "learn_param_sigma=true"))
