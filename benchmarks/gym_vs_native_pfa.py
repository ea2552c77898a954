"""PFA on MO-Gymnasium's ``water-reservoir-v0`` through the adapter against the native dam2, at the
native preset's settings and budget (README "MO-Gymnasium environments").

``python benchmarks/gym_vs_native_pfa.py [SEED]`` runs the native dam2 PFA preset and the same
algorithm keys on ``gym:water-reservoir-v0`` with the native features (the paper's radial basis)
and logistic variance, then evaluates both fronts' policies with the native evaluation protocol
against the SDP front and prints the two losses (a few minutes: the adapter steps real
environments). Needs ``pip install 'mopg[gym]'``.
"""

from __future__ import annotations

import sys

import numpy as np

from mopg import metrics
from mopg.domains.reservoir import PAPER_CENTRES, PAPER_WIDTHS
from mopg.experiments import bindings
from mopg.experiments.configs import apply_sets, default_config, from_dict
from mopg.experiments.references import reference_front
from mopg.experiments.runner import run_config

#: native dam2 PFA keys that the gym domain takes as they are
KEYS = (
    "correction", "preferences", "gradient", "estimator", "step", "unit_gradients", "unit_step",
    "alpha", "tol_opt", "tol_corr", "stop_z", "stop_patience", "require_improvement",
    "widen_variance", "widen_every", "sigma_min", "max_opt_iter", "max_points", "first",
    "divisions", "alpha_opt", "alpha_corr", "max_corr_iter", "episodes", "theta0",
)  # fmt: skip


def main(seed: int) -> None:
    native_cfg = default_config("dam2", "pfa", "sampled", seed=seed)
    native = run_config(native_cfg)
    algo = native_cfg["algorithm"]
    sets = [f"{k}={algo[k]}".replace(" ", "") for k in KEYS]
    sets += [
        f"algorithm.horizon={algo['horizon']}", f"max_steps={native.summary['samples']}",
        "eval_episodes=10", "domain.features=rbf", "domain.returns=average",
        f"domain.centres={[[c] for c in PAPER_CENTRES]}".replace(" ", ""),
        f"domain.widths={list(PAPER_WIDTHS)}".replace(" ", ""),
        "domain.variance=logistic", f"domain.tau={algo['tau']}",
    ]  # fmt: skip
    gym = run_config(apply_sets(default_config("gym:water-reservoir-v0", "pfa", "sampled",
                                               seed=seed), sets))  # fmt: skip

    run = from_dict(native_cfg)
    dom, cfg = run.domain, run.params
    _, structure = bindings.oracle(dom, cfg, "sampled")
    weights, Jref = reference_front(dom)

    def loss(theta: np.ndarray) -> float:
        J = np.asarray(bindings.evaluate(dom, theta, cfg, seed=seed, structure=structure))
        return metrics.loss(metrics.nondominated(J), Jref, weights)

    print(f"seed {seed}: native dam2 PFA loss {loss(native.result.theta):.4f} "
          f"({native.summary['samples']} samples); water-reservoir-v0 through the adapter "
          f"{loss(gym.result.theta):.4f} ({gym.summary['samples']} samples)")  # fmt: skip


if __name__ == "__main__":
    main(int(sys.argv[1]) if len(sys.argv) > 1 else 0)
