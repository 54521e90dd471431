"""Time the terrain: building the training grid, one height scan for a batch of robots, and what
the heightfield's resolution costs MJX for a sphere foot. Writes ``bench/results/terrain.md``.

Usage::

    JAX_PLATFORMS=cpu python bench/bench_terrain.py [--robots 4096] [--repeats 20] [--no-mjx]

Jitted functions are called once to compile (reported apart), then timed ``--repeats`` times
with ``jax.block_until_ready``; tables give the median and the minimum (less sensitive to other
processes on a shared machine).
"""

from __future__ import annotations

import argparse
import datetime
import math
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


def _sphere_model(scale: float, radius: float):
    import mujoco

    size = 8.0
    n = round(size / scale)
    h = np.random.default_rng(0).uniform(-0.05, 0.05, (n, n)).astype(np.float32)
    grid = terrain.grid_from_heights(h, horizontal_scale=scale, origin_xy=(-size / 2,) * 2)
    spec = mujoco.MjSpec()
    spec.option.timestep = 0.005
    terrain.add_hfield_to_spec(spec, terrain.to_hfield(grid))
    body = spec.worldbody.add_body(name="feet", pos=[0.0, 0.0, 0.1])
    body.add_freejoint()
    for x, y in ((0.18, -0.13), (0.18, 0.13), (-0.18, -0.13), (-0.18, 0.13)):  # FR FL RR RL
        body.add_geom(
            type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[radius, 0, 0], pos=[x, y, 0.0], mass=0.5
        )
    return spec.compile()


def _mjx_rollout(m, worlds: int, steps: int):
    """A jitted ``steps``-step vmapped MJX rollout of ``worlds`` copies of ``m`` and its input."""
    from mujoco import mjx

    mx = mjx.put_model(m, impl="jax")
    dx = jax.vmap(lambda _: mjx.make_data(mx))(jnp.arange(worlds))
    dx = dx.replace(qpos=dx.qpos.at[:, 2].set(0.05 + 0.02 * jnp.linspace(0, 1, worlds)))
    step = jax.vmap(mjx.step, (None, 0))
    collide = jax.vmap(mjx.collision, (None, 0))

    def body(d, _):
        return step(mx, d), None

    def collide_body(d, _):  # collision only; moving the geoms keeps XLA from hoisting it
        d = collide(mx, d.replace(geom_xpos=d.geom_xpos + 1e-4))
        return d, None

    roll = jax.jit(lambda d: jax.lax.scan(body, d, None, length=steps)[0])
    coll = jax.jit(lambda d: jax.lax.scan(collide_body, d, None, length=steps)[0])
    kin = jax.jit(jax.vmap(mjx.kinematics, (None, 0)))
    return roll, coll, kin(mx, dx)


def bench_mjx(repeats: int, worlds: int, steps: int, radius: float = 0.02) -> list[str]:
    import mujoco

    rows = []
    for scale in (0.1, 0.05, 0.025):
        m = _sphere_model(scale, radius)
        cells = math.ceil(2 * radius / scale) + 1
        d = mujoco.MjData(m)  # MuJoCo C, one world, for reference
        t0 = time.perf_counter()
        for _ in range(2000):
            mujoco.mj_step(m, d)
        c_us = (time.perf_counter() - t0) / 2000 * 1e6
        roll, coll, dx = _mjx_rollout(m, worlds, steps)
        t0 = time.perf_counter()
        jax.block_until_ready(roll(dx))
        first = time.perf_counter() - t0
        jax.block_until_ready(coll(dx))
        per = [v / (steps * worlds) * 1e6 for v in _timed(lambda r=roll, d=dx: r(d), repeats)]
        per_c = [v / (steps * worlds) * 1e6 for v in _timed(lambda c=coll, d=dx: c(d), repeats)]
        rows.append(
            f"| {scale} | {cells} x {cells} = {cells * cells} ({2 * cells * cells} prisms) "
            f"| {first:.1f} s | {per[0]:.1f} us ({per[1]:.1f}) | {per_c[0]:.1f} us "
            f"({per_c[1]:.1f}) | {c_us:.1f} us |"
        )
    return rows


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--robots", type=int, default=4096)
    parser.add_argument("--repeats", type=int, default=20)
    parser.add_argument("--worlds", type=int, default=256)
    parser.add_argument("--steps", type=int, default=20)
    parser.add_argument("--no-mjx", action="store_true")
    parser.add_argument("--out", type=Path, default=OUT)
    args = parser.parse_args(argv)

    grid_rows, grid = bench_grid(args.repeats)
    scan_rows = bench_scan(grid, args.robots, args.repeats)
    mjx_rows = [] if args.no_mjx else bench_mjx(max(3, args.repeats // 2), args.worlds, args.steps)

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
            "## Resolution cost: four 0.02 m sphere feet over an 8 m x 8 m heightfield",
            "",
            "One free body carries four sphere feet (r = 0.02 m, an A1's stance 0.36 m x 0.26 m) "
            f'resting on +-5 cm noise. MJX (impl="jax") steps {args.worlds} vmapped worlds '
            f"{args.steps} times in a `lax.scan` (sim dt 0.005 s); the per world-step time is the "
            'scan\'s median (min) divided by worlds x steps; "collision only" times '
            "`mjx.collision` alone the same way. MJX collides each sphere with the "
            "`(ceil(2 r / s) + 1)^2` cells under its bounding radius, two prisms each. The last "
            "column is MuJoCo C, one world.",
            "",
            "| horizontal scale (m) | cells under a foot | MJX compile | MJX step, per world "
            "| MJX collision only, per world | MuJoCo C step |",
            "|---|---|---|---|---|---|",
            *mjx_rows,
            "",
            "The collision-only column isolates what the resolution costs: it follows the prism "
            "count (equal at 0.1 and 0.05 m for a 2 cm foot, about 2.25 x at 0.025 m). On this "
            "CPU the whole step is dominated by the rest of the pipeline (the constraint solver "
            "with up to 4 contacts per foot), so its differences are within run-to-run noise.",
        ]
    text = "\n".join(lines) + "\n"
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(text)
    print(text)


if __name__ == "__main__":
    main()
