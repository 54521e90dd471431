"""Left-right symmetry of the simulated robot: a standing robot given zero actions on flat ground.

    python examples/symmetry_check.py                        # 64 random spawn offsets
    python examples/symmetry_check.py --offsets 0 0 0 0.025  # two spawn points, (dx, dy) pairs
    python examples/symmetry_check.py --solver-iterations 10

The robot is left-right symmetric and so are its spawn pose and zero actions; only the contacts
with the heightfield's cells can tell left from right. For each spawn point (an offset in m from
the flat tile's centre, no randomization, no noise, facing +x) it prints the front feet's normal
force difference FR - FL at the first impact (N), the yaw (rad) and sideways drift (mm) after
``--steps`` control steps, and the sum of the front hip angles (mrad, 0 when mirrored); then their
means and standard errors over the points. A bias of the simulation shows as means away from 0.
"""

from __future__ import annotations

import argparse

import jax
import jax.numpy as jnp
import numpy as np
from mujoco import mjx

from jaxloco import frames, randomization, terrain
from jaxloco.env import EnvConfig, LocomotionEnv

_IMPACT_STEP = 11  # control steps after the spawn: the feet have just landed (0.22 s)


def _robot_outcomes(env: LocomotionEnv, offsets: np.ndarray, steps: int) -> dict:
    """``(P,)`` arrays of the four figures for ``offsets (P, 2)`` m."""
    s0 = env.reset(jax.random.PRNGKey(0))

    def rollout(offset):
        state = s0.replace(data=s0.data.replace(qpos=s0.data.qpos.at[0:2].add(offset)))

        def body(state, _):
            state = env.step(state, jnp.zeros(12))
            return state, env.measure(state).W_f_feet[:, 2]

        state, f_z = jax.lax.scan(body, state, None, length=steps)
        q = state.data.qpos
        return dict(impact_force_n=f_z[_IMPACT_STEP - 1, 0] - f_z[_IMPACT_STEP - 1, 1],
                    yaw_rad=frames.yaw_of(q[3:7]),
                    drift_mm=1000.0 * (q[1] - s0.data.qpos[1] - offset[1]),
                    hips_mrad=1000.0 * (q[env.index.qpos_adr[0]] + q[env.index.qpos_adr[3]]))

    out = jax.jit(jax.vmap(rollout))(jnp.asarray(offsets, jnp.float32))
    return {k: np.asarray(v) for k, v in out.items()}


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("--points", type=int, default=64, help="random spawn offsets")
    p.add_argument("--extent", type=float, default=0.5, help="m, offsets uniform in [0, extent)^2")
    p.add_argument("--offsets", type=float, nargs="+", default=None,
                   help="explicit (dx, dy) pairs in m instead of random ones")
    p.add_argument("--steps", type=int, default=100, help="control steps (0.02 s each)")
    p.add_argument("--solver-iterations", type=int, default=None,
                   help="MuJoCo solver iterations (default: the robot model's)")
    p.add_argument("--seed", type=int, default=0)
    args = p.parse_args(argv)
    if args.offsets is not None and len(args.offsets) % 2:
        p.error(f"--offsets takes (dx, dy) pairs; got {len(args.offsets)} numbers")
    if args.steps < _IMPACT_STEP:
        p.error(f"--steps must be at least {_IMPACT_STEP}; got {args.steps}")

    cfg = EnvConfig(terrain=terrain.FLAT, randomization=randomization.NO_RANDOMIZATION,
                    noise=None, spawn_xy_range=0.0, spawn_yaw_range=0.0)
    env = LocomotionEnv(cfg)
    if args.solver_iterations is not None:
        env.mj_model.opt.iterations = args.solver_iterations
        env.model = mjx.put_model(env.mj_model, impl="jax")
    if args.offsets is not None:
        offsets = np.asarray(args.offsets, np.float32).reshape(-1, 2)
    else:
        rng = np.random.default_rng(args.seed)
        offsets = rng.uniform(0.0, args.extent, (args.points, 2)).astype(np.float32)
    out = _robot_outcomes(env, offsets, args.steps)

    names = {"impact_force_n": "impact Fz FR-FL, N", "yaw_rad": "yaw, rad",
             "drift_mm": "drift to the left, mm", "hips_mrad": "front hips summed, mrad"}
    print(f"solver iterations {env.mj_model.opt.iterations}, {len(offsets)} spawn points, "
          f"{args.steps} control steps")
    if len(offsets) <= 8:
        for i, (dx, dy) in enumerate(offsets):
            print(f"offset ({dx:+.4f}, {dy:+.4f}) m: " + ", ".join(
                f"{name} {out[k][i]:+.4f}" for k, name in names.items()))
    for k, name in names.items():
        v = out[k]
        se = v.std(ddof=1) / np.sqrt(len(v)) if len(v) > 1 else float("nan")
        print(f"{name}: mean {v.mean():+.4f}, standard error {se:.4f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
