"""Domains: batched simulators with metadata and, where known, a reference front.

Names: ``lqgQ`` (the Q-objective LQG of SPEC §1, ``Q >= 2``) and ``damQ`` (the Q-objective water
reservoir of SPEC §2, ``Q`` in 2, 3, 4).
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
DOMAIN_PATTERNS = "lqgQ (Q >= 2, e.g. lqg2, lqg3), dam2, dam3, dam4"

_LQG = re.compile(r"^lqg(\d+)$")
_DAM = re.compile(r"^dam([234])$")


def domain_family(name: str) -> tuple[str, int]:
    """``('lqg', q)`` for a valid domain name; ``ValueError`` naming the valid choices otherwise."""
    m = _LQG.match(name)
    if m and int(m.group(1)) >= 2:
        return "lqg", int(m.group(1))
    m = _DAM.match(name)
    if m:
        return "dam", int(m.group(1))
    raise ValueError(f"unknown domain {name!r}; valid domains: {DOMAIN_PATTERNS}")


def make_domain(name: str, **options: Any) -> LQG | Reservoir:
    """Build the domain called ``name`` with keyword ``options`` (its dataclass fields)."""
    family, q = domain_family(name)
    if family == "lqg":
        return LQG(q=q, name=name, **options)
    if family == "dam":
        return Reservoir(q=q, name=name, **options)
    raise AssertionError(family)  # pragma: no cover
