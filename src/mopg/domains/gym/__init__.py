"""MO-Gymnasium environments as mopg domains (sampled setting; ``pip install 'mopg[gym]'``).

``make_gym_domain("mo-mountaincarcontinuous-v0")`` (or ``"gym:..."``) wraps any registered
multi-objective environment with a 1-D continuous ``Box`` action space behind the batched
:class:`~mopg.domains.base.Domain` interface, so that :func:`~mopg.estimators.rollout`, the
sampled oracle and RA, PFA and PMGA use it like the built-in domains (docs/methods.md §15).
``mopg describe gym:ENV_ID`` prints its spaces, features and policy size.

Simulation. The adapter keeps a **pool** of environments, made once and reused by every later
rollout (it grows to the largest batch asked for; :func:`~mopg.estimators.rollout` bounds that
batch by ``max_envs``, default 64, or the episodes of one estimate if more). ``reset(n, rng)``
resets the first ``n`` with seeds ``rng.integers(2**31 − 1)``, so a run is reproducible from its
seed; ``step(s, a, rng) -> (s', r, done)`` steps **only the environments whose episode is still
running** (``done = terminated | truncated`` so far): a finished episode is never stepped again,
returns a zero reward, and counts no step. The adapter is stateful underneath (Gymnasium
environments are): ``step`` must follow the ``reset`` or ``step`` whose states it is given, and
the environments draw their own noise (``step``'s ``rng`` is unused). One domain object runs one
rollout at a time. With the option ``workers`` (:mod:`mopg.domains.gym.workers`; default 1, in
this process) the pool's environments are stepped by that many processes, environment ``i`` by
slice ``i mod workers``, with the seeds and actions still drawn here: the numbers are those of
``workers = 1``, bit for bit (docs/methods.md §15, "Parallel environments").

Horizon: the option ``horizon``, else the registered time limit, else the environment's own
``time_limit``. A ``horizon`` given for an environment registered with a time limit replaces that
limit; one beyond an environment's own ``time_limit`` is refused (raise it in ``env_kwargs``).

Returns (``returns``): ``"sum"`` (default) ``Σ_t r_t``, the undiscounted episode sum that
MO-Gymnasium and MORL-Baselines report; ``"average"`` ``(1/H) Σ_t r_t`` (the reservoir's
per-step convention, docs/methods.md §2; an episode that ends early adds nothing for its missing
steps); ``"discounted"`` ``Σ_t γ^t r_t`` with ``gamma`` (default 0.99). ``gamma`` with any other
kind has no effect and is refused.

Actions. The policy's raw Gaussian action is what the score uses (docs/methods.md §3); with
``clip_actions=True`` (default) the adapter clips it to the action space's bounds before passing
it on, as Gymnasium's ``ClipAction`` wrapper would.

Policy: the linear-Gaussian policy of docs/methods.md §3 on features ``φ(s)`` of the (optionally
normalised) observation, full ``M`` (``θ_mean = vec(M)``, column-major), then the variance:

* ``features``: ``"affine"`` (default) ``φ(s) = [1, s]``; ``"identity"`` ``φ(s) = s``; ``"rbf"``
  ``φ(s) = [1, exp(−‖s − c_i‖/w_i)]`` with ``centres`` ``(k, state_dim)`` and ``widths``
  (``centres=[[0], [50], [120], [160]], widths=[50, 20, 40, 50]`` is ``Reservoir.phi``);
* ``obs_norm``: ``"bounds"`` maps a bounded observation space onto ``[−1, 1]``; ``"running"``
  standardises by the mean and standard deviation of every observation the learning rollouts
  have seen (updated between rollouts, frozen for evaluation, saved with the run as
  ``result.json``'s ``domain_state``); ``"none"``. Default: ``"bounds"`` when every bound is
  finite, else ``"none"``;
* ``variance``: ``"fixed"`` (``σ = sigma``, default 0.1) or ``"logistic"`` (``v = τ/(1 + e^{−w})``,
  one learnable ``w`` per action, docs/methods.md §3): θ0 = 0 (``w = 0``) starts at
  ``σ² = τ/2``; give ``sigma`` (then ``τ = 2 sigma²``) or ``tau``.

Some environments have presets for these options (:data:`ENV_PRESETS`), chosen so that the
algorithms can move from θ0 = 0 (e.g. a wide, learnable σ on ``mo-mountaincarcontinuous-v0``,
whose time reward gives no gradient until an episode reaches the goal).

Points. ``utopia`` / ``antiutopia`` (indicators, normalised hypervolume): the options, else the
environment's own ``utopia`` / ``antiutopia`` attributes or the finite bounds of its
``reward_space``, read as per-step values and multiplied by ``Σ_t ω_t`` (``H`` for sums, 1 for
averages). ``ref_point`` (hypervolume in raw units, docs/methods.md §12): the option, else
MORL-Baselines' reference point for the MuJoCo environments (sums and discounted returns), else
the antiutopia.

Learning twin: ``learning_env_kwargs`` are merged over ``env_kwargs`` for the learning rollouts
only (e.g. ``{"penalize": true}`` on ``water-reservoir-v0``, the penalised learning physics of
docs/methods.md §2); learned policies are evaluated on the environment itself.

MORL-Baselines' evaluation protocol (:mod:`~mopg.domains.gym.evaluation`): the mean actions of
a run's policies, 5 seeded episodes each, discounted returns (γ = 0.99) and the undiscounted
sums beside, the front's hypervolume against :data:`REF_POINTS`, expected utility over pymoo's
equally spaced weights and cardinality; ``morl_eval=true`` adds it to a run's ``result.json``,
``mopg evaluate RUN_DIR --protocol morl`` computes it for a run directory, and
:func:`mopg.load_policies` returns the controllers it steps.

Modules: :mod:`~mopg.domains.gym.envs` (MO-Gymnasium: its import, ids, environments, presets and
reference points), :mod:`~mopg.domains.gym.options` (the resolution of the options),
:mod:`~mopg.domains.gym.features` (the features, the running observation statistics),
:mod:`~mopg.domains.gym.domain` (:class:`GymDomain`, :func:`make_gym_domain`),
:mod:`~mopg.domains.gym.protocol` (learning budget, diagnostics, oracle, mean-action policy) and
:mod:`~mopg.domains.gym.evaluation` (MORL-Baselines' evaluation protocol, mean-action
controllers).
"""

