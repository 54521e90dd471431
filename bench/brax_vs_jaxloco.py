"""brax's PPO and jaxloco's PPO side by side on the same jaxloco environment, in one process.

Separates the trainer's speed from the environment's: one ``LocomotionEnv`` (the preset's, in
its stage-1 form: ``training.stage_env``) is

  1. stepped alone: policy steps/s of a jitted ``lax.scan`` of ``--raw-steps`` vmapped steps
     with random actions (the environment's own cost);
  2. trained by jaxloco's PPO (``jaxloco.training.make_train_iteration``) for K iterations;
  3. trained by brax's PPO (``brax.training.agents.ppo.train`` through
     ``jaxloco.interop.brax``, hyper-parameters translated by ``ppo_kwargs``) for the same K
     iterations of ``num_envs x rollout_steps`` steps, in 3 epochs (brax's progress callback
     comes once per epoch);
  4. each final policy run deterministically (its action mean) from the same reset keys for
     ``--eval-steps`` steps: mean reward per robot step, falls (terminations) per 1000 robot
     steps, and the mean velocity tracking error.

Training env steps/s exclude compilation: jaxloco's from its second iteration on, brax's from
its second epoch on (brax's own ``training/sps``, timed around its jitted epoch). Both are timed
around the jitted work only.

Only the MLP-style observations are common to both trainers (``network.encoder`` ``mlp`` or
``proprio``: brax's networks are MLPs over a flat vector).

usage, tiny on the CPU:
  python bench/brax_vs_jaxloco.py --preset cpu --set num_envs=16 rollout_steps=8 \\
      --iterations 3 --eval-envs 16 --eval-steps 50
usage, on a GPU card:
  python bench/brax_vs_jaxloco.py --preset flat --set network.encoder=mlp \\
      --iterations 60 --eval-envs 1024 --eval-steps 500
"""

from __future__ import annotations

import argparse
import json
import math
import subprocess
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from jaxloco import learner, training
from jaxloco.cli import apply_overrides
from jaxloco.config import PRESETS
from jaxloco.env import LocomotionEnv, vmapped
from jaxloco.interop import brax as jbrax

ROOT = Path(__file__).resolve().parents[1]
EPOCHS = 3  # brax epochs: the first includes the compile, the other two are timed


def raw_env_sps(env: LocomotionEnv, num_envs: int, steps: int, seed: int) -> dict:
    """Policy steps/s of the environment alone (random actions in [-1, 1])."""
    reset, _ = vmapped(env)
    state = reset(jax.random.split(jax.random.PRNGKey(seed), num_envs))

    @jax.jit
    def roll(env, state, key):
        def body(s, k):
            a = jax.random.uniform(k, (num_envs, 12), minval=-1.0, maxval=1.0)
            return jax.vmap(env.step)(s, a), ()

        return jax.lax.scan(body, state, jax.random.split(key, steps))[0]

    t = time.perf_counter()
    state = jax.block_until_ready(roll(env, state, jax.random.PRNGKey(1)))
    compile_s = time.perf_counter() - t
    t = time.perf_counter()
    state = jax.block_until_ready(roll(env, state, jax.random.PRNGKey(2)))
    return {"steps_per_s": num_envs * steps / (time.perf_counter() - t), "compile_s": compile_s}


def train_jaxloco(env: LocomotionEnv, cfg, iterations: int) -> dict:
    """K iterations of jaxloco's PPO; the training state and the timing."""
    ppo = learner.make_stage_ppo(cfg, 1)
    carry = training.init_carry(env, ppo, cfg, jax.random.PRNGKey(cfg.seed))
    iteration = training.make_train_iteration(env, ppo, cfg)
    base = jax.random.PRNGKey(cfg.seed)
    times, rewards = [], []
    for i in range(iterations):
        t = time.perf_counter()
        carry, metrics = iteration(carry, jax.random.fold_in(base, i))
        jax.block_until_ready(metrics)
        times.append(time.perf_counter() - t)
        rewards.append(float(metrics["reward/total"]))
    steps = cfg.steps_per_iteration
    clean = times[1:]
    return {
        "ppo": ppo,
        "train_state": carry.train_state,
        "first_iteration_s": times[0],
        "steps_per_s": steps * len(clean) / sum(clean) if clean else math.nan,
        "train_reward_per_step": rewards,
    }


def train_brax(env: LocomotionEnv, cfg, iterations: int) -> dict:
    """The same K iterations with brax's PPO in ``EPOCHS`` epochs; its policy and timing."""
    epochs = []

    def progress(step, metrics):
        epochs.append({"step": int(step), "sps": float(metrics["training/sps"]),
                       "walltime": float(metrics["training/walltime"])})

    make_policy, params, _ = jbrax.train(
        env, cfg, num_timesteps=iterations * cfg.steps_per_iteration,
        num_evals=EPOCHS + 1, run_evals=False, progress_fn=progress,
    )
    clean = epochs[1:]
    return {
        "policy": make_policy(params, deterministic=True),
        "epochs": epochs,
        "steps_per_s": float(np.mean([e["sps"] for e in clean])) if clean else math.nan,
        "env_steps": epochs[-1]["step"] if epochs else 0,
    }


