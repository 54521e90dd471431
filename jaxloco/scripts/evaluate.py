"""``jaxloco-evaluate``: evaluate policies with the paper's protocol, a thin command line over
``jaxloco.evaluation`` (``python examples/evaluate.py`` in a checkout runs the same).

    jaxloco-evaluate --run runs/paper                       # the full protocol
    jaxloco-evaluate --run runs/ours --run runs/mlp --out results/compare
    jaxloco-evaluate --run runs/ours@5000 --run runs/ours@10000   # two checkpoints
    jaxloco-evaluate --policy zero --num-robots 8 --terrains smooth stones \
        --levels 0 9 --duration 4 --velocities 0.5 1.0                 # a tiny CPU run
    jaxloco-evaluate --combine results/a/results.csv results/b/results.csv

Writes into ``--out`` (default ``results/<first method>``): ``results.csv`` (one row per
protocol, method, terrain, level and velocity), ``results.md`` (the paper's overall table, success
per terrain, stones by level, stones by velocity) and ``success.png`` (the paper's figure);
``--gif`` adds ``rollout.gif`` of one robot (needs ``MUJOCO_GL=egl`` or ``osmesa``).

Defaults are the paper's: every training and out-of-domain terrain, levels 0..9, 1000 robots,
20 s at 1.0 m/s, success > 4 m; the stones sweep over 0.1..1.0 m/s. That is
``15 x 10 x 1000 + 9 x 10 x 1000`` robots for 1000 steps each; use ``--num-robots`` to scale.
``--terrains`` takes names or the groups ``training``, ``ood``, ``all``. ``--terrain-collision``
evaluates in a robot whose other geoms also collide (the policy is unchanged; the protocol's
outcome then tells whether a policy trained with feet only relies on its legs passing through).
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
from pathlib import Path

from jaxloco import checkpoint, robot, terrain
from jaxloco import config as config_lib
from jaxloco import evaluation as ev
from jaxloco.config import EnvConfig
from jaxloco.policy import load_policy
from jaxloco.scripts import _help as help_lib

__all__ = ["main"]

GROUPS = {
    "training": terrain.TRAINING_TYPES,
    "ood": terrain.OOD_TYPES,
    "all": terrain.TRAINING_TYPES + terrain.OOD_TYPES,
}


def parse_args(argv=None) -> argparse.Namespace:
    d = ev.EvalConfig()
    p = argparse.ArgumentParser(description=__doc__, formatter_class=help_lib.HelpFormatter,
                                prog="evaluate.py", add_help=False)
    p.add_argument("-h", "--help", action="help", help="this help")
    src = p.add_argument_group("what to evaluate (repeat --run / --policy for several methods)")
    src.add_argument("--run", action="append", default=[],
                     help="a training run directory: its newest checkpoint, or RUN@STEP")
    src.add_argument("--policy", action="append", default=[], choices=sorted(ev.DUMMY_ACTIONS),
                     help="a constant dummy policy (zero: stand still, fold: collapse)")
    src.add_argument("--name", action="append", default=[],
                     help="method names, in the order of --run then --policy")
    src.add_argument("--combine", nargs="+", type=Path,
                     help="only merge existing results CSVs into tables and the figure "
                          "(default: none)")
    p.add_argument("--terrains", nargs="+", default=["all"],
                   help="terrain names or the groups training, ood, all")
    p.add_argument("--levels", nargs="+", type=int, default=list(d.levels),
                   help="difficulty levels 0..9")
    p.add_argument("--num-robots", type=int, default=d.num_robots,
                   help="robots per terrain, level and velocity")
    p.add_argument("--duration", type=float, default=d.duration_s, help="seconds")
    p.add_argument("--velocity", type=float, default=d.velocity, help="m/s, terrain protocol")
    p.add_argument("--velocities", nargs="+", type=float, default=list(d.sweep_velocities),
                   help="m/s, the stones sweep")
    p.add_argument("--sweep-levels", nargs="+", type=int,
                   help="levels of the stones sweep (default: --levels)")
    p.add_argument("--no-sweep", action="store_true", help="skip the velocity sweep")
    p.add_argument("--batch-size", type=int, default=d.batch_size, help="robots at once")
    p.add_argument("--seed", type=int, default=d.seed, help="seed of the robots' spawns")
    p.add_argument("--terrain-seed", type=int, default=d.terrain_seed,
                   help="evaluation tiles (training uses 0)")
    p.add_argument("--noise", action="store_true", help="keep the run's observation noise")
    p.add_argument("--action-delay", type=float, default=d.action_delay_s,
                   help="s, the robot's action delay (0: acts at once)")
    p.add_argument("--random-heading", action="store_true",
                   help="spawn at uniform headings, still commanded along world +x")
    p.add_argument("--spawn-heading", type=float, default=d.spawn_heading_deg,
                   help="degrees; spawn facing this way and hold it, still commanded along "
                        "world +x (180: the protocol walked backwards)")
    p.add_argument("--terrain-collision", choices=sorted(robot.TERRAIN_COLLISION),
                   help="which robot geoms collide with the terrain (default: each run's own; "
                        "'feet+knees' asks whether a feet-only policy steps through edges with "
                        "its knees)")
    p.add_argument("--out", type=Path, help="output directory (default: results/<first method>)")
    p.add_argument("--gif", action="store_true", help="also render rollout.gif of one robot")
    p.add_argument("--gif-terrain", default="stones", help="the GIF's terrain")
    p.add_argument("--gif-level", type=int, default=5, help="the GIF's level")
    return p.parse_args(argv)


def _terrains(names) -> tuple[str, ...]:
    out: list[str] = []
    for n in names:
        out += GROUPS.get(n, (n,))
    return tuple(dict.fromkeys(out))


def _run_and_step(spec: str) -> tuple[Path, int | None]:
    """``runs/x`` -> (runs/x, None); ``runs/x@200`` -> (runs/x, 200)."""
    head, sep, tail = spec.rpartition("@")
    if sep and tail.isdigit():
        return Path(head), int(tail)
    return Path(spec), None


def eval_config(args) -> ev.EvalConfig:
    return ev.EvalConfig(
        terrains=_terrains(args.terrains), levels=tuple(args.levels),
        num_robots=args.num_robots, duration_s=args.duration, velocity=args.velocity,
        sweep_terrain=None if args.no_sweep else "stones",
        sweep_velocities=tuple(args.velocities),
        sweep_levels=tuple(args.sweep_levels) if args.sweep_levels else None,
        batch_size=args.batch_size, seed=args.seed, terrain_seed=args.terrain_seed,
        observation_noise=args.noise, action_delay_s=args.action_delay,
        random_heading=args.random_heading, spawn_heading_deg=args.spawn_heading,
    )


def write_outputs(rows, out: Path) -> None:
    out.mkdir(parents=True, exist_ok=True)
    ev.write_csv(rows, out / "results.csv")
    md = ev.markdown_tables(rows, paper_reference=True)
    (out / "results.md").write_text(md)
    ev.plot_results(rows, out / "success.png")
    print(md)
    print(f"wrote {out / 'results.csv'}, {out / 'results.md'}, {out / 'success.png'}")


def _robot_of(args, base: EnvConfig) -> EnvConfig:
    """``base`` with ``--terrain-collision`` where it is given."""
    if args.terrain_collision is None:
        return base
    return dataclasses.replace(base, terrain_collision=args.terrain_collision)


def _check_inputs(args) -> list[tuple[Path, int | None, EnvConfig]]:
    """Every ``--combine`` CSV exists; every ``--run`` has a config and a checkpoint (so that a
    typo in the last one does not end the evaluation after the first ones have run)."""
    for path in args.combine or ():
        if not path.is_file():
            raise config_lib.ConfigError(f"--combine {path}: "
                                       f"{'is a directory' if path.is_dir() else 'no such file'}")
    runs = []
    for spec in args.run:
        run, step = _run_and_step(spec)
        base = config_lib.load_config(run).env
        steps = checkpoint.checkpoint_steps(run)
        if not steps:
            raise checkpoint.CheckpointError(f"--run {spec}: no checkpoint under {run}/checkpoints")
        if step is not None and step not in steps:
            raise checkpoint.CheckpointError(f"--run {spec}: no checkpoint {step} under "
                                             f"{run}/checkpoints; it has {steps}")
        runs.append((run, step, _robot_of(args, base)))
    return runs


def main(argv: list[str] | None = None) -> int:
    """Run ``jaxloco-evaluate`` with ``argv`` (default: the process's arguments).

    Args:
      argv: the arguments after the program name.

    Returns:
      The exit status: 0 done, 2 a bad argument, config or checkpoint (one line on stderr).
    """
    args = parse_args(argv)
    try:
        return _main(args)
    except (config_lib.ConfigError, checkpoint.CheckpointError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2


def _main(args) -> int:
    runs = _check_inputs(args)
    if args.combine:
        rows = [r for path in args.combine for r in ev.read_csv(path)]
        write_outputs(rows, args.out or Path("results/combined"))
        return 0
    if not args.run and not args.policy:
        print("error: give --run, --policy or --combine", file=sys.stderr)
        return 2
    try:
        cfg = eval_config(args)
    except ValueError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    names = iter(args.name)
    rows, first_policy = [], None
    for run, step, base in runs:
        name = next(names, None)

        def loader(obs, run=run, step=step, name=name):
            return load_policy(run, step, obs_example=obs, name=name)

        result = ev.evaluate_policy(loader, base, cfg, progress=True)
        rows += result
        first_policy = first_policy or (loader, base, result[0]["method"])
    for policy_name in args.policy:
        policy = ev.constant_policy(policy_name)
        policy = policy._replace(name=next(names, policy_name))
        env = _robot_of(args, EnvConfig())
        rows += ev.evaluate_policy(policy, env, cfg, progress=True)
        first_policy = first_policy or (policy, env, policy.name)
    out = args.out or Path("results") / rows[0]["method"]
    write_outputs(rows, out)
    if args.gif and first_policy is not None:
        policy, base, _ = first_policy
        why = ev.render_gif(policy, base, args.gif_terrain, args.gif_level, out / "rollout.gif",
                            velocity=args.velocity)
        print(why or f"wrote {out / 'rollout.gif'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
