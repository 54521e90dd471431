"""Time the per-step primitives at training batch size: a Markdown table on stdout.

Usage::

    JAX_PLATFORMS=cpu python bench/bench_primitives.py --batch 4096 --repeats 50

Each function is jitted, called once to compile (the compile time is reported apart), then timed
``--repeats`` times with ``jax.block_until_ready``; the table gives the median (and the minimum,
less sensitive to other processes on a shared machine). ``stability``
is optional: if ``jaxloco.stability.cop_margin`` cannot be imported its row is skipped.
"""

from __future__ import annotations

import argparse
import platform
import statistics
import time
from collections.abc import Callable

import jax
import jax.numpy as jnp
import numpy as np

from jaxloco import commands, footmap, kinematics

try:
    from jaxloco.stability import cop_margin
except ImportError:  # another module's work in progress: time the rest
    cop_margin = None


def _inputs(batch: int, seed: int = 0) -> dict[str, jnp.ndarray]:
    rng = np.random.default_rng(seed)
    q = kinematics.A1_DEFAULT_JOINT_ANGLES + rng.uniform(-0.3, 0.3, (batch, 12))
    quat = rng.normal(size=(batch, 4)) * [1.0, 0.1, 0.1, 1.0]  # mostly yaw, some roll/pitch
    quat /= np.linalg.norm(quat, axis=-1, keepdims=True)
    feet_xy = np.asarray(kinematics.foot_positions(q.astype(np.float32)))[..., :2]
    return {
        "q": jnp.asarray(q, jnp.float32),
        "quat": jnp.asarray(quat, jnp.float32),
        "grid": footmap.scan_grid(),
        "axes": footmap.scan_axes(),
        "W_cmd": jnp.asarray(rng.uniform(-1, 1, (batch, 3)), jnp.float32),
        "yaw": jnp.asarray(rng.uniform(-np.pi, np.pi, batch), jnp.float32),
        "feet_xy": jnp.asarray(feet_xy, jnp.float32),
        "forces": jnp.asarray(rng.uniform(0.0, 60.0, (batch, 4)), jnp.float32),
    }


def _time(fn: Callable, args: tuple, repeats: int) -> tuple[float, float, float]:
    """``(compile_and_first_call_s, median_call_s, min_call_s)`` of ``jax.jit(fn)(*args)``."""
    jitted = jax.jit(fn)
    t0 = time.perf_counter()
    jax.block_until_ready(jitted(*args))
    first = time.perf_counter() - t0
    jax.block_until_ready(jitted(*args))  # one more warm-up call
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        jax.block_until_ready(jitted(*args))
        times.append(time.perf_counter() - t0)
    return first, statistics.median(times), min(times)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--batch", type=int, default=4096, help="robots per call")
    parser.add_argument("--repeats", type=int, default=50, help="timed calls per function")
    args = parser.parse_args()

    x = _inputs(args.batch)
    cases: list[tuple[str, Callable, tuple]] = [
        ("footmap.foot_map_from_joints (grid points)", footmap.foot_map_from_joints,
         (x["q"], x["quat"], x["grid"])),
        ("footmap.foot_map_from_joints (scan_axes)", footmap.foot_map_from_joints,
         (x["q"], x["quat"], x["axes"])),
        ("commands.world_to_local_command", commands.world_to_local_command,
         (x["W_cmd"], x["yaw"])),
        ("kinematics.foot_positions", kinematics.foot_positions, (x["q"],)),
    ]
    if cop_margin is not None:
        cases.append(("stability.cop_margin", cop_margin, (x["feet_xy"], x["forces"])))

    dev = jax.devices()[0]
    print(f"jax {jax.__version__}, device {dev.platform}: {dev.device_kind}, "
          f"python {platform.python_version()}, batch {args.batch}, repeats {args.repeats}")
    if cop_margin is None:
        print("(jaxloco.stability.cop_margin not importable: its row is skipped)")
    print()
    print("| function | batch | median µs | µs per robot | min µs | first call (compile) ms |")
    print("|---|---:|---:|---:|---:|---:|")
    for name, fn, fargs in cases:
        try:
            first, med, best = _time(fn, fargs, args.repeats)
        except Exception as err:  # report a broken primitive, time the others
            print(f"| `{name}` | {args.batch} | failed: {type(err).__name__}: "
                  f"{str(err).splitlines()[0][:80]} | | | |")
            continue
        print(f"| `{name}` | {args.batch} | {med * 1e6:,.1f} | {med * 1e6 / args.batch:.4f} "
              f"| {best * 1e6:,.1f} | {first * 1e3:,.0f} |")


if __name__ == "__main__":
    main()
