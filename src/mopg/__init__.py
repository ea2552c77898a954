"""mopg: multi-objective policy gradient (RA, PFA, PMGA) with exact and sampled oracles.

``mopg.load_policies(RUN_DIR)`` returns the policies of a gym run as callables ``obs -> action``
(:func:`mopg.loading.load_policies`; imported on first use, so that ``import mopg`` stays light).
"""

from __future__ import annotations

from typing import Any

__version__ = "0.1.0"

__all__ = ["__version__", "load_policies"]


def __getattr__(name: str) -> Any:
    if name == "load_policies":
        from mopg.loading import load_policies  # deferred: it imports the experiments stack

        return load_policies
    raise AttributeError(f"module 'mopg' has no attribute {name!r}")
