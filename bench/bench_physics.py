"""Physics throughput of the A1 model in MJX (impl="jax") on a random heightfield.

For each terrain-collision option (``jaxloco.robot.TERRAIN_COLLISION``) and heightfield resolution,
this builds the model on a random heightfield (uniform noise, 0.1 m peak to peak), puts it on the
device, and times one jitted ``lax.scan`` of ``--steps`` policy steps over ``--num-envs`` robots
(``jax.vmap``). A policy step is what the environment does: uniform random actions in [-1, 1], then
4 physics steps of 5 ms, each with the PD law (Kp 40, Kd 1, scale 0.25) computed in JAX, then the
foot contact forces and the thigh/calf collision count read from the contact solution.

Reported per configuration: the static contact slots (``ncon``) and constraint rows (``nefc``)
MJX allocates, the JIT compile time, the run time of the compiled scan (best of ``--repeats``),
policy steps/s (robots x steps / run time), and on a GPU the peak device memory.

Usage::

    python bench/bench_physics.py                         # 4096 robots, 100 steps (GPU)
    python bench/bench_physics.py --num-envs 64 --steps 10 --out bench/results/physics.md
"""

from __future__ import annotations

import argparse
import datetime
import platform
import time

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from mujoco import mjx

from jaxloco import robot

SUBSTEPS = 4
ROUGHNESS_M = 0.1  # peak-to-peak heightfield noise (legged_gym rough terrain: +-0.05 m)
START_Z = 0.33  # trunk height above the terrain's top at the start, m


def random_hfield(side_m: float, scale_m: float, seed: int):
    """A square random heightfield: ``(data (n, n) in [0, 1], size (4,), pos (3,))``."""
    n = int(round(side_m / scale_m)) + 1
    data = np.random.default_rng(seed).uniform(0.0, 1.0, (n, n)).astype(np.float32)
    size = np.array([side_m / 2, side_m / 2, ROUGHNESS_M, 0.1])
    pos = np.array([0.0, 0.0, -ROUGHNESS_M / 2])  # heights in [-0.05, 0.05]
    return data, size, pos


def make_rollout(m: mujoco.MjModel, steps: int):
    """The jitted ``(data (B, ...), key) -> (data, mean foot z-force, mean collisions)``."""
    mx = mjx.put_model(m, impl="jax")
    idx = robot.robot_index(m)
    cfg = robot.RobotConfig()
    q_default = jnp.asarray(cfg.q_default)

    def policy_step(data, action):
        def substep(d, _):
            tau = robot.pd_torque(
                action,
                d.qpos[idx.qpos_adr],
                d.qvel[idx.qvel_adr],
                q_default=q_default,
                kp=cfg.kp,
                kd=cfg.kd,
                action_scale=cfg.action_scale,
                torque_limit=idx.torque_limit,
            )
            d = d.replace(ctrl=d.ctrl.at[idx.actuator_ids].set(tau))
            return mjx.step(mx, d), None

        data, _ = jax.lax.scan(substep, data, None, length=SUBSTEPS)
        W_f_feet = robot.foot_contact_forces(mx, data, idx)
        n_coll = robot.collision_counts(mx, data, idx)
        return data, (W_f_feet[:, 2].sum(), n_coll)

    batched_step = jax.vmap(policy_step)

    def rollout(data, key):
        def body(carry, k):
            a = jax.random.uniform(k, (data.qpos.shape[0], 12), minval=-1.0, maxval=1.0)
            carry, (fz, nc) = batched_step(carry, a)
            return carry, (fz.mean(), nc.mean())

        data, (fz, nc) = jax.lax.scan(body, data, jax.random.split(key, steps))
        return data, fz.mean(), nc.mean()

    return jax.jit(rollout), mx


def initial_data(m: mujoco.MjModel, num_envs: int, spread_m: float, seed: int):
    """``num_envs`` robots at the home pose, spread uniformly over ``+-spread_m`` in x and y.

    The trunk starts at ``START_Z`` above the heightfield's top, so the feet (0.30-0.31 m below
    the trunk at the default angles) land within the first policy steps.
    """
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, m.key("home").id)
    d.qpos[2] = START_Z + ROUGHNESS_M / 2
    mujoco.mj_forward(m, d)
    one = mjx.put_data(m, d, impl="jax")
    batch = jax.tree_util.tree_map(lambda x: jnp.broadcast_to(x, (num_envs,) + x.shape), one)
    xy = np.random.default_rng(seed).uniform(-spread_m, spread_m, (num_envs, 2))
    return batch.replace(qpos=batch.qpos.at[:, 0:2].set(jnp.asarray(xy, batch.qpos.dtype)))


def peak_memory_gib() -> float | None:
    stats = jax.devices()[0].memory_stats() or {}
    peak = stats.get("peak_bytes_in_use")
    return None if peak is None else peak / 2**30


