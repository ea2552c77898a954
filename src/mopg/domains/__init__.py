"""Domains: batched simulators with metadata and, where known, a reference front.

Names: ``lqgQ`` (the Q-objective LQG of SPEC §1, ``Q >= 2``), ``damQ`` (the Q-objective water
reservoir of SPEC §2, ``Q`` in 2, 3, 4) and ``gym:ENV_ID`` (a registered MO-Gymnasium environment
with a continuous action space, :mod:`mopg.domains.gym`; needs ``pip install 'mopg[gym]'``).
"""

from __future__ import annotations

import re
from typing import Any

from mopg.domains.lqg import LQG, UnstableGainError
from mopg.domains.reservoir import Reservoir

__all__ = [
    "DOMAIN_PATTERNS",
    "LQG",
    "Reservoir",
    "UnstableGainError",
    "domain_family",
    "make_domain",
]

#: Human-readable list of accepted domain names, used in error messages.
DOMAIN_PATTERNS = (
    "lqgQ (Q >= 2, e.g. lqg2, lqg3), dam2, dam3, dam4, "
    "gym:ENV_ID (an MO-Gymnasium environment with a continuous action space)"
)

_LQG = re.compile(r"^lqg(\d+)$")
_DAM = re.compile(r"^dam([234])$")


def domain_family(name: str) -> tuple[str, int]:
    """``(family, q)`` for a valid domain name; ``ValueError`` naming the valid choices otherwise.

    ``gym:ENV_ID`` names are validated by building the domain (one probe environment).
    """
    if name.startswith("gym:"):
        from mopg.domains.gym import make_gym_domain

        return "gym", make_gym_domain(name).n_obj
    m = _LQG.match(name)
    if m and int(m.group(1)) >= 2:
        return "lqg", int(m.group(1))
    m = _DAM.match(name)
    if m:
        return "dam", int(m.group(1))
    raise ValueError(f"unknown domain {name!r}; valid domains: {DOMAIN_PATTERNS}")


def make_domain(name: str, **options: Any) -> Any:
    """Build the domain called ``name`` with keyword ``options`` (its dataclass fields)."""
    if name.startswith("gym:"):
        from mopg.domains.gym import make_gym_domain

        return make_gym_domain(name, **options)
    family, q = domain_family(name)
    if family == "lqg":
        return LQG(q=q, name=name, **options)
    if family == "dam":
        return Reservoir(q=q, name=name, **options)
    raise AssertionError(family)  # pragma: no cover