from __future__ import annotations

from mopg.domains.gym.domain import GymDomain, default_budget, gym_policy, make_gym_domain
from mopg.domains.gym.envs import ENV_PRESETS, GYM_PREFIX, REF_POINTS, MissingExtraError
from mopg.domains.gym.evaluation import (
    MeanActionController,
    check_morl_protocol,
    equally_spaced_weights,
    mean_action_controllers,
    morl_evaluate,
    morl_protocol,
)
from mopg.domains.gym.features import GymFeatures, RunningNorm
from mopg.domains.gym.protocol import (
    Budget,
    Diagnostics,
    GymOracle,
    GymPGPEOracle,
    MeanActionPolicy,
    gradient_snr,
)

__all__ = [
    "ENV_PRESETS",
    "GYM_PREFIX",
    "REF_POINTS",
    "Budget",
    "Diagnostics",
    "GymDomain",
    "GymFeatures",
    "GymOracle",
    "GymPGPEOracle",
    "MeanActionController",
    "MeanActionPolicy",
    "MissingExtraError",
    "RunningNorm",
    "check_morl_protocol",
    "default_budget",
    "equally_spaced_weights",
    "gradient_snr",
    "gym_policy",
    "make_gym_domain",
    "mean_action_controllers",
    "morl_evaluate",
    "morl_protocol",
]
