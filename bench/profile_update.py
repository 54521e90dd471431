"""Where a PPO update of the attention encoders spends its time, and what each fast path buys.

Three parts, all at the paper's batch (4096 x 24 = 98,304 samples, 5 epochs x 4 minibatches of
24,576) unless ``--num-envs`` says otherwise:

1. **Components** at one minibatch (forward + backward of each piece alone, median of
   ``--repeats``; each row independent: one that fails prints and records its error):

   - the per-cell CNN (conv_0 1 -> 16, ELU, conv_1 16 -> 57, 5x5 SAME) with the 57-channel
     layer as it was (``lax.conv``, 57 output channels) and padded to 64 channels (the
     ``"xla"`` form now), in float32 and bfloat16;
   - the 64-padded float32 CNN at ``precision=`` DEFAULT, HIGH (TF32 on NVIDIA) and HIGHEST
     (full float32): does XLA's default already use TF32 for cuDNN's convolutions?
   - the same in the NCHW / OIHW layout (the input given NCHW, the output left NCHW);
   - actor + critic: their two CNNs (same input) as two separate CNNs in one jitted function,
     and fused into one (conv_0 1 -> 32, conv_1 a grouped convolution, 2 groups of 16 -> 64),
     float32 and bfloat16;
   - the im2col form (``_Conv(impl="im2col")``: patches, then one matrix product) and the
     banded form (``impl="banded"``: one matrix product per output row against a block-banded
     matrix of the kernel), float32, bfloat16 and float32 at TF32;
   - the single-query attention as flax's MHA and in the folded form; the policy MLP; one Adam
     step; the epoch's minibatch gather.
2. **Whole updates** (``ppo.update``, jitted) for the variants named in ``--variants``
   (``NetworkConfig`` overrides, :data:`VARIANTS`), median of ``--repeats`` after a warm-up,
   with compile time. ``--time-budget S`` starts no further variant once ``S`` seconds have
   passed since the start (the skipped ones are printed and listed in the JSON).
3. **A profiler trace** of two updates of ``--trace`` variants (``jax.profiler``, perfetto
   JSON): the device kernels summed by name, the top ones printed with their share, grouped into
   convolution / matrix products / reductions+elementwise fusions / copies and gathers.

The JSON (``--out``) is written after the components and after every variant, so a run stopped
by a time limit keeps what it measured.

Usage (the GPU machine)::

    python3 bench/profile_update.py --out $OUT/profile.json --time-budget 420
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
    # the folded encoder with its convolutions and attention products at TF32 / full float32
    "folded_tf32": dict(attention_impl="folded", matmul_precision="tensorfloat32"),
    "folded_highest": dict(attention_impl="folded", matmul_precision="float32"),
    "flax_bf16": dict(attention_impl="flax", compute_dtype="bfloat16"),
    # the convolutions as im2col + one matrix product (the CPU's form) on the GPU too
    "im2col_f32": dict(attention_impl="folded", conv_impl="im2col"),
    "im2col_tf32": dict(attention_impl="folded", conv_impl="im2col",
                        matmul_precision="tensorfloat32"),
    "im2col_bf16": dict(attention_impl="folded", conv_impl="im2col", compute_dtype="bfloat16"),
    # the convolutions as one banded matrix product per output row (the ``kh`` input rows
    # under it times a block-banded ``(5 x 11 x cin, 11 x cout)`` matrix of the kernel): 2.2x
    # the convolution's multiply-adds, in one large dense product instead of cuDNN's kernels
    "banded_f32": dict(attention_impl="folded", conv_impl="banded"),
    "banded_tf32": dict(attention_impl="folded", conv_impl="banded",
                        matmul_precision="tensorfloat32"),
    "banded_bf16": dict(attention_impl="folded", conv_impl="banded", compute_dtype="bfloat16"),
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


_NHWC = ("NHWC", "HWIO", "NHWC")
_NCHW = ("NCHW", "OIHW", "NCHW")
_PRECISION_ROWS = (("DEFAULT", jax.lax.Precision.DEFAULT), ("HIGH (TF32)", jax.lax.Precision.HIGH),
                   ("HIGHEST (full float32)", jax.lax.Precision.HIGHEST))


def _conv(a, k, dtype, precision=None, dims=_NHWC, groups: int = 1):
    """One 5x5 SAME ``lax.conv`` of ``a`` with kernel ``k``, both cast to ``dtype``."""
    return jax.lax.conv_general_dilated(
        a.astype(dtype), k.astype(dtype), (1, 1), "SAME", dimension_numbers=dims,
        feature_group_count=groups, precision=precision)


def _sq(y) -> jnp.ndarray:
    """The scalar the component benchmarks differentiate: sum of squares in float32."""
    return jnp.sum(jnp.square(y.astype(jnp.float32)))


def _cnn(dtype, precision=None, dims=_NHWC, groups: int = 1):
    """``loss((w0, w1), x)`` of conv_0 -> ELU -> conv_1 (``groups``: conv_1's feature groups)."""

    def loss(p, x):
        return _sq(_conv(jax.nn.elu(_conv(x, p[0], dtype, precision, dims)), p[1], dtype,
                         precision, dims, groups))

    return loss


def _cnn_rows(key, n: int) -> list[tuple[str, object]]:
    """``(name, build)`` of every CNN row; ``build() -> (loss, params, inputs)``.

    Shapes: ``x (n, 17, 11, 1)``; conv_0 1 -> 16 channels, conv_1 16 -> ``cout`` (57 as the
    paper's layer, 64 as the ``"xla"`` form pads it); kernels HWIO unless the row says OIHW.
    """
    x = jax.random.normal(key, (n, *SCAN_SHAPE, 1))
    w = lambda *shape: 0.05 * jax.random.normal(key, shape)
    f32, bf16 = jnp.float32, jnp.bfloat16
    rows: list[tuple[str, object]] = []
    for cout, dtype in ((57, f32), (64, f32), (57, bf16), (64, bf16)):  # the rows as they were
        rows.append((f"cnn 1->16->{cout} lax.conv {jnp.dtype(dtype).name}",
                     lambda cout=cout, dtype=dtype: (_cnn(dtype), (w(5, 5, 1, 16),
                                                                  w(5, 5, 16, cout)), (x,))))
    for label, prec in _PRECISION_ROWS:
        rows.append((f"cnn 1->16->64 lax.conv float32 precision={label}",
                     lambda prec=prec: (_cnn(f32, prec), (w(5, 5, 1, 16), w(5, 5, 16, 64)),
                                        (x,))))
    rows.append(("cnn 1->16->64 lax.conv float32 NCHW/OIHW (input given NCHW, output NCHW)",
                 lambda: (_cnn(f32, dims=_NCHW), (w(16, 1, 5, 5), w(64, 16, 5, 5)),
                          (jnp.transpose(x, (0, 3, 1, 2)),))))
    for dtype in (f32, bf16):
        name = jnp.dtype(dtype).name

        def separate(p, x, dtype=dtype):
            return _cnn(dtype)(p[:2], x) + _cnn(dtype)(p[2:], x)

        rows.append((f"actor+critic separate: 2 x cnn 1->16->64 lax.conv {name}",
                     lambda separate=separate: (separate, (w(5, 5, 1, 16), w(5, 5, 16, 64),
                                                           w(5, 5, 1, 16), w(5, 5, 16, 64)),
                                                (x,))))
        rows.append((f"actor+critic fused: cnn 1->32 -> grouped(2) 32->2x64 lax.conv {name}",
                     lambda dtype=dtype: (_cnn(dtype, groups=2),
                                          (w(5, 5, 1, 32), w(5, 5, 16, 128)), (x,))))
    for impl, what in (("im2col", "patches + one matmul"),
                       ("banded", "one banded matmul per output row")):
        for dtype in (f32, bf16):
            rows.append((f"cnn 1->16->57 {impl} (_Conv: {what}) {jnp.dtype(dtype).name}",
                         lambda dtype=dtype, impl=impl: _conv_cnn(key, x, dtype, impl)))
        rows.append((f"cnn 1->16->57 {impl} (_Conv: {what}) float32 precision=HIGH (TF32)",
                     lambda impl=impl: _conv_cnn(key, x, f32, impl, jax.lax.Precision.HIGH)))
    return rows


def _conv_cnn(key, x, dtype, impl: str, precision=None):
    """``(loss, params, (x,))`` of the encoder's two ``_Conv`` layers in the ``impl`` form."""
    c0 = networks._Conv(16, (5, 5), impl=impl, dtype=dtype, precision=precision)
    c1 = networks._Conv(57, (5, 5), impl=impl, dtype=dtype, precision=precision)
    params = (c0.init(key, x[:1]), c1.init(key, jnp.zeros((1, *SCAN_SHAPE, 16))))

    def loss(p, x):
        return _sq(c1.apply(p[1], jax.nn.elu(c0.apply(p[0], x))))

    return loss, params, (x,)


def _error_text(e: BaseException) -> str:
    """``"Type: message"`` on one line, at most 400 characters."""
    return f"{type(e).__name__}: {' '.join(str(e).split())}"[:400]


def components(n: int, repeats: int) -> list[dict]:
    """Forward + backward of each piece of the footmap-attention actor-critic alone.

    Each row is independent: one that fails (an unsupported precision, memory) prints an error
    line, is recorded with its ``"error"`` and the next one runs.
    """
    key = jax.random.key(0)
    rows = []

    def timed(name, make):
        """One row: ``make() -> (fn, args)``, ``jax.jit(fn)(*args)`` timed."""
        try:
            fn, args = make()
            first, med = _time(jax.jit(fn), *args, repeats=repeats)
        except Exception as e:  # one row's failure must not end the run
            rows.append({"component": name, "error": _error_text(e)})
            print(f"  {name:72s}     ERROR {_error_text(e)}", flush=True)
            return
        rows.append({"component": name, "fwd_bwd_ms": 1e3 * med, "first_s": first})
        print(f"  {name:72s} {1e3 * med:9.2f} ms", flush=True)

    def row(name, build):
        """A forward + backward row: ``build() -> (loss, params, inputs)``, d loss / d params."""

        def make():
            loss, params, inputs = build()
            return jax.grad(loss), (params, *inputs)

        timed(name, make)

    for name, build in _cnn_rows(key, n):
        row(name, build)
    ms = {r["component"]: r.get("fwd_bwd_ms") for r in rows}
    for dtype in ("float32", "bfloat16"):
        sep = ms.get(f"actor+critic separate: 2 x cnn 1->16->64 lax.conv {dtype}")
        fused = ms.get(f"actor+critic fused: cnn 1->32 -> grouped(2) 32->2x64 lax.conv {dtype}")
        single = ms.get(f"cnn 1->16->64 lax.conv {dtype}")
        if sep and fused and single:
            print(f"  actor+critic {dtype}: fused {fused:.2f} ms, separate {sep:.2f} ms, "
                  f"2 x single {2 * single:.2f} ms (fused / separate {fused / sep:.2f})")

    cfg = networks.NetworkConfig()
    tokens = jax.random.normal(key, (n, 187, cfg.d_model))
    query = jax.random.normal(key, (n, cfg.d_model))
    import flax.linen as nn

    def attention(impl, dtype):
        if impl == "flax":
            mod = nn.MultiHeadDotProductAttention(num_heads=cfg.num_heads, qkv_features=64,
                                                  out_features=64)
            params = mod.init(key, query[:1, None], tokens[:1], tokens[:1])
            loss = lambda p, q, t: _sq(mod.apply(p, q[:, None], t, t))
        else:
            mod = networks._SingleQueryAttention(cfg.num_heads, dtype=dtype)
            params = mod.init(key, query[:1], tokens[:1])
            loss = lambda p, q, t: _sq(mod.apply(p, q, t))
        return loss, params, (query, tokens)

    for impl, dtype in (("flax", None), ("folded", None), ("folded", jnp.bfloat16)):
        row(f"attention {impl} {'bfloat16' if dtype else 'float32'}",
            lambda impl=impl, dtype=dtype: attention(impl, dtype))

    mlp = networks._MLP((512, 256, 128), 12, "elu")
    xin = jax.random.normal(key, (n, 112))
    row("policy MLP 112-512-256-128-12",
        lambda: (lambda p, x: _sq(mlp.apply(p, x)), mlp.init(key, xin[:1]), (xin,)))

    tx = optax.chain(optax.clip_by_global_norm(1.0), optax.scale_by_adam())

    def adam_step():
        params = networks.make_actor_critic(cfg).init(key, _obs(key, 1))

        def adam(params, opt, grads):
            upd, opt = tx.update(grads, opt, params)
            return jax.tree.map(lambda p, u: p - 1e-4 * u, params, upd), opt

        return adam, (params, tx.init(params), params)

    timed("Adam step (all parameters)", adam_step)

    def gather():
        fn = lambda o, p: jax.tree.map(lambda a: a[p].reshape(4, n, *a.shape[1:]), o)
        return fn, (_obs(key, 4 * n), jax.random.permutation(key, 4 * n))

    timed("epoch gather of the observations (4 minibatches)", gather)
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
        try:
            update, state, rollout = build_update(VARIANTS[name], num_envs, steps)
            t0 = time.perf_counter()
            compiled = update.lower(state, rollout, jax.random.key(2)).compile()
            compile_s = time.perf_counter() - t0
            _, med = _time(compiled, state, rollout, jax.random.key(3), repeats=repeats)
        except Exception as e:  # one variant's failure (memory, precision) must not end the run
            rows.append({"variant": name, "overrides": VARIANTS[name], "error": _error_text(e)})
            print(f"  {name:14s} ERROR {_error_text(e)}", flush=True)
            continue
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
    parser.add_argument("--time-budget", type=float, default=None, metavar="SECONDS",
                        help="start no further whole-update variant once this many seconds "
                             "have passed since the start (the one under way finishes)")
    parser.add_argument("--out", default=None, help="write every figure to this JSON file")
    args = parser.parse_args(argv)
    t_start = time.perf_counter()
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
    result["updates"], result["traces"], result["skipped_variants"] = [], [], []
    for i, name in enumerate(args.variants):
        elapsed = time.perf_counter() - t_start
        if args.time_budget is not None and elapsed > args.time_budget:
            result["skipped_variants"] = list(args.variants[i:])
            print(f"  time budget {args.time_budget:.0f} s spent ({elapsed:.0f} s): skipped "
                  f"{' '.join(args.variants[i:])}", flush=True)
            break
        rows, traces = whole_updates([name], args.num_envs, args.steps, args.repeats,
                                     args.trace, args.trace_dir, args.top)
        result["updates"] += rows
        result["traces"] += traces
        save()
    result["elapsed_s"] = time.perf_counter() - t_start
    save()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
