"""Time the terrain: building the training grid, one height scan for a batch of robots, and what
the heightfield's resolution costs the robot's MJX physics step. Writes
``bench/results/terrain.md``.

Usage::

    JAX_PLATFORMS=cpu python bench/bench_terrain.py [--robots 4096] [--repeats 20] [--no-mjx]
        [--scales 0.05 0.02 0.01] [--worlds 64] [--steps 10] [--rounds 7]

Jitted functions are called once to compile (reported apart), then timed ``--repeats`` times
with ``jax.block_until_ready``; tables give the median and the minimum (less sensitive to other
processes on a shared machine).
"""

from __future__ import annotations

import argparse
import datetime
import os
import platform
import statistics
import subprocess
import sys
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from jaxloco import terrain
from jaxloco.footmap import scan_grid

OUT = Path(__file__).parent / "results" / "terrain.md"


def _cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def _timed(fn, repeats: int) -> tuple[float, float]:
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        jax.block_until_ready(fn())
        times.append(time.perf_counter() - t0)
    return statistics.median(times), min(times)


def bench_grid(repeats: int) -> list[str]:
    cfg = terrain.TRAINING
    t0 = time.perf_counter()
    grid = terrain.build_grid(jax.random.key(0), cfg)
    jax.block_until_ready(grid.heights)
    cold = time.perf_counter() - t0
    keys = iter(range(1, 10_000))
    med, low = _timed(
        lambda: terrain.build_grid(jax.random.key(next(keys)), cfg).heights, max(3, repeats // 4)
    )
    t0 = time.perf_counter()
    hf = terrain.to_hfield(grid)
    t_hf = time.perf_counter() - t0
    nx, ny = grid.heights.shape
    return [
        f"| `build_grid(key, TRAINING)`: {cfg.num_levels} levels x {len(cfg.types)} types, "
        f"{nx} x {ny} nodes ({grid.heights.nbytes / 2**20:.1f} MiB) | {cold:.2f} s "
        f"(first call, compiles) | {med:.3f} s | {low:.3f} s |",
        f"| `to_hfield(grid)` ({hf.nrow} x {hf.ncol}, host numpy) | | {t_hf:.3f} s | |",
    ], grid


def bench_scan(grid, robots: int, repeats: int) -> list[str]:
    rng = np.random.default_rng(0)
    o = np.asarray(grid.tile_origins).reshape(-1, 3)
    pos = o[rng.integers(0, len(o), robots)] + rng.uniform(-2, 2, (robots, 3)) * [1, 1, 0]
    pos[:, 2] += 0.3
    pos = jnp.asarray(pos, jnp.float32)
    yaw = jnp.asarray(rng.uniform(-np.pi, np.pi, robots), jnp.float32)
    drift = jnp.asarray(rng.uniform(-0.05, 0.05, (robots, 3)), jnp.float32)
    scan = scan_grid()
    rows = []
    for label, fn in (
        ("height_scan, bilinear", lambda: scan_fn(grid, pos, yaw, scan, drift)),
        ("height_scan, triangle", lambda: scan_tri(grid, pos, yaw, scan, drift)),
        ("sample_heights only", lambda: sample_fn(grid, pos[:, None, None, :2] + scan)),
    ):
        t0 = time.perf_counter()
        jax.block_until_ready(fn())
        first = time.perf_counter() - t0
        med, low = _timed(fn, repeats)
        rows.append(
            f"| `{label}`: {robots} robots x {scan.shape[0] * scan.shape[1]} points "
            f"| {first:.2f} s (compile) | {med * 1e3:.2f} ms | {low * 1e3:.2f} ms |"
        )
    return rows


scan_fn = jax.jit(lambda g, p, y, s, d: terrain.height_scan(g, p, y, s, drift=d))
scan_tri = jax.jit(
    lambda g, p, y, s, d: terrain.height_scan(g, p, y, s, drift=d, method="triangle")
)
sample_fn = jax.jit(terrain.sample_heights)


def _robot_model(scale: float, size: float = 4.0):
    """The A1 (feet colliding, the default) over a ``size`` m heightfield of +-2 cm noise."""
    from jaxloco import robot

    n = round(size / scale)
    h = np.random.default_rng(0).uniform(-0.02, 0.02, (n, n)).astype(np.float32)
    grid = terrain.grid_from_heights(h, horizontal_scale=scale, origin_xy=(-size / 2,) * 2)
    hf = terrain.to_hfield(grid)
    return robot.build_model(hfield_data=hf.data, hfield_size=hf.size, hfield_pos=hf.pos)


def _subgrid(mx) -> str:
    """The patch of cells MJX collides each foot with, read from MJX's own grouping."""
    from mujoco.mjx._src import collision_driver

    sizes = {k.subgrid_size for k in collision_driver._geom_groups(mx) if k.subgrid_size}
    return ", ".join(f"{int(a)} x {int(b)}" for a, b in sorted(sizes))


def _mjx_fns(m, worlds: int, steps: int):
    """Jitted ``steps``-step vmapped MJX rollouts of ``worlds`` robots (physics step; collision
    alone) and their input."""
    from mujoco import mjx

    mx = mjx.put_model(m, impl="jax")
    d0 = mjx.make_data(mx).replace(qpos=jnp.asarray(m.key_qpos[0]))
    keys = jax.random.split(jax.random.key(0), worlds)
    xy = jax.vmap(lambda k: jax.random.uniform(k, (2,), minval=-1.0, maxval=1.0))(keys)
    dx = jax.vmap(lambda v: d0.replace(qpos=d0.qpos.at[0:2].add(v)))(xy)
    dx = jax.jit(jax.vmap(mjx.forward, (None, 0)))(mx, dx)
    step = jax.vmap(mjx.step, (None, 0))
    collide = jax.vmap(mjx.collision, (None, 0))

    def body(d, _):
        return step(mx, d), None

    def collide_body(d, _):  # collision only; moving the geoms keeps XLA from hoisting it
        return collide(mx, d.replace(geom_xpos=d.geom_xpos + 1e-5)), None

    roll = jax.jit(lambda d: jax.lax.scan(body, d, None, length=steps)[0])
    coll = jax.jit(lambda d: jax.lax.scan(collide_body, d, None, length=steps)[0])
    return mx, roll, coll, dx


def bench_mjx(scales, rounds: int, worlds: int, steps: int) -> list[str]:
    """Per world-step MJX physics and collision times of the robot at each resolution; the
    scales are timed in turns, ``rounds`` times, so that a disturbance of the shared machine
    hits all of them alike."""
    import mujoco

    fns, rows = {}, []
    for scale in scales:
        m = _robot_model(scale)
        d = mujoco.MjData(m)  # MuJoCo C, one world, for reference
        mujoco.mj_resetDataKeyframe(m, d, 0)
        t0 = time.perf_counter()
        mujoco.mj_step(m, d, nstep=2000)
        c_us = (time.perf_counter() - t0) / 2000 * 1e6
        mx, roll, coll, dx = _mjx_fns(m, worlds, steps)
        t0 = time.perf_counter()
        jax.block_until_ready(roll(dx))
        jax.block_until_ready(coll(dx))
        fns[scale] = (roll, coll, dx, _subgrid(mx), time.perf_counter() - t0, c_us)
    times = {scale: ([], []) for scale in scales}
    for _ in range(rounds):
        for scale in scales:
            roll, coll, dx = fns[scale][:3]
            for k, fn in enumerate((roll, coll)):
                t0 = time.perf_counter()
                jax.block_until_ready(fn(dx))
                times[scale][k].append((time.perf_counter() - t0) / (steps * worlds) * 1e6)
    base = min(times[scales[0]][0]), min(times[scales[0]][1])
    for scale in scales:
        sub, first, c_us = fns[scale][3:]
        step_us, coll_us = (min(v) for v in times[scale])
        med = [statistics.median(v) for v in times[scale]]
        rows.append(
            f"| {scale} | {sub} | {first:.0f} s | {step_us:.1f} us ({med[0]:.1f}) "
            f"| {step_us / base[0]:.2f} | {coll_us:.1f} us ({med[1]:.1f}) "
            f"| {coll_us / base[1]:.2f} | {c_us:.1f} us |"
        )
    return rows


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--robots", type=int, default=4096)
    parser.add_argument("--repeats", type=int, default=20)
    parser.add_argument("--worlds", type=int, default=64)
    parser.add_argument("--steps", type=int, default=10)
    parser.add_argument(
        "--scales", type=float, nargs="+", default=[0.05, 0.04, 0.025, 0.02, 0.0125, 0.01],
        help="heightfield resolutions (m) of the MJX section; the first is the ratios' base",
    )
    parser.add_argument("--rounds", type=int, default=7, help="MJX timing turns per scale")
    parser.add_argument("--no-mjx", action="store_true")
    parser.add_argument("--out", type=Path, default=OUT)
    args = parser.parse_args(argv)

    grid_rows, grid = bench_grid(args.repeats)
    scan_rows = bench_scan(grid, args.robots, args.repeats)
    mjx_rows = [] if args.no_mjx else bench_mjx(args.scales, args.rounds, args.worlds, args.steps)

    try:
        nproc = subprocess.run(["nproc"], capture_output=True, text=True).stdout.strip()
    except OSError:
        nproc = str(os.cpu_count())
    cmd = "JAX_PLATFORMS=cpu python bench/bench_terrain.py " + " ".join(
        a for a in (argv if argv is not None else sys.argv[1:])
    )
    lines = [
        "# Terrain benchmark",
        "",
        f"- Command: `{cmd.strip()}`",
        f"- Machine: {nproc} CPU cores (`nproc`), {_cpu_model()}; jax {jax.__version__} on "
        f"{jax.devices()[0].platform}; shared with other jobs, so take the minimum as the "
        "less disturbed figure.",
        f"- Date: {datetime.date.today().isoformat()}",
        "",
        "## Grid and height scan",
        "",
        "| what | first call | median | min |",
        "|---|---|---|---|",
        *grid_rows,
        *scan_rows,
    ]
    if mjx_rows:
        lines += [
            "",
            "## Resolution cost: the robot's MJX physics step at several heightfield resolutions",
            "",
            "The A1 (terrain collision `feet`, the default: four 2 cm foot spheres) at its home "
            "keyframe over a 4 m x 4 m heightfield of +-2 cm noise, at random xy. MJX "
            f'(impl="jax") steps {args.worlds} vmapped robots {args.steps} physics steps in a '
            "`lax.scan` (0.005 s each); the per robot-step time is the scan's minimum (median) "
            "over the turns, divided by robots x steps; the scales are timed in turns "
            f"({args.rounds}) so that a disturbance hits them alike. \"collision only\" times "
            "`mjx.collision` alone the same way. MJX collides each foot with a patch of "
            "`ceil(2 r / s) + 1` cells per axis (read here from MJX's own grouping), two prisms "
            "per cell. Ratios are to the first row. The last column is MuJoCo C, one robot.",
            "",
            "| horizontal scale (m) | cells under a foot | MJX compile | MJX step, per robot "
            "| ratio | MJX collision only, per robot | ratio | MuJoCo C step |",
            "|---|---|---|---|---|---|---|---|",
            *mjx_rows,
            "",
            "On a GPU run `python bench/bench_env.py --num-envs 4096 --horizontal-scale 0.05 "
            "0.02 0.01` (the whole environment on the training grid at each resolution).",
        ]
    text = "\n".join(lines) + "\n"
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(text)
    print(text)


if __name__ == "__main__":
    main()
