"""Fitted-Q baselines on the water reservoir: FQI and MOFQI with Extra-Trees (docs/methods.md §11).

* :func:`fqi` — tree-based fitted Q-iteration (Ernst, Geurts & Wehenkel 2005), one run per weight
  ``w`` of the scalarised reward ``r_w = wᵀ(r ⊘ c)``;
* :func:`mofqi` — multi-objective FQI (Castelletti, Pianosi & Restelli 2012): one regressor
  ``Q(s, a, w)`` with the weight vector as an extra input, trained once for all weights.

Both learn from the same batch of transitions and are evaluated the same way; everything is a
deterministic function of the ``np.random.Generator`` passed in.

**Data** (:func:`collect`). ``n_samples`` transitions ``(s, a, r[q], s')`` of the reservoir's
*learning* physics (docs/methods.md §2: ``s0 ~ U(0, 160)``, raw rewards, **no penalty**),
produced by ``⌈n_samples / horizon⌉`` episodes of ``horizon`` steps advancing side by side. The
penalty of docs/methods.md §2 exists so that gradient methods with an unbounded Gaussian release
can learn; here every release the behaviour policy or the greedy policy can choose is admissible,
so the penalty would always be zero (hinge form) or a bonus unrelated to the objectives (printed
form) — it is left out.
*Behaviour policy*: at storage ``s`` the release is drawn uniformly from the candidate set
``A(s)`` = the release-grid points (default ``0, 10, …, 160``) inside the admissible interval
``[a_lo, a_hi] = [max(s − 100, 0), s]`` plus the two bounds themselves ("release the minimum",
"release everything"). Every candidate is admissible, so the applied release equals the chosen one
and no sample is wasted on a duplicate clipped action; the bounds make the empty-the-reservoir
release exact instead of rounded down to the grid (it is the flood-only optimum). The same
``A(s)`` is the action set of the greedy policies; knowing ``[a_lo, a_hi]`` is knowing the
release constraint of docs/methods.md §2, which the SDP reference uses too.

**Rewards** are stored raw and divided by a per-objective scale ``c`` before weighting,
``r_w = Σ_i w_i r_i / c_i``. ``normalisation="box"`` (default) is the width of the domain's
utopia/antiutopia box, ``c = p_U − p_AU`` (2 objectives ``(2, 2)``, 3 objectives
``(64.5, 3, 0.699)``): the normalisation of the SDP reference (``mopg.algorithms.sdp``, whose
``objective_scale(domain, "box")`` it equals), so a weight means the same trade-off for FQI,
MOFQI and SDP, and the loss weights the SDP reference returns are the matching raw-unit weights.
``"reference"`` divides by the reference code's ``(20, 20, 2, 1)`` (docs/methods.md §2),
``"none"`` uses raw units. (For 2 objectives all three only rescale ``r_w`` by a constant, to
which the trees are equivariant; for 3 objectives ``"reference"`` lets the flooding term, 30 times
wider than the hydropower one, dominate the MOFQI regression — measured in docs/fqi.md.)

**Q-iteration**: ``Q_0 = 0``, ``Q_k = regress((s, a) ↦ r_w + γ max_{a' ∈ A(s')} Q_{k−1}(s', a'))``
for ``k = 1..n_iterations``, a discounted criterion with ``γ = 0.99`` by default (the evaluation
criterion is the 100-step average, ``γ = 1``, which FQI cannot iterate to a fixed point; 0.99 has
an effective horizon of 100 steps). ``A(s)`` is the candidate set above. The
regressor is Extra-Trees (Geurts et al. 2006): scikit-learn's ``ExtraTreesRegressor`` by default,
the compiled one of "Compiled trees" below for dam3 MOFQI, with all
inputs tried at every split (``max_features=1.0``, Ernst's ``K`` = number of inputs), no bootstrap,
50 trees (30 for dam3 FQI, whose default is also 10 iterations: docs/fqi.md, "Faster dam3
FQI") and ``min_samples_leaf=50`` by default (fully grown trees fit the inflow noise; their loss
is 10–30 times larger, measured in docs/fqi.md); its ``random_state`` is drawn from the generator for every fit. Forest predictions are summed tree
by tree in a fixed order, whatever ``n_jobs`` is (scikit-learn's threaded ``predict`` adds the trees in thread-completion
order, which changes the last bits and can flip a near-tied ``max``).

**MOFQI tuples**: the paper's "10,000 samples with a dataset of 50,000 tuples" (2-obj) and
"20,000 samples / 500,000 tuples" (3-obj) are read as in Castelletti et al. (2012): a *sample* is
one simulated transition ``(s, a, r[q], s')``; MOFQI enriches the data set by pairing each sample
with several weight vectors, every pair ``(s, a, w, wᵀ(r ⊘ c), s')`` being one regression *tuple*; so
``n_tuples / n_samples`` = 5 (2-obj) and 25 (3-obj) weights per sample. Row ``i`` uses sample
``i mod n_samples`` and a weight drawn uniformly on the simplex (``tuple_weights="random"``) or
the ``i``-th point of the evaluation weight grid, cyclically (``"grid"``). The regressor input
is ``(s, a, w_1, …, w_q)`` (all ``q`` coordinates: the redundant last one lets the trees split
along an extra, oblique direction of the simplex). FQI has no tuples: each of its per-weight
regressions uses the ``n_samples`` transitions once (the simulator budget of both methods is
``n_samples``, the number reported as ``Result.samples``).

**Speed** (docs/fqi.md, "How it is computed"; no number changes): the trees are fitted one by
one as ``ExtraTreesRegressor`` would (:func:`_fit`); FQI's weights run side by side on
``n_jobs`` threads; the next states' candidate pairs are built once (:class:`_CandidateRows`);
FQI predicts each cell of the forest's thresholds once (:meth:`_Forest.cell_keys`).

**Compiled trees** (``regressor="compiled"``, the dam3 MOFQI default; docs/fqi.md, "Compiled
trees for dam3 MOFQI"): the same Extra-Trees algorithm in :mod:`mopg.algorithms._extra_trees`
(other random numbers, so other trees), with a state's candidate releases descending each tree
together. With ``regrow_period = p`` fit ``k`` grows anew only the trees ``j ≡ k (mod p)`` and
refits the leaves of all trees to the fit's targets (:func:`_q_iteration_compiled`).

**Policies and evaluation**: the greedy release of each learned ``Q`` is tabulated on a storage
grid ``0, Δ, …, s_max`` (``storage_step = Δ``); ``Result.theta[w]`` is that table (the
release at each grid storage), and the policy at storage ``s`` applies the release of the nearest
grid storage (the physics clips it to the admissible interval at ``s``). All tables are then
simulated together under the evaluation protocol of docs/methods.md §2 (``domain.evaluation()``:
``eval_episodes`` = 10,000 episodes of 100 steps, ``s0`` from the ten storages of Castelletti et
al., per-step average raw returns), with common random numbers: every weight's policy sees the
same initial storages and the same inflow sequences. ``Result.J`` holds those returns, one row per
weight (not filtered: the weights are in ``extra['weights']``).
"""

