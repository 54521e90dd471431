"""The attention encoders' 57-channel convolution in each form: right first, then how fast.

For the paper's layer (a 17 x 11 map, 16 -> 57 channels, 5 x 5 SAME) at one PPO minibatch:

1. **Check** every form against ``lax.conv`` at full float32 (``Precision.HIGHEST``) on fresh
   random inputs: the output and both gradients (input, kernel) as ``|out - ref| / |ref|``.
   float32 forms should land near 1e-6 (TF32 products near 3e-4), bfloat16 between 1e-3 and 1e-2.
2. **Time** the forward pass and forward + backward (both gradients) of each form, median of
   ``--repeats`` after a warm-up, rotating among ``--sets`` input sets so repeated calls do not
   read one cached buffer; with the multiply-adds of the direct convolution as TFLOP/s.

Forms: ``xla`` (``lax.conv``, output channels padded to 64, as ``_Conv(impl="xla")``) and
``taps`` (``jaxloco._conv_taps``: Pallas kernels of shifted matrix products), in float32 and
bfloat16.

Usage::

    python3 bench/conv_forms.py --out $OUT/conv_forms.json        # the GPU
    python3 bench/conv_forms.py --n 64 --repeats 2                # CPU smoke run (interpreted)
"""

from __future__ import annotations

import argparse
import datetime
import json
import statistics
import sys
import time

import jax
import jax.numpy as jnp

from jaxloco._conv_taps import conv_same_taps, flops


def _xla(x, k):
    pad = -k.shape[-1] % 8
    kp = jnp.pad(k, ((0, 0), (0, 0), (0, 0), (0, pad)))
    y = jax.lax.conv_general_dilated(x, kp, (1, 1), "SAME",
                                     dimension_numbers=("NHWC", "HWIO", "NHWC"))
    return y[..., : k.shape[-1]]


def _ref(x, k):
    return jax.lax.conv_general_dilated(x, k, (1, 1), "SAME",
                                        dimension_numbers=("NHWC", "HWIO", "NHWC"),
                                        precision=jax.lax.Precision.HIGHEST)


FORMS = {"xla": _xla, "taps": conv_same_taps}
DTYPES = {"float32": jnp.float32, "bfloat16": jnp.bfloat16}


def _rel(a, b) -> float:
    a, b = jnp.asarray(a, jnp.float32), jnp.asarray(b, jnp.float32)
    return float(jnp.linalg.norm(a - b) / jnp.linalg.norm(b))


def _inputs(key, n, shape=(17, 11, 16, 57)):
    h, w, cin, cout = shape
    kx, kk, kd = jax.random.split(key, 3)
    x = jax.random.normal(kx, (n, h, w, cin))
    k = jax.random.normal(kk, (5, 5, cin, cout)) / (5 * 5 * cin) ** 0.5
    dy = jax.random.normal(kd, (n, h, w, cout))
    return x, k, dy


def check(n: int, seed: int) -> list[dict]:
    x, k, dy = _inputs(jax.random.key(seed), n)
    ref = jax.jit(_ref)(x, k)
    gref = jax.jit(jax.grad(lambda x, k: jnp.sum(_ref(x, k) * dy), (0, 1)))(x, k)
    rows = []
    for form, fn in FORMS.items():
        for dname, dt in DTYPES.items():
            row = {"form": form, "dtype": dname}
            try:
                f = jax.jit(lambda x, k, fn=fn, dt=dt: fn(x.astype(dt), k.astype(dt)))
                y = jnp.full(ref.shape, jnp.nan).at[:].set(f(x, k))  # every element written
                g = jax.jit(jax.grad(
                    lambda x, k, fn=fn, dt=dt: jnp.sum(fn(x.astype(dt), k.astype(dt))
                                                       .astype(jnp.float32) * dy), (0, 1)))(x, k)
                row.update(out=_rel(y, ref), dx=_rel(g[0], gref[0]), dk=_rel(g[1], gref[1]),
                           finite=bool(jnp.isfinite(y).all()))
            except Exception as e:  # a form that fails to lower must not end the run
                row["error"] = f"{type(e).__name__}: {' '.join(str(e).split())}"[:600]
            rows.append(row)
            print(f"  check {form:5s} {dname:9s} " + (
                f"out {row['out']:.2e}  dx {row['dx']:.2e}  dk {row['dk']:.2e}"
                if "error" not in row else "ERROR " + row["error"]), flush=True)
    return rows


