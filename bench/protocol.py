"""The paper's full evaluation protocol in resumable parts, for device commands of a few minutes.

The whole protocol of one policy (``jaxloco.evaluation``'s defaults: 15 terrains x levels 0-9 x
1000 robots for 20 s at 1 m/s, the stones sweep over 0.1..1.0 m/s at levels 0-9, and the six
training terrains at uniform random spawn headings) is 310,000 robot-episodes of 1000 control
steps: more than one 10-minute command on one GPU. It is cut into 31 parts of 10 levels x
``--num-robots`` robots each:

* ``terrain-<name>``: one terrain of the paper's protocol (15 parts);
* ``sweep-<v>``: the stones velocity sweep at one commanded speed (10 parts);
* ``heading-<name>``: one training terrain at random spawn headings, still commanded along world
  +x (6 parts; rows named ``<method>-random-heading``).

Each part's rows go to ``<results>/<method>-<step>/<part>.csv``, written atomically when the part
ends. A part whose CSV exists is skipped, so the next command goes on where this one stopped, and
``--time-limit`` starts no part once the time left is shorter than the longest part so far.

    python bench/protocol.py run policies/paper-footmap-attention --time-limit 500
    python bench/protocol.py run policies/flat-mlp --num-robots 4 --duration 2 --parts sweep-0.5
    python bench/protocol.py report docs/results/protocol/paper-footmap-attention-1678

``report`` combines a folder's CSVs into ``results.csv``, ``results.md`` (the paper's tables,
with the missing parts listed) and ``success.png``.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

from jaxloco import checkpoint
from jaxloco import config as config_lib
from jaxloco import evaluation as ev
from jaxloco import terrain as terrain_lib
from jaxloco.policy import load_policy

RESULTS = Path("docs/results/protocol")


def parts() -> dict[str, dict]:
    """Every part's name -> the ``EvalConfig`` fields that differ from the paper's defaults."""
    out: dict[str, dict] = {}
    for name in terrain_lib.TRAINING_TYPES + terrain_lib.OOD_TYPES:
        out[f"terrain-{name}"] = dict(terrains=(name,), sweep_terrain=None)
    for v in ev.EvalConfig().sweep_velocities:
        out[f"sweep-{v:.1f}"] = dict(terrains=(), sweep_velocities=(v,))
    for name in terrain_lib.TRAINING_TYPES:
        out[f"heading-{name}"] = dict(terrains=(name,), sweep_terrain=None, random_heading=True)
    return out


def _write_atomic(rows: list[dict], path: Path) -> None:
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    ev.write_csv(rows, tmp)
    os.replace(tmp, path)


def run(args) -> int:
    run_dir = Path(args.run)
    steps = checkpoint.checkpoint_steps(run_dir)
    if not steps:
        print(f"error: run {run_dir}: no checkpoint under {run_dir}/checkpoints", file=sys.stderr)
        return 2
    step = steps[-1]
    method = args.name or run_dir.name
    out = args.results / f"{method}-{step}"
    out.mkdir(parents=True, exist_ok=True)
    table = parts()
    unknown = [p for p in args.parts or () if p not in table]
    if unknown:
        print(f"error: --parts {unknown}: unknown; known: {list(table)}", file=sys.stderr)
        return 2
    todo = [p for p in (args.parts or table) if not (out / f"{p}.csv").exists()]
    print(f"{method} at checkpoint {step}: {len(table) - len(todo)} of {len(table)} parts done, "
          f"{len(todo)} to run into {out}", flush=True)
    base = config_lib.load_config(run_dir).env
    t0, longest = time.perf_counter(), 0.0
    for part in todo:
        left = None if args.time_limit is None else args.time_limit - (time.perf_counter() - t0)
        if left is not None and left < longest:
            print(f"stopped: {left:.0f} s left, the longest part took {longest:.0f} s; "
                  f"the next command goes on with {part}", flush=True)
            break
        fields = table[part]
        cfg = ev.EvalConfig(**fields, num_robots=args.num_robots, duration_s=args.duration,
                            batch_size=args.batch_size)
        name = f"{method}-random-heading" if fields.get("random_heading") else method

        def loader(obs, name=name):
            return load_policy(run_dir, step, obs_example=obs, name=name)

        start = time.perf_counter()
        rows = ev.evaluate_policy(loader, base, cfg, progress=False)
        took = time.perf_counter() - start
        longest = max(longest, took)
        _write_atomic(rows, out / f"{part}.csv")
        success = sum(r["success"] for r in rows) / len(rows)
        print(f"{part}: {len(rows)} rows, mean success {100 * success:.1f} %, {took:.1f} s",
              flush=True)
    return 0


def report(args) -> int:
    folder = Path(args.folder)
    files = sorted(p for p in folder.glob("*.csv") if p.name != "results.csv")
    if not files:
        print(f"error: {folder}: no part CSVs", file=sys.stderr)
        return 2
    rows = [r for path in files for r in ev.read_csv(path)]
    missing = [p for p in parts() if not (folder / f"{p}.csv").exists()]
    ev.write_csv(rows, folder / "results.csv")
    md = ev.markdown_tables(rows, paper_reference=True)
    if missing:
        md += f"\n\nParts not yet run: {', '.join(missing)}.\n"
    (folder / "results.md").write_text(md)
    ev.plot_results(rows, folder / "success.png")
    print(md)
    return 0


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    sub = p.add_subparsers(dest="command", required=True)
    r = sub.add_parser("run", help="run the parts not yet done")
    r.add_argument("run", help="a run directory or exported policy (its newest checkpoint)")
    r.add_argument("--name", help="the method's name (default: the folder's name)")
    r.add_argument("--parts", nargs="+", help="only these parts (default: all)")
    r.add_argument("--num-robots", type=int, default=1000, help="robots per level and part")
    r.add_argument("--duration", type=float, default=20.0, help="s per episode")
    r.add_argument("--batch-size", type=int, default=10_000, help="robots at once")
    r.add_argument("--time-limit", type=float, help="s; no part starts that may not end in time")
    r.add_argument("--results", type=Path, default=RESULTS, help="where the parts' CSVs go")
    c = sub.add_parser("report", help="combine a folder's parts into results.csv/.md/.png")
    c.add_argument("folder", type=Path)
    args = p.parse_args(argv)
    try:
        return run(args) if args.command == "run" else report(args)
    except (config_lib.ConfigError, checkpoint.CheckpointError, ValueError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
