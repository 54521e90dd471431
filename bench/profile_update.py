"""Where a PPO update of the attention encoders spends its time, and what each fast path buys.

Three parts, all at the paper's batch (4096 x 24 = 98,304 samples, 5 epochs x 4 minibatches of
24,576) unless ``--num-envs`` says otherwise:

1. **Components** at one minibatch (forward + backward of each piece alone, median of
   ``--repeats``): the per-cell CNN with the 57-channel layer as it was (``lax.conv``, 57 output
   channels) and padded to 64 channels (the ``"xla"`` form now), in float32 and bfloat16; the
   single-query attention as flax's MHA and in the folded form; the two MLPs; one Adam step; the
   epoch's minibatch gather.
2. **Whole updates** (``ppo.update``, jitted) for the variants named in ``--variants``
   (``NetworkConfig`` overrides), median of ``--repeats`` after a warm-up, with compile time.
3. **A profiler trace** of two updates of ``--trace`` variants (``jax.profiler``, perfetto
   JSON): the device kernels summed by name, the top ones printed with their share, grouped into
   convolution / matrix products / reductions+elementwise fusions / copies and gathers.

Usage (the GPU machine)::

    python3 bench/profile_update.py --out $OUT/profile.json
    python3 bench/profile_update.py --num-envs 256 --repeats 2       # CPU smoke run
"""

from __future__ import annotations

import argparse
import collections
import datetime
import glob
import gzip
import json
import statistics
import sys
import time

import jax
import jax.numpy as jnp
import optax

from jaxloco import networks, ppo
from jaxloco.observation import NUM_FEET, PROPRIO_DIM, SCAN_SHAPE, Observation

sys.path.insert(0, "bench")
from bench_ppo import synthetic_rollout  # noqa: E402

PRIVILEGED = 12

VARIANTS = {
    # the encoder as it was: flax MHA (keys and values of all 187 tokens), float32
    "flax_f32": dict(attention_impl="flax"),
    # the folded single-query attention, float32 (the default)
    "folded_f32": dict(attention_impl="folded"),
    "folded_bf16": dict(attention_impl="folded", compute_dtype="bfloat16"),
    "flax_bf16": dict(attention_impl="flax", compute_dtype="bfloat16"),
    # the AME baseline (no foot map), as it was and as it is now
    "attention_flax_f32": dict(encoder="attention", attention_impl="flax"),
    "attention_folded_f32": dict(encoder="attention", attention_impl="folded"),
}


def _time(fn, *args, repeats: int) -> tuple[float, float]:
    """(compile + first call s, median s of ``repeats`` calls) of a jitted ``fn``."""
    t0 = time.perf_counter()
    jax.block_until_ready(fn(*args))
    first = time.perf_counter() - t0
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        jax.block_until_ready(fn(*args))
        times.append(time.perf_counter() - t0)
    return first, statistics.median(times)


def _obs(key, n: int) -> Observation:
    k = jax.random.split(key, 4)
    h, w = SCAN_SHAPE
    return Observation(
        proprio=jax.random.normal(k[0], (n, PROPRIO_DIM)),
        scan_xyz=0.1 * jax.random.normal(k[1], (n, h, w, 3)),
        footmap=10.0 * jax.random.uniform(k[2], (n, h, w, NUM_FEET)),
        privileged=jax.random.normal(k[3], (n, PRIVILEGED)),
    )


