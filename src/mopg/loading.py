"""Reading learned policies back out of a run directory: :func:`load_policies` (exported as
``mopg.load_policies``)."""

from __future__ import annotations

import os

from mopg.domains.gym import GymDomain, MeanActionController, mean_action_controllers
from mopg.experiments.runner import load_run_domain

__all__ = ["load_policies"]


def load_policies(run_dir: str | os.PathLike[str]) -> list[MeanActionController]:
    """The policies of a gym run directory (written by ``mopg run gym:ENV_ID ...``), one per row
    of its ``front.csv``, as plain callables ``obs -> action``.

    Each is the policy's **mean action** ``M φ(s)`` on the run's features, with the run's
    observation normalisation frozen as it ended learning (``result.json``'s ``domain_state``),
    clipped to the action bounds when the run's domain clips: the controllers MORL-Baselines'
    protocol evaluates (``morl_eval``, ``mopg evaluate RUN_DIR --protocol morl``) and, for a run
    evaluated by mean actions (``eval_deterministic=true`` or ``exploration=parameter``), those
    behind its ``front.csv`` returns. ``mo_gymnasium.make(p.env_id, **p.env_kwargs)`` makes the
    environment the run evaluated on. A directory that is not a run, or a run on another domain,
    is a one-line ``ValueError``.
    """
    saved, _, domain = load_run_domain(run_dir)
    try:
        if not isinstance(domain, GymDomain):
            raise ValueError(
                f"{str(run_dir)!r} is a run on {saved.summary['domain']}, not on a gym:ENV_ID "
                "domain; load_policies returns the policies of gym runs only"
            )
        return mean_action_controllers(domain, saved.theta)
    finally:
        domain.close()
