"""The warm-start tree of RA's chains (``mopg.simplex.warm_start_tree``)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mopg.simplex import simplex_grid, warm_start_tree


@settings(max_examples=60, deadline=None)
@given(q=st.integers(2, 4), divisions=st.integers(1, 8), data=st.data())
def test_every_point_hangs_one_grid_step_nearer_the_root_vertex(
    q: int, divisions: int, data
) -> None:
    """One root (the vertex ``e_root``); each other point's parent is a grid neighbour (one unit
    moved) with one more unit on ``root``, so following parents reaches the vertex in exactly
    ``divisions·(1 − λ_root)`` steps and the tree has no cycle."""
    root = data.draw(st.integers(0, q - 1))
    grid = np.rint(simplex_grid(q, divisions) * divisions).astype(int)
    parents = warm_start_tree(q, divisions, root)
    assert parents.shape == (len(grid),)
    roots = np.flatnonzero(parents < 0)
    assert roots.size == 1 and grid[roots[0], root] == divisions
    for i in range(len(grid)):
        if parents[i] < 0:
            continue
        step = grid[parents[i]] - grid[i]
        assert step[root] == 1 and np.abs(step).sum() == 2
        j = i
        for _ in range(divisions - grid[i, root]):
            j = parents[j]
        assert j == roots[0]


def test_the_parent_takes_its_unit_from_the_largest_other_weight() -> None:
    parents = warm_start_tree(3, 4, 2)
    grid = np.rint(simplex_grid(3, 4) * 4).astype(int)
    where = {tuple(c): i for i, c in enumerate(grid.tolist())}
    assert parents[where[(1, 3, 0)]] == where[(1, 2, 1)]
    assert parents[where[(2, 2, 0)]] == where[(1, 2, 1)]  # a tie: the lowest index gives
    assert parents[where[(0, 0, 4)]] == -1


def test_a_root_outside_the_objectives_is_refused() -> None:
    with pytest.raises(ValueError, match="root must be an objective 1 to 3, got 4"):
        warm_start_tree(3, 4, 3)


def test_a_run_with_a_root_beyond_the_objectives_is_refused_before_any_step():
    from mopg.experiments.configs import resolve
    from mopg.experiments.runner import run

    rc = resolve("dam3", "ra", setting="sampled", seed=0,
                 sets=("warm_start=neighbour", "root=4", "max_iter=1"))  # fmt: skip
    with pytest.raises(ValueError, match="root must be an objective 1 to 3, got 4"):
        run(rc)
