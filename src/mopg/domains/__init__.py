"""Domains: batched simulators implementing :class:`mopg.domains.base.Domain`, found by name.

Built-in names: ``lqgQ`` (the Q-objective LQG, ``Q >= 2``, docs/methods.md §1), ``damQ`` (the
Q-objective water reservoir, ``Q`` in 2, 3, 4, §2) and ``gym:ENV_ID`` (a registered MO-Gymnasium
environment with a continuous action space, :mod:`mopg.domains.gym`; needs
``pip install 'mopg[gym]'``). Any other domain is added with :func:`register_domain`.
"""

from __future__ import annotations

import re
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from mopg.domains.base import Domain, DomainBase
from mopg.domains.gym import GymDomain, make_gym_domain
from mopg.domains.lqg import LQG, UnstableGainError
from mopg.domains.reservoir import Reservoir

__all__ = [
    "LQG",
    "Domain",
    "DomainBase",
    "GymDomain",
    "Reservoir",
    "UnstableGainError",
    "domain_class",
    "domain_names",
    "make_domain",
    "register_domain",
    "unregister_domain",
]


@dataclass(frozen=True)
class _Family:
    pattern: re.Pattern[str]
    build: Callable[..., Any]
    describe: str
    cls: type | None


_FAMILIES: dict[str, _Family] = {}


def register_domain(
    family: str,
    pattern: str,
    build: Callable[..., Domain],
    describe: str,
    cls: type | None = None,
) -> None:
    """Make the names that fully match the regular expression ``pattern`` buildable.

    ``build(match, **options)`` returns the domain for a matched name (``match`` the
    :class:`re.Match`, ``options`` the domain's constructor options) and raises ``ValueError`` for
    a name it refuses; ``describe`` is shown in the list of valid domains; ``cls`` is the class of
    the domains it builds (their options and the algorithms that run on them are known from it
    before one is built; ``None``: found by building one with no options). Registering a family
    name again replaces it.
    """
    _FAMILIES[family] = _Family(re.compile(pattern), build, describe, cls)


def unregister_domain(family: str) -> None:
    """Remove a family added with :func:`register_domain` (a no-op for an unknown name)."""
    _FAMILIES.pop(family, None)


def domain_names() -> str:
    """Human-readable list of the accepted domain names, for error messages."""
    return ", ".join(f.describe for f in _FAMILIES.values())


def _family(name: str) -> tuple[_Family, re.Match[str]]:
    """The registered family whose pattern ``name`` fully matches, with the match."""
    for family in _FAMILIES.values():
        m = family.pattern.fullmatch(name)
        if m:
            return family, m
    raise ValueError(f"unknown domain {name!r}; valid domains: {domain_names()}")


def domain_class(name: str) -> type:
    """The class of the domain called ``name`` (validated like :func:`make_domain`)."""
    family, _ = _family(name)
    if family.cls is not None:
        return family.cls
    domain = make_domain(name)
    domain.close()
    return type(domain)


def make_domain(name: str, **options: Any) -> Domain:
    """Build the domain called ``name`` with keyword ``options``; an unknown name is an error."""
    family, m = _family(name)
    try:
        return family.build(m, **options)
    except TypeError as exc:  # an option the constructor does not take
        raise ValueError(f"invalid option for domain {name!r}: {exc}") from None


def _lqg(m: re.Match[str], **options: Any) -> LQG:
    return LQG(q=int(m.group(1)), name=m.group(0), **options)  # the pattern admits Q >= 2


def _dam(m: re.Match[str], **options: Any) -> Reservoir:
    return Reservoir(q=int(m.group(1)), name=m.group(0), **options)


def _gym(m: re.Match[str], **options: Any) -> Domain:
    return make_gym_domain(m.group(0), **options)


register_domain("lqg", r"lqg([2-9]|[1-9]\d+)", _lqg, "lqgQ (Q >= 2, e.g. lqg2, lqg3)", LQG)
register_domain("dam", r"dam([234])", _dam, "dam2, dam3, dam4", Reservoir)
register_domain(
    "gym", r"gym:(.+)", _gym,
    "gym:ENV_ID (an MO-Gymnasium environment with a continuous action space)", GymDomain,
)  # fmt: skip
