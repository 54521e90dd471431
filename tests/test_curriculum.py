"""Laws of jaxloco.curriculum: levels move up and down, wrap randomly past the top; type blocks;
the per-type statistics training logs."""

from __future__ import annotations

import hypothesis.extra.numpy as hnp
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from jaxloco import terrain
from jaxloco.curriculum import (
    assign_types,
    initial_levels,
    level_moves,
    stats_by_type,
    type_groups,
    update_levels,
)

KEY = jax.random.key(0)
L, TILE = 10, 8.0


def update(levels, walked, commanded, key=KEY):
    return update_levels(
        key,
        jnp.asarray(levels),
        jnp.asarray(walked, jnp.float32),
        jnp.asarray(commanded, jnp.float32),
        tile_size=TILE,
        num_levels=L,
    )


def test_walking_past_half_a_tile_moves_up():
    # 4.1 m > 8 / 2 moves up even when the command asked for 20 m (legged_gym checks up first).
    np.testing.assert_array_equal(update([0, 4, 8], [4.1, 6.0, 4.1], [20.0, 8.0, 1.0]), [1, 5, 9])


def test_walking_less_than_half_the_command_moves_down_to_zero_at_least():
    # walked 1 m of a commanded 10 m: 1 < 5 -> down; level 0 stays at 0.
    np.testing.assert_array_equal(update([5, 1, 0], [1.0, 0.0, 2.0], [10.0, 10.0, 10.0]), [4, 0, 0])


def test_in_between_stays():
    # walked 3 m: not > 4 (up), not < 0.5 * 4 = 2 (down).
    np.testing.assert_array_equal(update([3, 0, 9], [3.0, 3.0, 3.0], [4.0, 4.0, 4.0]), [3, 0, 9])
    # exactly half a tile is not "farther than" half a tile
    assert int(update(2, 4.0, 0.0)) == 2


def test_past_the_top_goes_to_a_random_level():
    n = 2000
    new = np.asarray(update(np.full(n, L - 1), np.full(n, 6.0), np.full(n, 8.0)))
    assert new.min() >= 0 and new.max() <= L - 1
    counts = np.bincount(new, minlength=L)
    assert (counts > n / L * 0.6).all()  # roughly uniform over all levels
    again = np.asarray(update(np.full(n, L - 1), np.full(n, 6.0), np.full(n, 8.0)))
    np.testing.assert_array_equal(new, again)  # deterministic by key


@given(
    hnp.arrays(np.int32, (16,), elements=st.integers(0, L - 1)),
    hnp.arrays(np.float32, (16,), elements=st.floats(0, 20, width=32)),
    hnp.arrays(np.float32, (16,), elements=st.floats(0, 20, width=32)),
)
def test_levels_move_at_most_one_unless_wrapped(levels, walked, commanded):
    new = np.asarray(update(levels, walked, commanded))
    assert new.dtype == np.int32 and ((new >= 0) & (new < L)).all()
    up = walked > TILE / 2
    wrapped = up & (levels == L - 1)
    step = new - levels
    np.testing.assert_array_equal(step[up & ~wrapped], 1)
    down = ~up & (walked < 0.5 * commanded)
    np.testing.assert_array_equal(new[down], np.maximum(levels[down] - 1, 0))
    np.testing.assert_array_equal(step[~up & ~down], 0)


def test_batched_and_vmappable():
    levels = jnp.full((3, 5), 4)
    walked = jnp.linspace(0, 10, 15).reshape(3, 5)
    out = update(levels, walked, jnp.full((), 8.0))
    assert out.shape == (3, 5)
    keys = jax.random.split(KEY, 3)
    f = jax.vmap(lambda k, lv, w: update_levels(k, lv, w, 8.0, tile_size=TILE, num_levels=L))
    np.testing.assert_array_equal(f(keys, levels, walked), out)
    assert terrain.update_levels is update_levels  # re-exported


def test_bad_arguments_fail():
    with pytest.raises(ValueError, match="num_levels"):
        update_levels(KEY, 0, 1.0, 1.0, tile_size=TILE, num_levels=0)
    with pytest.raises(ValueError, match="batch axes"):
        update(np.zeros(3, np.int32), np.zeros(4), np.zeros(3))


