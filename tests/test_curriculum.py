"""Laws of jaxloco.curriculum: levels move up and down, wrap randomly past the top; type blocks."""

from __future__ import annotations

import hypothesis.extra.numpy as hnp
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from jaxloco import terrain
from jaxloco.curriculum import assign_types, initial_levels, update_levels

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