def evaluate(env: LocomotionEnv, action_fn, num_envs: int, steps: int, seed: int) -> dict:
    """Deterministic rollout from fixed reset keys: reward per step, falls, tracking error."""
    reset, _ = vmapped(env)
    state = reset(jax.random.split(jax.random.PRNGKey(seed + 12345), num_envs))

    @jax.jit
    def roll(env, state):
        def body(s, _):
            nxt = jax.vmap(env.step)(s, action_fn(s.obs))
            return nxt, (nxt.reward, nxt.termination, nxt.metrics.tracking_error)

        return jax.lax.scan(body, state, None, length=steps)[1]

    reward, term, err = jax.block_until_ready(roll(env, state))
    return {
        "reward_per_step": float(jnp.mean(reward)),
        "falls_per_1000_steps": 1000.0 * float(jnp.mean(term)),
        "tracking_error_mps": float(jnp.mean(err)),
    }


def _commit() -> str:
    try:
        return subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, text=True,
                              capture_output=True, check=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "unknown"


def main(argv: list[str] | None = None) -> dict:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--preset", default="cpu", choices=sorted(PRESETS))
    p.add_argument("--set", nargs="*", default=[], metavar="FIELD=VALUE",
                   help="TrainConfig overrides, e.g. num_envs=16 rollout_steps=8")
    p.add_argument("--iterations", type=int, default=6,
                   help=f"training iterations of num_envs x rollout_steps steps for each trainer "
                        f"(rounded up to a multiple of {EPOCHS}, brax's epochs)")
    p.add_argument("--raw-steps", type=int, default=20, help="steps of the env-alone scan")
    p.add_argument("--eval-envs", type=int, default=64)
    p.add_argument("--eval-steps", type=int, default=200)
    p.add_argument("--json", type=Path, default=None, help="write the results here")
    args = p.parse_args(argv)

    cfg = apply_overrides(PRESETS[args.preset], args.set)
    if cfg.network.encoder not in jbrax.OBS_ENCODERS:
        p.error(f"network.encoder is {cfg.network.encoder!r}; brax's MLPs need one of "
                f"{jbrax.OBS_ENCODERS} (--set network.encoder=mlp)")
    iterations = EPOCHS * max(1, math.ceil(args.iterations / EPOCHS))
    env = training.stage_env(LocomotionEnv(cfg.env, terrain_key=cfg.terrain_seed), cfg, 1)
    d = jax.devices()[0]
    device = d.platform if d.device_kind == d.platform else f"{d.platform} {d.device_kind}"
    print(f"device {device}, jax {jax.__version__}, commit "
          f"{_commit()}; preset {args.preset} {' '.join(args.set)}; {cfg.num_envs} robots x "
          f"{cfg.rollout_steps} steps x {iterations} iterations = "
          f"{iterations * cfg.steps_per_iteration} env steps per trainer", flush=True)

    raw = raw_env_sps(env, cfg.num_envs, args.raw_steps, cfg.seed)
    print(f"env alone: {raw['steps_per_s']:,.0f} steps/s (compile {raw['compile_s']:.1f} s)",
          flush=True)

    t = time.perf_counter()
    ours = train_jaxloco(env, cfg, iterations)
    ours_wall = time.perf_counter() - t
    print(f"jaxloco PPO: {ours['steps_per_s']:,.0f} env steps/s after its first iteration "
          f"({ours['first_iteration_s']:.1f} s with compile); wall {ours_wall:.0f} s", flush=True)

    t = time.perf_counter()
    theirs = train_brax(env, cfg, iterations)
    brax_wall = time.perf_counter() - t
    print(f"brax PPO: {theirs['steps_per_s']:,.0f} env steps/s after its first epoch; epochs "
          f"{[round(e['sps']) for e in theirs['epochs']]} steps/s; wall {brax_wall:.0f} s",
          flush=True)

    ppo, ts, net = ours["ppo"], ours["train_state"], cfg.network
    rows = {
        "jaxloco": evaluate(env, lambda obs: ppo.mode(ts, obs), args.eval_envs, args.eval_steps,
                            cfg.seed),
        "brax": evaluate(
            env, lambda obs: theirs["policy"](jbrax.flat_observation(obs, net),
                                              jax.random.PRNGKey(0))[0],
            args.eval_envs, args.eval_steps, cfg.seed),
    }
    rows["jaxloco"]["train_steps_per_s"] = ours["steps_per_s"]
    rows["brax"]["train_steps_per_s"] = theirs["steps_per_s"]
    print("\n| trainer | env steps/s (training) | reward / step | falls / 1000 steps | "
          "tracking error m/s |\n|---|---|---|---|---|")
    for name, r in rows.items():
        print(f"| {name} PPO | {r['train_steps_per_s']:,.0f} | {r['reward_per_step']:.4f} | "
              f"{r['falls_per_1000_steps']:.2f} | {r['tracking_error_mps']:.3f} |")
    print(f"| env alone (random actions) | {raw['steps_per_s']:,.0f} | | | |")
    print(f"\nafter {iterations * cfg.steps_per_iteration} env steps each; evaluation: "
          f"{args.eval_envs} robots x {args.eval_steps} steps, action means, same reset keys")
    result = {
        "device": device, "jax": jax.__version__,
        "commit": _commit(), "preset": args.preset, "overrides": args.set,
        "iterations": iterations, "env_steps": iterations * cfg.steps_per_iteration,
        "env_alone": raw, "trainers": rows, "brax_epochs": theirs["epochs"],
        "jaxloco_train_reward_per_step": ours["train_reward_per_step"],
        "eval": {"robots": args.eval_envs, "steps": args.eval_steps},
    }
    if args.json is not None:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(result, indent=1) + "\n")
    return result


if __name__ == "__main__":
    main()