@pytest.mark.parametrize("num_envs", [0, 1, 7, 4096])
def test_types_assigned_in_proportion_and_blocks(num_envs):
    w = np.asarray(terrain.TRAINING.proportions)
    types = assign_types(num_envs, w)
    assert types.shape == (num_envs,) and types.dtype == np.int32
    assert (np.diff(types) >= 0).all()
    counts = np.bincount(types, minlength=w.size)
    assert counts.sum() == num_envs
    assert (np.abs(counts - num_envs * w / w.sum()) < 1).all()


def test_assign_types_rejects_bad_weights():
    with pytest.raises(ValueError, match="proportions"):
        assign_types(4, [0.0, 0.0])


def test_initial_levels_range():
    lv = np.asarray(initial_levels(KEY, (1000,), 5))
    assert lv.min() == 0 and lv.max() == 5


def test_level_moves_is_the_verdict_update_levels_applies():
    walked = jnp.array([4.1, 3.0, 1.0, 0.0])
    commanded = jnp.array([20.0, 4.0, 10.0, 0.0])
    up, down = level_moves(walked, commanded, tile_size=TILE)
    # 4.1 > 4: up (even below half the command); 3 m of 4: neither; 1 < 5: down; 0 of 0: neither
    assert up.tolist() == [True, False, False, False]
    assert down.tolist() == [False, False, True, False]
    levels = jnp.array([3, 3, 3, 3])
    np.testing.assert_array_equal(update(levels, walked, commanded),
                                  levels + up.astype(int) - down.astype(int))


def test_type_groups_pool_the_columns_of_one_name():
    names, group = type_groups(["flat", "stones", "flat", "gaps"])
    assert names == ("flat", "stones", "gaps") and group.tolist() == [0, 1, 0, 2]
    assert group.dtype == np.int32
    with pytest.raises(ValueError, match="type_names"):
        type_groups([])


def test_stats_by_type_by_hand():
    # Columns flat, stones, flat, gaps, pits -> types flat (columns 0, 2), stones, gaps, pits.
    # Two steps (rows) of five robots (columns of the arrays), on grid columns 0 1 2 1 3.
    names, group = type_groups(["flat", "stones", "flat", "gaps", "pits"])
    col = jnp.array([[0, 1, 2, 1, 3], [0, 1, 2, 1, 3]])
    level = jnp.array([[2, 1, 4, 0, 7], [3, 1, 4, 0, 7]])
    reset = jnp.array([[0, 1, 0, 0, 0], [1, 0, 1, 1, 0]])
    up = jnp.array([[1, 0, 0, 0, 0], [1, 0, 0, 0, 0]])  # robot 0's first 1: no reset, ignored
    down = jnp.array([[0, 1, 0, 0, 0], [0, 0, 0, 1, 0]])
    s = stats_by_type(col, level, reset, up, down, group, len(names))
    # flat: levels 2, 4, 3, 4 -> 13 / 4 = 3.25; resets at (1, 0) and (1, 2): 2, one of them up
    #   -> promoted 1 / 2, demoted 0 / 2.
    # stones: levels 1, 0, 1, 0 -> 0.5; resets at (0, 1) and (1, 3), both down -> 0 and 1.
    # gaps: levels 7, 7 -> 7; no reset -> NaN shares. pits: no robot -> NaN level and shares.
    nan = np.nan
    np.testing.assert_allclose(s.level, [3.25, 0.5, 7.0, nan])
    np.testing.assert_allclose(s.promoted, [0.5, 0.0, nan, nan])
    np.testing.assert_allclose(s.demoted, [0.0, 1.0, nan, nan])
    np.testing.assert_array_equal(s.samples, [4, 4, 2, 0])
    np.testing.assert_array_equal(s.resets, [2, 2, 0, 0])
    assert all(x.shape == (4,) and x.dtype == jnp.float32 for x in s)
    # the same under jit (fixed sizes: the number of types is static)
    f = jax.jit(stats_by_type, static_argnums=6)
    for a, b in zip(f(col, level, reset, up, down, group, len(names)), s, strict=True):
        np.testing.assert_array_equal(a, b)
