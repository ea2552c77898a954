"""The reference front each domain's losses are measured against (docs/methods.md §10, §12).

A domain's own front — a closed form (the LQG's exact weighted-sum front) or stored data — is
:meth:`~mopg.domains.base.Domain.reference_front`; a front that needs an algorithm to compute is
bound here: the reservoir's is the stochastic dynamic programming front, computed once and cached
on disk (docs/sdp.md). Dispatched on the domain's class, like :mod:`mopg.experiments.defaults`.
"""

from __future__ import annotations

import functools
from typing import Any

import numpy as np

from mopg.domains.reservoir import Reservoir


@functools.singledispatch
def reference_front(domain: Any) -> tuple[np.ndarray, np.ndarray] | None:
    """``(weights, J)`` of the reference front of ``domain``, or ``None`` when none is known."""
    return domain.reference_front()


@reference_front.register
def _(domain: Reservoir) -> tuple[np.ndarray, np.ndarray]:
    """The SDP front (docs/methods.md §10), cached on disk."""
    from mopg.algorithms.sdp import reference_front as sdp_reference  # deferred: scipy.sparse

    return sdp_reference(domain)
