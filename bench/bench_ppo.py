"""Time one PPO update (``jaxloco.ppo``) per encoder at the paper's batch.

One update = GAE over the rollout, then 5 epochs x 4 minibatches of forward + backward + Adam on
``num_envs x steps`` samples (the paper: 4096 x 24), with the paper's PPOConfig. The rollout is
synthetic (random observations of the real shapes, random rewards and episode ends): the update's
cost does not depend on the values.

Reported per encoder: parameter count, compile time (lower + compile of the jitted update), and
the median wall time of the compiled update over ``--repeats`` calls after one warm-up call.

Usage::

    python bench/bench_ppo.py                                  # 4096 x 24, all encoders
    python bench/bench_ppo.py --num-envs 512 --encoders mlp cnn --repeats 3
"""

from __future__ import annotations

import argparse
import datetime
import platform
import statistics
import sys
import time

import jax
import jax.numpy as jnp

from jaxloco import networks, ppo
from jaxloco.observation import NUM_FEET, PROPRIO_DIM, SCAN_SHAPE, Observation

PAPER_ENCODERS = ("footmap_attention", "attention", "cnn", "mlp", "transformer")


def synthetic_rollout(algo: ppo.PPO, state: ppo.TrainState, key, t: int, b: int, p: int):
    """A rollout of random data with the real shapes, ``[T, B, ...]``, made on the device."""
    k = jax.random.split(key, 8)
    h, w = SCAN_SHAPE
    obs = Observation(
        proprio=jax.random.normal(k[0], (t, b, PROPRIO_DIM)),
        scan_xyz=0.1 * jax.random.normal(k[1], (t, b, h, w, 3)),
        footmap=10.0 * jax.random.uniform(k[2], (t, b, h, w, NUM_FEET)),
        privileged=jax.random.normal(k[3], (t, b, p)),
    )
    # One step at a time, as a collector would (bounds the memory of the im2col convolutions).
    out = jax.lax.map(lambda xs: algo.act(state, xs[0], xs[1]), (obs, jax.random.split(k[4], t)))
    reward = jax.random.normal(k[5], (t, b))
    ends = jax.random.uniform(k[6], (2, t, b)) < 0.01
    return ppo.rollout_from_outputs(obs, out, reward, ends[0], ends[1], out.value,
                                    jax.random.normal(k[7], (b,)))


def bench_encoder(encoder: str, num_envs: int, steps: int, repeats: int, privileged_dim: int,
                  conv_impl: str = "auto"):
    net = networks.make_actor_critic(networks.NetworkConfig(encoder=encoder, conv_impl=conv_impl))
    algo = ppo.make_ppo(net, ppo.PPOConfig())
    example = Observation(
        jnp.zeros((1, PROPRIO_DIM)), jnp.zeros((1, *SCAN_SHAPE, 3)),
        jnp.zeros((1, *SCAN_SHAPE, NUM_FEET)), jnp.zeros((1, privileged_dim)),
    )
    state = algo.init(jax.random.key(0), example)
    make = jax.jit(synthetic_rollout, static_argnums=(0, 3, 4, 5))
    rollout = jax.block_until_ready(make(algo, state, jax.random.key(1), steps, num_envs,
                                         privileged_dim))
    update = jax.jit(algo.update)
    t0 = time.perf_counter()
    compiled = update.lower(state, rollout, jax.random.key(2)).compile()
    compile_s = time.perf_counter() - t0
    jax.block_until_ready(compiled(state, rollout, jax.random.key(3)))  # warm-up
    times = []
    for i in range(repeats):
        t0 = time.perf_counter()
        new_state, metrics = compiled(state, rollout, jax.random.key(4 + i))
        jax.block_until_ready((new_state, metrics))
        times.append(time.perf_counter() - t0)
    return {
        "encoder": encoder,
        "params": networks.param_count(state.params),
        "compile_s": compile_s,
        "median_s": statistics.median(times),
        "min_s": min(times),
        "samples_per_s": num_envs * steps / statistics.median(times),
        "finite": bool(jnp.isfinite(metrics.total_loss)),
    }


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--num-envs", type=int, default=4096)
    parser.add_argument("--steps", type=int, default=24)
    parser.add_argument("--encoders", nargs="+", default=list(PAPER_ENCODERS),
                        choices=list(networks.ENCODERS))
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--privileged-dim", type=int, default=0)
    parser.add_argument("--conv-impl", default="auto", choices=["auto", "xla", "im2col"],
                        help="NetworkConfig.conv_impl (auto: im2col on CPU, xla elsewhere)")
    args = parser.parse_args(argv)

    dev = jax.devices()[0]
    cfg = ppo.PPOConfig()
    print(f"# PPO update benchmark, {datetime.date.today().isoformat()}")
    print(f"command: python {' '.join(sys.argv)}")
    print(f"device: {dev.platform} {dev.device_kind} (x{jax.device_count()}), host "
          f"{platform.processor() or platform.machine()}, jax {jax.__version__}")
    print(f"batch: {args.num_envs} envs x {args.steps} steps = {args.num_envs * args.steps} "
          f"samples; {cfg.num_epochs} epochs x {cfg.num_minibatches} minibatches; "
          f"privileged dim {args.privileged_dim}; conv_impl {args.conv_impl}; median of "
          f"{args.repeats} after 1 warm-up\n")
    print("| encoder | params | compile (s) | update median (s) | update min (s) "
          "| rollout samples/s |")
    print("| --- | ---: | ---: | ---: | ---: | ---: |")
    for name in args.encoders:
        r = bench_encoder(name, args.num_envs, args.steps, args.repeats, args.privileged_dim,
                          args.conv_impl)
        assert r["finite"], name
        print(f"| {r['encoder']} | {r['params']:,} | {r['compile_s']:.1f} | {r['median_s']:.3f} | "
              f"{r['min_s']:.3f} | {r['samples_per_s']:,.0f} |", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
