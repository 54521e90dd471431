"""Environment steps per second of jaxloco's MJX environment, with what the step spends where.

Measures, on whatever device runs it, for each robot count and collision option:
  * policy steps/s of a jitted ``lax.scan`` of ``--steps`` vmapped ``env.step`` calls with random
    actions (4 physics substeps each), on the full curriculum grid with perception and domain
    randomization on: the protocol of MuJoCo Playground's raw-environment step benchmark
    (arXiv 2502.08844, https://github.com/google-deepmind/mujoco_playground: raw env, random
    actions, 20-step scan), so that the two can be compared as a ratio from one command;
  * JIT compile time of that scan;
  * peak device memory (GPU only);
  * the time of the perception and stability primitives alone (height scan + foot position map +
    ``cop_margin`` for the same batch), as a share of one env step.

usage: python bench/bench_env.py --num-envs 4096 8192 --collision feet feet+knees
       python bench/bench_env.py --num-envs 4096 --horizontal-scale 0.05 0.02 0.01

``--horizontal-scale`` rebuilds the terrain preset at each heightfield resolution (coarsest
first, so that each row's peak memory is its own): what the cell size costs the whole step
(``jaxloco.terrain``'s "Pits as built").
"""

from __future__ import annotations

import argparse
import dataclasses
import time

import jax
import jax.numpy as jnp

from jaxloco import env as env_lib
from jaxloco import footmap, frames, stability, terrain


def _timed(fn, *args, repeats: int):
    out = fn(*args)
    jax.block_until_ready(out)
    t = time.perf_counter()
    for _ in range(repeats):
        out = fn(*args)
    jax.block_until_ready(out)
    return (time.perf_counter() - t) / repeats, out


def primitives_time(env: env_lib.LocomotionEnv, state, repeats: int) -> float:
    """Seconds for the height scan, the foot map and cop_margin of a whole batch."""

    @jax.jit
    def prims(env, qpos, drift):
        quat = qpos[:, 3:7]
        yaw = frames.yaw_of(quat)
        scan = terrain.height_scan(env.grid, qpos[:, 0:3], yaw, env.scan_xy, drift=drift)
        q = qpos[:, env.index.qpos_adr]
        fmap = footmap.foot_map_from_joints(q, quat, env._scan_axes)
        feet_xy = jnp.broadcast_to(jnp.array([[0.18, -0.13], [0.18, 0.13], [-0.18, -0.13],
                                              [-0.18, 0.13]]), (qpos.shape[0], 4, 2))
        forces = jnp.abs(qpos[:, 7:11]) * 30.0
        margin = stability.cop_margin(feet_xy, forces)
        return scan, fmap, margin

    dt, _ = _timed(prims, env, state.data.qpos, state.params.heightmap_drift, repeats=repeats)
    return dt


def bench(num_envs: int, collision: str, steps: int, repeats: int, grid) -> dict:
    cfg = env_lib.EnvConfig(terrain_collision=collision)
    env = env_lib.LocomotionEnv(cfg, grid=grid)
    reset, _ = env_lib.vmapped(env)
    state = reset(jax.random.split(jax.random.PRNGKey(0), num_envs))
    jax.block_until_ready(state)

    @jax.jit
    def roll(env, state, key):
        def body(s, k):
            a = jax.random.uniform(k, (num_envs, 12), minval=-1.0, maxval=1.0)
            return jax.vmap(env.step)(s, a), ()

        return jax.lax.scan(body, state, jax.random.split(key, steps))[0]

    t = time.perf_counter()
    state = roll(env, state, jax.random.PRNGKey(1))
    jax.block_until_ready(state)
    compile_s = time.perf_counter() - t
    t = time.perf_counter()
    for i in range(repeats):
        state = roll(env, state, jax.random.PRNGKey(2 + i))
    jax.block_until_ready(state)
    dt = time.perf_counter() - t
    sps = repeats * steps * num_envs / dt
    step_s = dt / (repeats * steps)
    prim_s = primitives_time(env, state, repeats=20)
    mem = None
    stats = jax.devices()[0].memory_stats() or {}
    if "peak_bytes_in_use" in stats:
        mem = stats["peak_bytes_in_use"] / 2**30
    return dict(
        num_envs=num_envs,
        collision=collision,
        sps=sps,
        compile_s=compile_s,
        step_ms=1e3 * step_s,
        primitives_ms=1e3 * prim_s,
        primitives_share=prim_s / step_s,
        peak_gib=mem,
        terminated=float(jnp.mean(state.termination)),
    )


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--num-envs", type=int, nargs="+", default=[4096, 8192])
    p.add_argument("--collision", nargs="+", default=["feet"])
    p.add_argument("--steps", type=int, default=20)
    p.add_argument("--repeats", type=int, default=5)
    p.add_argument("--terrain", default="TRAINING", help="a TerrainConfig preset name")
    p.add_argument("--horizontal-scale", type=float, nargs="+", default=None,
                   help="heightfield resolutions (m) to rebuild the preset at (default: its own)")
    args = p.parse_args()
    preset = getattr(terrain, args.terrain)
    scales = sorted(args.horizontal_scale or [preset.horizontal_scale], reverse=True)
    rows = []
    for scale in scales:
        tcfg = dataclasses.replace(preset, horizontal_scale=scale)
        t = time.perf_counter()
        grid = terrain.build_grid(jax.random.PRNGKey(0), tcfg)
        jax.block_until_ready(grid.heights)
        print(f"device {jax.devices()[0].device_kind} jax {jax.__version__}; grid {args.terrain} "
              f"at {scale} m {tuple(grid.heights.shape)} ({grid.heights.nbytes / 2**20:.0f} MiB) "
              f"built in {time.perf_counter() - t:.1f}s", flush=True)
        for collision in args.collision:
            for n in args.num_envs:
                r = bench(n, collision, args.steps, args.repeats, grid) | {"scale": scale}
                rows.append(r)
                print(f"ENV_SPS jaxloco scale={scale} collision={collision} n={n} "
                      f"{r['sps']:.0f} (compile {r['compile_s']:.1f}s, step {r['step_ms']:.2f} ms, "
                      f"primitives {r['primitives_ms']:.3f} ms = "
                      f"{100 * r['primitives_share']:.1f}%, peak {r['peak_gib']} GiB)", flush=True)
    print("\n| cell m | robots | collision | policy steps/s | compile s | step ms "
          "| primitives ms (share) | peak GiB |\n|---|---|---|---:|---:|---:|---:|---:|")
    for r in rows:
        mem = "n/a" if r["peak_gib"] is None else f"{r['peak_gib']:.1f}"
        print(f"| {r['scale']} | {r['num_envs']} | {r['collision']} | {r['sps']:,.0f} "
              f"| {r['compile_s']:.1f} | {r['step_ms']:.2f} "
              f"| {r['primitives_ms']:.3f} ({100 * r['primitives_share']:.1f}%) | {mem} |")


if __name__ == "__main__":
    main()
