"""Snapshot of run results, to check that a refactor changes no number.

``python benchmarks/snapshot.py write FILE`` runs a fixed list of small configurations (every
domain family x algorithm x setting, budgets cut so the whole list takes a few minutes) through
the public runner and records, for each, the summary numbers and SHA-256 digests of the returned
front ``J`` and policies ``theta``; ``python benchmarks/snapshot.py check FILE`` runs the list
again and reports every difference. Keys renamed between versions are looked up through
``RENAMED`` so an old snapshot still checks against new config names.
"""

from __future__ import annotations

import hashlib
import json
import sys
import time

import numpy as np

from mopg.experiments.configs import apply_sets, default_config
from mopg.experiments.runner import run_config

#: old config key -> new config key (a key absent from the config is tried under its new name)
RENAMED = {"normalize": "unit_gradients", "normalise": "reward_scale"}

CASES: list[tuple[str, str, str, list[str]]] = [
    ("lqg2", "ws", "exact", []),
    ("lqg2", "ra", "exact", []),
    ("lqg3", "ra", "exact", []),
    ("lqg2", "pfa", "exact", []),
    ("lqg3", "pfa", "exact", []),
    ("lqg2", "pmga", "exact", []),
    ("lqg3", "pmga", "exact", []),
    ("lqg2", "ra", "sampled", []),
    ("lqg2", "pfa", "sampled", []),
    ("lqg3", "ws", "exact", ["divisions=10"]),
    ("lqg2", "ra", "exact", ["directions=7", "max_iter=300"]),
    ("lqg3", "ra", "exact", ["directions=4", "max_iter=200"]),
    ("lqg2", "pfa", "exact", ["max_points=60"]),
    ("lqg3", "pfa", "exact", ["max_points=40"]),
    ("lqg2", "ra", "sampled", ["directions=5", "max_iter=20"]),
    ("lqg3", "ra", "sampled", ["directions=3", "max_iter=10"]),
    ("lqg2", "pfa", "sampled", ["max_points=30"]),
    ("lqg3", "pfa", "sampled", ["max_points=10", "max_opt_iter=50"]),
    ("lqg2", "pmga", "exact", ["iterations=6"]),
    ("lqg3", "pmga", "exact", ["iterations=3"]),
    ("lqg2", "pmga", "sampled", ["iterations=8"]),
    ("lqg3", "pmga", "sampled", ["iterations=5"]),
    ("dam2", "ra", "sampled", ["directions=4", "max_iter=4", "eval_episodes=300"]),
    ("dam3", "ra", "sampled", ["directions=3", "max_iter=3", "eval_episodes=300"]),
    ("dam2", "pfa", "sampled", ["max_opt_iter=5", "max_points=8", "eval_episodes=300"]),
    ("dam3", "pfa", "sampled", ["max_opt_iter=5", "max_points=8", "eval_episodes=300"]),
    ("dam2", "pmga", "sampled", ["iterations=3", "eval_episodes=100"]),
    ("dam3", "pmga", "sampled", ["iterations=2", "eval_episodes=100"]),
    ("dam2", "fqi", "sampled", ["n_samples=500", "n_iterations=3", "weight_divisions=2",
                                "eval_episodes=200", "n_estimators=5", "n_jobs=1"]),
    ("dam2", "mofqi", "sampled", ["n_samples=500", "n_iterations=3", "weight_divisions=2",
                                  "n_tuples=2000", "eval_episodes=200", "n_estimators=5",
                                  "n_jobs=1"]),
    ("gym:water-reservoir-v0", "ra", "sampled", ["directions=3", "max_iter=3", "episodes=20",
                                                  "eval_episodes=50"]),
    ("gym:water-reservoir-v0", "pfa", "sampled", ["max_opt_iter=3", "max_points=5",
                                                   "episodes=20", "eval_episodes=50"]),
]  # fmt: skip

NUMBERS = ("loss", "hypervolume", "igd", "iterations", "samples", "solutions", "points_written")


def _digest(a: np.ndarray) -> str:
    return hashlib.sha256(np.ascontiguousarray(a, dtype=float).tobytes()).hexdigest()[:16]


def _sets(config: dict, sets: list[str]) -> list[str]:
    out = []
    for s in sets:
        key, value = s.split("=", 1)
        if key not in config["algorithm"] and key not in config["domain"] and key in RENAMED:
            key = RENAMED[key]
        out.append(f"{key}={value}")
    return out


def snapshot() -> dict[str, dict]:
    out = {}
    for domain, algorithm, setting, sets in CASES:
        name = f"{domain} {algorithm} {setting} {' '.join(sets)}"
        t0 = time.perf_counter()
        config = default_config(domain, algorithm, setting, seed=3)
        run = run_config(apply_sets(config, _sets(config, sets)))
        rec = {k: run.summary.get(k) for k in NUMBERS}
        rec["J"] = _digest(run.result.J)
        rec["theta"] = _digest(run.result.theta)
        out[name] = rec
        print(f"{name}: {time.perf_counter() - t0:.1f} s", file=sys.stderr)
    return out


def main() -> int:
    mode, path = sys.argv[1], sys.argv[2]
    snap = snapshot()
    if mode == "write":
        with open(path, "w") as fh:
            json.dump(snap, fh, indent=1)
        return 0
    with open(path) as fh:
        ref = json.load(fh)
    bad = 0
    for name, rec in ref.items():
        got = snap.get(name)
        if got != rec:
            bad += 1
            print(f"DIFF {name}\n  was {rec}\n  now {got}")
    print(f"{len(ref) - bad} same, {bad} different")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
