"""Tests of ``jaxloco.randomization``: the sampled parameters stay in the paper's ranges, a row
that is off gives the nominal value, the delay's whole substeps are equally likely, and the
restitution-to-damping map inverts the damped oscillator's restitution law."""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
from hypothesis import given
from hypothesis import strategies as st

from jaxloco import randomization as R

SIM_DT = 0.005
NBODY = 6
ROBOT_BODIES = np.array([False, True, True, True, True, True])


def _sample(config, n=4000, seed=0):
    keys = jax.random.split(jax.random.PRNGKey(seed), n)
    return jax.vmap(
        lambda k: R.sample_params(k, config, nbody=NBODY, robot_bodies=ROBOT_BODIES,
                                  sim_dt=SIM_DT, default_friction=0.8)
    )(keys)


def test_law_every_sampled_row_lies_in_its_range():
    cfg = R.RandomizationConfig()
    p = _sample(cfg)

    def inside(x, rng):
        x = np.asarray(x)
        return bool(np.all(x >= rng[0] - 1e-6) and np.all(x <= rng[1] + 1e-6))

    assert inside(p.friction, cfg.friction)
    assert inside(p.payload, cfg.payload_kg)
    assert inside(p.motor_strength, cfg.motor_strength)
    assert inside(p.kp_scale, cfg.kp_scale) and inside(p.kd_scale, cfg.kd_scale)
    assert inside(p.com_shift, (-cfg.com_shift_m, cfg.com_shift_m))
    assert inside(p.heightmap_drift, (-cfg.heightmap_drift_m, cfg.heightmap_drift_m))
    assert inside(p.mass_scale[:, 1:], cfg.link_mass_scale)
    np.testing.assert_array_equal(p.mass_scale[:, 0], 1.0)  # the world is never scaled
    # restitution in [0, 0.8] maps to damping ratios in [zeta(0.8), 1]
    lo = float(R.restitution_to_damping_ratio(jnp.float32(cfg.restitution[1])))
    assert inside(p.damping_ratio, (lo, 1.0))
    # and the draws are spread over the range, not stuck at one value
    assert float(np.std(np.asarray(p.friction))) > 0.15


def test_law_a_row_that_is_off_gives_the_nominal_value():
    p = _sample(R.NO_RANDOMIZATION, n=8)
    nominal = R.nominal_params(NBODY, default_friction=0.8)
    for got, want in zip(jax.tree.leaves(p), jax.tree.leaves(nominal), strict=True):
        np.testing.assert_allclose(np.asarray(got), np.broadcast_to(np.asarray(want), got.shape))


def test_law_delay_whole_substeps_are_equally_likely_ends_included():
    """[0, 40] ms at 5 ms substeps: 0..8, each with probability 1/9 (rounding a uniform delay
    would give 0 and 8 half that)."""
    n = 18000
    p = _sample(R.RandomizationConfig(), n=n)
    counts = np.bincount(np.asarray(p.delay), minlength=10)
    assert counts[9:].sum() == 0
    expected = n / 9
    # 5 standard deviations of a binomial count: fails only if the ends are under-weighted
    sigma = np.sqrt(n * (1 / 9) * (8 / 9))
    assert np.all(np.abs(counts[:9] - expected) < 5 * sigma), counts


@given(st.floats(0.0, 0.06))
def test_law_a_point_delay_range_gives_that_delay_in_substeps(delay_s):
    cfg = dataclasses.replace(R.NO_RANDOMIZATION, action_delay_s=(delay_s, delay_s))
    p = _sample(cfg, n=4, seed=1)
    want = int(R.delay_substeps(jnp.float32(delay_s), SIM_DT))
    np.testing.assert_array_equal(np.asarray(p.delay), want)


@given(st.floats(0.0, 0.95))
def test_law_damping_ratio_inverts_the_restitution_of_a_damped_oscillator(e):
    zeta = float(R.restitution_to_damping_ratio(jnp.float32(e)))
    assert 0.0 < zeta <= 1.0
    if e > 1e-3:
        back = np.exp(-zeta * np.pi / np.sqrt(1.0 - zeta**2))
        np.testing.assert_allclose(back, e, rtol=1e-3, atol=1e-5)
    else:
        assert zeta > 0.9  # no bounce: (nearly) critical damping


def test_worked_example_restitution_ends():
    assert float(R.restitution_to_damping_ratio(jnp.float32(0.0))) == 1.0
    np.testing.assert_allclose(float(R.restitution_to_damping_ratio(jnp.float32(0.8))), 0.071,
                               atol=5e-4)