# the private names and type aliases below are re-exported for the tests and benchmarks
# (``from mopg.algorithms import fqi as F; F._fit``)
from mopg.algorithms.fqi.data import Transitions, collect, collect_from_draws
from mopg.algorithms.fqi.evaluation import evaluate_tables, greedy
from mopg.algorithms.fqi.fitted_q import (
    OPTION_DEFAULTS,
    FittedQOptions,
    fqi,
    mofqi,
)
from mopg.algorithms.fqi.fitted_q import TupleWeights as TupleWeights
from mopg.algorithms.fqi.fitted_q import _prepare as _prepare
from mopg.algorithms.fqi.forest import Regressor as Regressor
from mopg.algorithms.fqi.forest import _CandidateRows as _CandidateRows
from mopg.algorithms.fqi.forest import _fit as _fit
from mopg.algorithms.fqi.forest import _Forest as _Forest
from mopg.algorithms.fqi.forest import _Groups as _Groups
from mopg.algorithms.fqi.forest import _predict as _predict
from mopg.algorithms.fqi.forest import _q_iteration_compiled as _q_iteration_compiled
from mopg.algorithms.fqi.forest import _RunData as _RunData
from mopg.algorithms.fqi.forest import _tree_seeds as _tree_seeds
from mopg.algorithms.fqi.forest import _TreeOptions as _TreeOptions
from mopg.algorithms.fqi.grids import _candidates as _candidates
from mopg.algorithms.fqi.grids import make_release_grid, make_storage_grid, weight_grid
from mopg.algorithms.sdp import objective_scale

__all__ = [
    "OPTION_DEFAULTS",
    "FittedQOptions",
    "Transitions",
    "collect",
    "collect_from_draws",
    "evaluate_tables",
    "fqi",
    "greedy",
    "make_release_grid",
    "make_storage_grid",
    "mofqi",
    "objective_scale",
    "weight_grid",
]