def components(n: int, repeats: int) -> list[dict]:
    """Forward + backward of each piece of the footmap-attention actor-critic alone."""
    key = jax.random.key(0)
    rows = []

    def grad_time(name, loss, params, *inputs):
        g = jax.jit(jax.grad(loss))
        first, med = _time(g, params, *inputs, repeats=repeats)
        rows.append({"component": name, "fwd_bwd_ms": 1e3 * med, "first_s": first})
        print(f"  {name:46s} {1e3 * med:9.2f} ms", flush=True)

    x = jax.random.normal(key, (n, *SCAN_SHAPE, 1))
    w0 = 0.2 * jax.random.normal(key, (5, 5, 1, 16))
    for cout, dtype in ((57, jnp.float32), (64, jnp.float32), (57, jnp.bfloat16),
                        (64, jnp.bfloat16)):
        w1 = 0.05 * jax.random.normal(key, (5, 5, 16, cout))

        def cnn(p, x, dtype=dtype):
            conv = lambda a, k: jax.lax.conv_general_dilated(
                a.astype(dtype), k.astype(dtype), (1, 1), "SAME",
                dimension_numbers=("NHWC", "HWIO", "NHWC"))
            y = conv(jax.nn.elu(conv(x, p[0])), p[1])
            return jnp.sum(jnp.square(y.astype(jnp.float32)))

        grad_time(f"cnn 1->16->{cout} lax.conv {jnp.dtype(dtype).name}", cnn, (w0, w1), x)

    cfg = networks.NetworkConfig()
    tokens = jax.random.normal(key, (n, 187, cfg.d_model))
    query = jax.random.normal(key, (n, cfg.d_model))
    import flax.linen as nn

    for impl, dtype in (("flax", None), ("folded", None), ("folded", jnp.bfloat16)):
        if impl == "flax":
            mod = nn.MultiHeadDotProductAttention(num_heads=cfg.num_heads, qkv_features=64,
                                                  out_features=64)
            params = mod.init(key, query[:1, None], tokens[:1], tokens[:1])
            loss = lambda p, q, t, mod=mod: jnp.sum(jnp.square(mod.apply(p, q[:, None], t, t)))
        else:
            mod = networks._SingleQueryAttention(cfg.num_heads, dtype=dtype)
            params = mod.init(key, query[:1], tokens[:1])
            loss = lambda p, q, t, mod=mod: jnp.sum(jnp.square(
                mod.apply(p, q, t).astype(jnp.float32)))
        name = f"attention {impl} {'bfloat16' if dtype else 'float32'}"
        grad_time(name, loss, params, query, tokens)

    mlp = networks._MLP((512, 256, 128), 12, "elu")
    xin = jax.random.normal(key, (n, 112))
    mp = mlp.init(key, xin[:1])
    grad_time("policy MLP 112-512-256-128-12", lambda p, x: jnp.sum(mlp.apply(p, x) ** 2), mp, xin)

    net = networks.make_actor_critic(cfg)
    obs = _obs(key, n)
    params = net.init(key, obs)
    tx = optax.chain(optax.clip_by_global_norm(1.0), optax.scale_by_adam())
    opt = tx.init(params)

    def adam(params, opt, grads):
        upd, opt = tx.update(grads, opt, params)
        return jax.tree.map(lambda p, u: p - 1e-4 * u, params, upd), opt

    first, med = _time(jax.jit(adam), params, opt, params, repeats=repeats)
    rows.append({"component": "Adam step (all parameters)", "fwd_bwd_ms": 1e3 * med,
                 "first_s": first})
    print(f"  {'Adam step (all parameters)':46s} {1e3 * med:9.2f} ms", flush=True)
    big = _obs(key, 4 * n)
    perm = jax.random.permutation(key, 4 * n)
    gather = jax.jit(lambda o, p: jax.tree.map(lambda a: a[p].reshape(4, n, *a.shape[1:]), o))
    first, med = _time(gather, big, perm, repeats=repeats)
    rows.append({"component": "epoch gather of the observations (4 minibatches)",
                 "fwd_bwd_ms": 1e3 * med, "first_s": first})
    print(f"  {'epoch gather of the observations':46s} {1e3 * med:9.2f} ms", flush=True)
    return rows


def build_update(overrides: dict, num_envs: int, steps: int):
    net = networks.make_actor_critic(networks.NetworkConfig(**overrides))
    algo = ppo.make_ppo(net, ppo.PPOConfig())
    example = _obs(jax.random.key(0), 1)
    state = algo.init(jax.random.key(0), example)
    make = jax.jit(synthetic_rollout, static_argnums=(0, 3, 4, 5))
    rollout = jax.block_until_ready(make(algo, state, jax.random.key(1), steps, num_envs,
                                         PRIVILEGED))
    return jax.jit(algo.update), state, rollout


def whole_updates(names, num_envs: int, steps: int, repeats: int, traced=(), log_dir="",
                  top=15) -> tuple[list[dict], list[dict]]:
    rows, traces = [], []
    for name in names:
        update, state, rollout = build_update(VARIANTS[name], num_envs, steps)
        t0 = time.perf_counter()
        compiled = update.lower(state, rollout, jax.random.key(2)).compile()
        compile_s = time.perf_counter() - t0
        _, med = _time(compiled, state, rollout, jax.random.key(3), repeats=repeats)
        rows.append({"variant": name, "overrides": VARIANTS[name], "compile_s": compile_s,
                     "update_s": med, "samples_per_s": num_envs * steps / med})
        print(f"  {name:14s} compile {compile_s:5.1f} s   update {med:.4f} s   "
              f"{num_envs * steps / med:,.0f} samples/s", flush=True)
        if name in traced:
            traces.append(trace(name, compiled, state, rollout, log_dir, top))
    return rows, traces


