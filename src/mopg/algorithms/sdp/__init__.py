"""Stochastic dynamic programming (SDP) reference front of the reservoir (docs/methods.md §10).

For every weight ``w`` of a simplex grid the scalarised per-step reward ``Σ_i w_i r_i / c_i`` is
maximised by value iteration on a discretised model of :class:`~mopg.domains.reservoir.Reservoir`,
all weights at once (numpy over weights × grid; the Python loops run over sweeps and blocks only).
docs/sdp.md has the method, the measured convergence table and the reasons for each choice.

Model (post-decision form)
    * **state** — the storage ``s`` on ``storage_nodes`` uniform nodes on ``[0, storage_max]``
      (default 200: above 100 the release is forced to at least ``s − 100``, so ``s' ≤ 100 + ε``);
      the value function is interpolated *linearly* between nodes, constant beyond the last.
    * **decision** — the post-release storage ``y = s − ã``. The simulator's feasible releases
      ``ã ∈ [max(s − 100, 0), s]`` are exactly ``y ∈ [0, min(s, 100)]``; candidates are the
      ``release_nodes`` uniform nodes of ``[0, 100]`` below ``min(s, 100)``, the minimum release
      ``y = min(s, 100)``, and the releases where a reward bends in ``ã`` itself
      (:func:`kink_releases`: the irrigation demand 50, and 30 for the 4th objective), clipped to
      the feasible range. Every candidate is therefore applied unchanged by the simulator's clip.
    * **inflow** — ``ε ~ N(40, 10²)`` by ``inflow_nodes`` equiprobable cells represented by their
      conditional means (:func:`inflow_quadrature`; Gauss–Hermite is an option). The next
      storage ``s' = max(y + ε, 0)`` depends on ``y`` only, so ``E V(s')`` is computed once per
      post-release storage (a sparse ``(K, S)`` quadrature-interpolation matrix) and gathered.
    * expected rewards and next storages come from the simulator's own deterministic step
      :meth:`Reservoir.transition` on the whole grid, so the physics has a single source.

Criterion: discounted, ``γ = 0.99`` (``= 1 − 1/H`` for the 100-step evaluation), solved to a
span seminorm ``< 1e-9``. The average-reward criterion (relative value iteration,
``criterion="average"``) is kept as an option; it ignores transient costs — e.g. filling the lake
when flooding is not weighted — which the 100-step evaluation does pay, and it measured worse on
the 3-objective front (docs/sdp.md).

Normalisation (``normalisation="box"``, the default): objective ``i`` is divided by the width
``c_i = p_U,i − p_AU,i`` of the domain's utopia/antiutopia box (docs/methods.md §2): 2 objectives
``c = (2, 2)`` (the same as raw units), 3 objectives ``c = (64.5, 3, 0.699)``.
``normalisation="reference"`` divides by the reference code's ``(20, 20, 2, 1)``; ``"none"`` uses
raw units. Weights are pulled towards the centroid by ``tie_break = 1e-3`` so that weights with
zero entries give Pareto-optimal rather than arbitrary weakly-optimal policies.

Evaluation: each weight's deterministic policy (its release table, interpolated linearly in the
storage) is simulated under the evaluation protocol of docs/methods.md §2 (10,000 episodes × 100
steps, ``s0`` from the ten evaluation storages, raw per-step-average returns), all weights at once
with common random numbers, from an explicit seed.

Computed fronts are cached on disk (``KEY.npz`` plus ``KEY.json`` with the settings, ``KEY`` a
SHA-256 of every setting) in ``$MOPG_CACHE_DIR/sdp`` or else ``~/.cache/mopg/sdp``; see
:func:`sdp_front`. :func:`reference_front` is what the runner measures reservoir losses against.

Modules: :mod:`~mopg.algorithms.sdp.model` (grids, inflow quadrature, the discretised model),
:mod:`~mopg.algorithms.sdp.solver` (value iteration, release tables, evaluation by simulation),
:mod:`~mopg.algorithms.sdp.cache` (settings, cache keys and files) and
:mod:`~mopg.algorithms.sdp.front` (:func:`sdp_front`, :func:`reference_front`); every public name
is re-exported here.
"""

from mopg.algorithms.sdp.cache import (
    CACHE_VERSION,
    WEIGHT_DIVISIONS,
    cache_directory,
    default_weights,
    defaults,
    front_settings,
    settings_key,
)
from mopg.algorithms.sdp.front import reference_front, sdp_front
from mopg.algorithms.sdp.model import (
    Normalisation,
    Quadrature,
    SDPModel,
    build_model,
    inflow_quadrature,
    kink_releases,
    objective_scale,
    post_release_grid,
    storage_grid,
)
from mopg.algorithms.sdp.solver import (
    EVAL_BLOCK,
    Criterion,
    SDPPolicies,
    bellman,
    evaluate_tables,
    interpolate_release,
    loss_weights,
    scalarised_rewards,
    sdp_policies,
    simulate_returns,
    solve,
)

__all__ = [
    "CACHE_VERSION",
    "EVAL_BLOCK",
    "WEIGHT_DIVISIONS",
    "Criterion",
    "Normalisation",
    "Quadrature",
    "SDPModel",
    "SDPPolicies",
    "bellman",
    "build_model",
    "cache_directory",
    "default_weights",
    "defaults",
    "evaluate_tables",
    "front_settings",
    "inflow_quadrature",
    "interpolate_release",
    "kink_releases",
    "loss_weights",
    "objective_scale",
    "post_release_grid",
    "reference_front",
    "scalarised_rewards",
    "sdp_front",
    "sdp_policies",
    "settings_key",
    "simulate_returns",
    "solve",
    "storage_grid",
]
