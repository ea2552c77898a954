"""The domain interface: a batched, stateless simulator with its metadata and what is its own.

A domain is a :class:`~mopg.simulator.Simulator` (``reset``/``step``, docs/methods.md §4) plus
metadata — ``n_obj``, ``utopia``/``antiutopia`` (or ``None``), its constructor ``options()`` (the
``domain`` section of a run's config), its own reference front when it has one in closed form or
as stored data (:meth:`Domain.reference_front`, ``None`` otherwise) and ``close()``. Optional
capabilities (closed forms, fast simulation paths, run state, ...) are the protocols of
:mod:`mopg.simulator`.

A domain knows nothing of the algorithms: which algorithms run on it, their defaults, its
oracles, evaluation and PMGA manifolds are bound in :mod:`mopg.experiments` (``defaults``,
``bindings``, ``manifolds``, ``references``).
"""

from __future__ import annotations

from typing import Any, Protocol, runtime_checkable

import numpy as np

from mopg.simulator import Simulator


@runtime_checkable
class Domain(Simulator, Protocol):
    """What every domain provides (see the module docstring)."""

    @property
    def utopia(self) -> np.ndarray | None: ...
    @property
    def antiutopia(self) -> np.ndarray | None: ...

    def options(self) -> dict[str, Any]:
        """The constructor options (the ``domain`` section of a run's config)."""
        ...

    def reference_front(self) -> tuple[np.ndarray, np.ndarray] | None:
        """``(weights, J)`` of the domain's own reference front, or ``None``."""
        ...

    def close(self) -> None: ...


class DomainBase:
    """Defaults of :class:`Domain`'s metadata methods: no options, no reference front of its
    own, nothing to close. A simulator for the generic bindings of :mod:`mopg.experiments` also
    defines ``policy(sigma=...)`` (a fixed-σ linear-Gaussian policy on its features) and, when
    it has closed forms, ``exact_structure`` and ``exact_oracle(structure)``
    (:class:`~mopg.simulator.ExactOracle`)."""

    #: constructor fields that are not run options (set by the library, not by ``--set``)
    hidden_options: tuple[str, ...] = ()

    def options(self) -> dict[str, Any]:
        return {}

    def reference_front(self) -> tuple[np.ndarray, np.ndarray] | None:
        return None

    def close(self) -> None:
        """Release simulator resources (nothing for numpy domains)."""
