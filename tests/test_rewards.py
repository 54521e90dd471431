"""Laws of the per-foot edge-strike test behind the stumble penalty (``jaxloco.rewards``)."""

import numpy as np
from hypothesis import given
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from jaxloco import rewards

forces = hnp.arrays(np.float32, (3, 4, 3), elements=st.floats(-200.0, 200.0, width=32))


@given(forces, st.floats(0.01, 100.0))
def test_a_foot_strikes_when_its_force_is_mostly_horizontal_at_any_scale(W_f, scale):
    """striking_feet is |f_xy| > 5 |f_z| foot by foot (up to float rounding at the boundary),
    does not change when every force is scaled by the same positive factor, and stumble counts
    exactly the striking feet."""
    striking = np.asarray(rewards.striking_feet(W_f))
    assert striking.shape == (3, 4)
    f_xy = np.linalg.norm(W_f[..., :2].astype(np.float64), axis=-1)
    f_z = np.abs(W_f[..., 2].astype(np.float64))
    clear = np.abs(f_xy - 5.0 * f_z) > 1e-3 * (1.0 + f_xy)  # away from the boundary
    np.testing.assert_array_equal(striking[clear], (f_xy > 5.0 * f_z)[clear])
    scaled = np.asarray(rewards.striking_feet(W_f * np.float32(scale)))
    big = clear & (f_xy * min(scale, 1.0) > 1e-3)  # neither force near the 1e-6 floor
    np.testing.assert_array_equal(scaled[big], striking[big])
    np.testing.assert_array_equal(np.asarray(rewards.stumble(W_f)), striking.sum(-1))


def test_a_foot_without_force_or_pressed_straight_down_does_not_strike():
    W_f = np.zeros((4, 3), np.float32)
    W_f[1] = [0.0, 0.0, 80.0]  # standing on it
    W_f[2] = [30.0, 0.0, 0.0]  # pushed into a riser
    np.testing.assert_array_equal(np.asarray(rewards.striking_feet(W_f)),
                                  [False, False, True, False])
    assert float(rewards.stumble(W_f)) == 1.0