def bench_one(args, terrain_collision: str, scale: float | None, max_points: int | None) -> dict:
    kw = dict(terrain_collision=terrain_collision, max_contact_points=max_points)
    if scale is None:
        m = robot.build_model(**kw)
        cells = "flat"
    else:
        data, size, pos = random_hfield(args.hfield_size, scale, args.seed)
        m = robot.build_model(data, size, pos, **kw)
        cells = f"{data.shape[0]}x{data.shape[1]}"
    rollout, mx = make_rollout(m, args.steps)
    data0 = initial_data(m, args.num_envs, max(args.hfield_size / 2 - 1.0, 0.0), args.seed)
    one = mjx.make_data(mx)
    key = jax.random.PRNGKey(args.seed)

    t0 = time.perf_counter()
    compiled = rollout.lower(data0, key).compile()
    compile_s = time.perf_counter() - t0
    runs = []
    for r in range(args.repeats):
        t0 = time.perf_counter()
        out = jax.block_until_ready(compiled(data0, jax.random.fold_in(key, r)))
        runs.append(time.perf_counter() - t0)
    _, fz, nc = jax.device_get(out)
    run_s = min(runs)
    return dict(
        terrain_collision=terrain_collision,
        max_points="-" if max_points is None else str(max_points),
        hfield_scale="-" if scale is None else f"{scale:g}",
        cells=cells,
        ncon=one._impl.ncon,
        nefc=one._impl.nefc,
        compile_s=compile_s,
        run_s=run_s,
        steps_per_s=args.num_envs * args.steps / run_s,
        mean_fz=float(fz),
        mean_collisions=float(nc),
        peak_gib=peak_memory_gib(),
    )


HEADER = (
    "| terrain_collision | max contacts | hfield scale m | cells | ncon | nefc | compile s "
    "| run s | policy steps/s | mean sum f_z N | mean collisions | peak GiB |\n"
    "|---|---|---|---|---|---|---|---|---|---|---|---|"
)


def row(r: dict) -> str:
    peak = "-" if r["peak_gib"] is None else f"{r['peak_gib']:.2f}"
    return (
        f"| {r['terrain_collision']} | {r['max_points']} | {r['hfield_scale']} | {r['cells']} "
        f"| {r['ncon']} "
        f"| {r['nefc']} | {r['compile_s']:.1f} | {r['run_s']:.3f} | {r['steps_per_s']:,.0f} "
        f"| {r['mean_fz']:.1f} | {r['mean_collisions']:.2f} | {peak} |"
    )


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--num-envs", type=int, default=4096, help="robots (vmapped)")
    p.add_argument("--steps", type=int, default=100, help="policy steps in the timed scan")
    p.add_argument("--hfield-size", type=float, default=8.0, help="heightfield side, m")
    p.add_argument(
        "--hfield-scale",
        type=float,
        nargs="+",
        default=[0.05, 0.1],
        help="heightfield cell sizes to compare, m",
    )
    p.add_argument(
        "--terrain-collision",
        nargs="+",
        default=list(robot.TERRAIN_COLLISION),
        choices=list(robot.TERRAIN_COLLISION),
        help="which robot geoms collide with the terrain",
    )
    p.add_argument(
        "--max-contact-points",
        type=int,
        nargs="*",
        default=[],
        help="also time these caps on the solver's contacts (build_model(max_contact_points=))",
    )
    p.add_argument("--flat", action="store_true", help="also time the flat floor (plane)")
    p.add_argument("--repeats", type=int, default=2, help="timed runs; the best is reported")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", type=str, default=None, help="append a markdown report here")
    args = p.parse_args(argv)

    dev = jax.devices()[0]
    head = (
        f"## {datetime.date.today().isoformat()}: {dev.platform} {dev.device_kind}, "
        f"{platform.processor() or platform.machine()}, jax {jax.__version__}, "
        f"mujoco {mujoco.__version__}\n\n"
        f"`python bench/bench_physics.py --num-envs {args.num_envs} --steps {args.steps} "
        f"--hfield-size {args.hfield_size:g} --hfield-scale "
        f"{' '.join(f'{s:g}' for s in args.hfield_scale)} --terrain-collision "
        f"{' '.join(args.terrain_collision)}{' --flat' if args.flat else ''}"
        + (
            f" --max-contact-points {' '.join(map(str, args.max_contact_points))}"
            if args.max_contact_points
            else ""
        )
        + "`\n\n"
        f"{args.num_envs} robots x {args.steps} policy steps x {SUBSTEPS} physics steps; "
        "random actions; heightfield 0.1 m peak-to-peak noise.\n"
    )
    print(head)
    print(HEADER, flush=True)
    lines = []
    scales = ([None] if args.flat else []) + list(args.hfield_scale)
    caps = [None] + list(args.max_contact_points)
    for tc in args.terrain_collision:
        for scale in scales:
            for cap in caps:
                line = row(bench_one(args, tc, scale, cap))
                print(line, flush=True)
                lines.append(line)
    if args.out:
        with open(args.out, "a") as f:
            f.write(head + "\n" + HEADER + "\n" + "\n".join(lines) + "\n\n")


if __name__ == "__main__":
    main()
