"""Where the training iteration's compile time goes: the rollout, the PPO update, the whole.

Issue 12's compile goal (<= 30 s for the paper preset) needs the split before a lever is chosen.
This lowers and compiles, each from a clean JAX cache (``jax.clear_caches``, no persistent
cache), for the preset (default ``paper``, ``env.terrain.max_init_level=0``) at ``--num-envs``:

1. ``mjx.step``: one physics step of every robot (vmapped), the MJX part alone;
2. ``env.step``: one environment step (``_physics``' substeps, measurements, rewards, reset);
3. ``rollout``: the iteration's ``lax.scan`` of ``rollout_steps`` policy + environment steps;
4. ``update``: ``ppo.update`` of that rollout (GAE, 5 epochs x 4 minibatches, Adam);
5. ``whole``: the iteration as training compiles it (``training._iteration_fn``);
6. ``halves in parallel``: rollout and update compiled at once from two threads (XLA releases
   the GIL): what splitting the iteration into two programs would save.

Each row prints tracing + lowering (Python, JAX), XLA's compile and the compiled program's
temporary buffers (``memory_analysis``, the memory it needs beyond its inputs and outputs);
``--parts`` picks
rows (the JSON is rewritten after each, so a run cut short keeps what it measured). The compile does
not depend on the robot count beyond buffer sizes, so the CPU default of 256 robots keeps memory
small; on the GPU use 4096.

    python bench/compile_split.py                            # CPU, 256 robots, about 3 minutes
    python3 bench/compile_split.py --num-envs 4096 --parts rollout update parallel \
        --out $OUT/compile_split.json                        # GPU, about a minute
"""

from __future__ import annotations

import argparse
import json
import threading
import time
from pathlib import Path

import jax
from mujoco import mjx

from jaxloco import learner, training
from jaxloco.cli import apply_overrides
from jaxloco.config import PRESETS
from jaxloco.ppo import rollout_from_outputs

PARTS = ("mjx.step", "env.step", "rollout", "update", "whole", "parallel")


def _timed(rows: list, name: str, fn, *args) -> None:
    jax.clear_caches()
    t0 = time.perf_counter()
    lowered = jax.jit(fn).lower(*args)
    t1 = time.perf_counter()
    compiled = lowered.compile()
    t2 = time.perf_counter()
    temp_gb = compiled.memory_analysis().temp_size_in_bytes / 1e9
    rows.append({"part": name, "trace_lower_s": round(t1 - t0, 2), "xla_s": round(t2 - t1, 2),
                 "temp_gb": round(temp_gb, 2)})
    print(f"{name:>20}: trace + lower {t1 - t0:5.1f} s, XLA {t2 - t1:5.1f} s, "
          f"temporary buffers {temp_gb:.2f} GB", flush=True)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--preset", default="paper")
    p.add_argument("--num-envs", type=int, default=256)
    p.add_argument("--set", action="append", default=[], metavar="FIELD=VALUE",
                   help="extra config overrides (e.g. network.encoder=mlp)")
    p.add_argument("--parts", nargs="+", choices=PARTS, default=list(PARTS))
    p.add_argument("--out", type=Path, help="JSON of the rows")
    args = p.parse_args()

    config = apply_overrides(PRESETS[args.preset], [f"num_envs={args.num_envs}",
                                                    "env.terrain.max_init_level=0", *args.set])
    env = training.make_env(config)
    ppo = learner.make_stage_ppo(config)
    carry = training.init_carry(env, ppo, config, jax.random.PRNGKey(0))
    env_arg = training._as_argument(env)  # the environment as data, as training passes it
    key = jax.random.PRNGKey(1)
    step_batch = jax.vmap(training._unwrap(env_arg).step)

    def rollout(env_arg, carry, key):
        ts, env_step_batch = carry.train_state, jax.vmap(training._unwrap(env_arg).step)

        def body(state, k):
            out = ppo.act(ts, state.obs, k)
            nxt = env_step_batch(state, out.action)
            return nxt, (state.obs, out, nxt.reward, nxt.termination, nxt.truncation)

        return jax.lax.scan(body, carry.env_state, jax.random.split(key, config.rollout_steps))

    def update(ts, traj, last_obs, key):
        obs, out, reward, termination, truncation = traj
        batch = rollout_from_outputs(obs, out, reward, termination, truncation,
                                     truncation_value=out.value,
                                     last_value=ppo.value(ts, last_obs))
        return ppo.update(ts, batch, key)

    last, traj = jax.jit(rollout)(env_arg, carry, key)
    action = jax.numpy.zeros((args.num_envs, 12))
    model = training._unwrap(env_arg).model
    rows: list[dict] = []
    device = jax.devices()[0].device_kind
    print(f"{device}, {args.preset} preset, {args.num_envs} robots, "
          f"encoder {config.network.encoder}", flush=True)

    def save() -> None:
        if args.out:
            args.out.write_text(json.dumps({
                "device": device, "preset": args.preset, "num_envs": args.num_envs,
                "encoder": config.network.encoder, "rows": rows}, indent=1))

    programs = {
        "mjx.step": (jax.vmap(lambda d: mjx.step(model, d)), carry.env_state.data),
        "env.step": (step_batch, carry.env_state, action),
        "rollout": (rollout, env_arg, carry, key),
        "update": (update, carry.train_state, traj, last.obs, key),
        "whole": (training._iteration_fn(ppo, config), env_arg, carry, key),
    }
    for part in args.parts:
        if part in programs:
            _timed(rows, part, *programs[part])
            save()
    if "parallel" in args.parts:
        jax.clear_caches()
        lowered = [jax.jit(rollout).lower(env_arg, carry, key),
                   jax.jit(update).lower(carry.train_state, traj, last.obs, key)]
        t0 = time.perf_counter()
        threads = [threading.Thread(target=low.compile) for low in lowered]
        for t in threads:
            t.start()
        for t in threads:
            t.join()
        wall = time.perf_counter() - t0
        rows.append({"part": "halves in parallel", "trace_lower_s": None, "xla_s": round(wall, 2)})
        print(f"{'halves in parallel':>20}: XLA {wall:5.1f} s wall (two threads)", flush=True)
        save()


if __name__ == "__main__":
    main()