def _category(name: str) -> str:
    low = name.lower()
    if "conv" in low or "cudnn" in low or "xmma_fprop" in low or "dgrad" in low \
            or "wgrad" in low or "implicit" in low:
        return "convolution"
    if "gemm" in low or "cutlass" in low or "matmul" in low or "dot" in low or "sm90" in low:
        return "matrix products"
    if "memcpy" in low or "copy" in low or "gather" in low or "scatter" in low \
            or "transpose" in low or "dynamic" in low:
        return "copies, gathers, transposes"
    if "fusion" in low or "reduce" in low or "loop" in low or "input_" in low:
        return "fusions (elementwise, reductions)"
    return "other"


def trace(name: str, compiled, state, rollout, log_dir: str, top: int) -> dict:
    """Profile two calls of a compiled update; the device kernels summed by name."""
    d = f"{log_dir}/{name}"
    with jax.profiler.trace(d, create_perfetto_trace=True):
        for i in range(2):
            jax.block_until_ready(compiled(state, rollout, jax.random.key(4 + i)))
    path = sorted(glob.glob(f"{d}/**/perfetto_trace.json.gz", recursive=True))[-1]
    data = json.load(gzip.open(path))
    events = data["traceEvents"] if isinstance(data, dict) else data
    procs = {e["pid"]: e["args"]["name"] for e in events
             if e.get("ph") == "M" and e.get("name") == "process_name"}
    device_pids = {p for p, n in procs.items() if "gpu" in n.lower() or "device" in n.lower()}
    by_name: collections.Counter = collections.Counter()
    count: collections.Counter = collections.Counter()
    for e in events:
        if e.get("ph") == "X" and e.get("pid") in device_pids and "dur" in e:
            nm = e.get("name", "?")
            by_name[nm] += float(e["dur"])
            count[nm] += 1
    total = sum(by_name.values()) or 1.0
    cats: collections.Counter = collections.Counter()
    for nm, us in by_name.items():
        cats[_category(nm)] += us
    print(f"  trace {name}: {total / 2e3:.1f} ms of device kernels per update "
          f"(processes {sorted(procs[p] for p in device_pids)})")
    for c, us in cats.most_common():
        print(f"    {c:36s} {100 * us / total:5.1f} %")
    rows = []
    for nm, us in by_name.most_common(top):
        rows.append({"kernel": nm, "share": us / total, "ms_per_update": us / 2e3,
                     "calls_per_update": count[nm] / 2})
        print(f"    {100 * us / total:5.1f} %  {us / 2e3:8.2f} ms  x{count[nm] // 2:<5d} {nm[:90]}")
    return {"variant": name, "device_ms_per_update": total / 2e3,
            "categories": {c: us / total for c, us in cats.items()}, "top": rows}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--num-envs", type=int, default=4096)
    parser.add_argument("--steps", type=int, default=24)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--variants", nargs="+", default=list(VARIANTS), choices=list(VARIANTS))
    parser.add_argument("--trace", nargs="*", default=["flax_f32", "folded_f32"],
                        choices=list(VARIANTS))
    parser.add_argument("--trace-dir", default="/tmp/jaxloco_trace")
    parser.add_argument("--top", type=int, default=15)
    parser.add_argument("--skip-components", action="store_true")
    parser.add_argument("--out", default=None, help="write every figure to this JSON file")
    args = parser.parse_args(argv)
    dev = jax.devices()[0]
    n_mb = args.num_envs * args.steps // 4
    result = {"date": datetime.date.today().isoformat(), "command": " ".join(sys.argv),
              "device": f"{dev.platform} {dev.device_kind}", "jax": jax.__version__,
              "num_envs": args.num_envs, "steps": args.steps, "minibatch": n_mb}
    print(f"# update profile, {result['date']}, {result['device']}, jax {jax.__version__}, "
          f"{args.num_envs} x {args.steps}, minibatch {n_mb}")
    def save():  # after every part, so a run stopped by a time limit keeps what it measured
        if args.out:
            with open(args.out, "w") as f:
                json.dump(result, f, indent=1)

    if not args.skip_components:
        print("components (forward + backward at one minibatch):")
        result["components"] = components(n_mb, args.repeats)
        save()
    print("whole updates:")
    result["updates"], result["traces"] = [], []
    for name in args.variants:
        rows, traces = whole_updates([name], args.num_envs, args.steps, args.repeats,
                                     args.trace, args.trace_dir, args.top)
        result["updates"] += rows
        result["traces"] += traces
        save()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