def _median_time(fn, sets, repeats) -> float:
    jax.block_until_ready(fn(*sets[0]))
    times = []
    for i in range(repeats):
        args = sets[i % len(sets)]
        t0 = time.perf_counter()
        jax.block_until_ready(fn(*args))
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def timing(n: int, repeats: int, nsets: int, ok: set) -> list[dict]:
    sets = [_inputs(jax.random.key(100 + i), n) for i in range(nsets)]
    macs = flops(n, 17, 11, 5, 5, 16, 57)
    rows = []
    for form, fn in FORMS.items():
        for dname, dt in DTYPES.items():
            if (form, dname) not in ok:
                continue
            row = {"form": form, "dtype": dname, "n": n}
            try:
                cast = [(x.astype(dt), k.astype(dt), dy.astype(dt)) for x, k, dy in sets]
                fwd = jax.jit(lambda x, k, dy, fn=fn: fn(x, k))
                bwd = jax.jit(jax.grad(lambda x, k, dy, fn=fn: jnp.sum(
                    (fn(x, k) * dy).astype(jnp.float32)), (0, 1)))
                row["fwd_ms"] = 1e3 * _median_time(fwd, cast, repeats)
                row["fwd_bwd_ms"] = 1e3 * _median_time(bwd, cast, repeats)
                row["fwd_tflops"] = 2 * macs / (row["fwd_ms"] * 1e-3) / 1e12
                row["fwd_bwd_tflops"] = 3 * 2 * macs / (row["fwd_bwd_ms"] * 1e-3) / 1e12
            except Exception as e:
                row["error"] = f"{type(e).__name__}: {' '.join(str(e).split())}"[:600]
            rows.append(row)
            print(f"  time  {form:5s} {dname:9s} " + (
                f"fwd {row['fwd_ms']:7.3f} ms ({row['fwd_tflops']:5.1f} TFLOP/s)   fwd+bwd "
                f"{row['fwd_bwd_ms']:7.3f} ms ({row['fwd_bwd_tflops']:5.1f} TFLOP/s)"
                if "error" not in row else "ERROR " + row["error"]), flush=True)
    return rows


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--n", type=int, default=24576, help="samples (a PPO minibatch)")
    p.add_argument("--check-n", type=int, default=96)
    p.add_argument("--repeats", type=int, default=20)
    p.add_argument("--sets", type=int, default=3)
    p.add_argument("--out", default=None)
    a = p.parse_args(argv)
    dev = jax.devices()[0]
    result = {"date": datetime.date.today().isoformat(), "command": " ".join(sys.argv),
              "device": f"{dev.platform} {dev.device_kind}", "jax": jax.__version__}
    print(f"# conv forms, {result['date']}, {result['device']}, jax {jax.__version__}")
    result["check"] = check(a.check_n, seed=7)
    if a.out:  # the check alone, in case the timing is cut short
        with open(a.out, "w") as f:
            json.dump(result, f, indent=1)
    tol = {"float32": 1e-3, "bfloat16": 2e-2}
    ok = {(r["form"], r["dtype"]) for r in result["check"]
          if "error" not in r and max(r["out"], r["dx"], r["dk"]) < tol[r["dtype"]]}
    result["timing"] = timing(a.n, a.repeats, a.sets, ok)
    if a.out:
        with open(a.out, "w") as f:
            json.dump(result, f, indent=1)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
