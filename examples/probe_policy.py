"""Probe a trained policy beyond the paper's protocol: how it walks in each command direction,
whether it turns to a new target heading, and which commands and velocities it saw in training
(its observation normaliser).

    python examples/probe_policy.py policies/paper-footmap-attention
    python examples/probe_policy.py policies/flat-mlp --random-heading --duration 3
    python examples/probe_policy.py policies/paper-mlp --heading --duration 8
    python examples/probe_policy.py policies/paper-mlp --terms --terrain stairs_up --level 2 \
        --duration 10                           # where the reward goes ahead and backwards

The normaliser's running means are over every observation of the run (the checkpoint's
``TrainState.normalizer``); commands are sampled with mean 0, so a far-from-zero mean forward
command says the robots turned their heading relative to their commands.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import jax
import numpy as np

from jaxloco import config as config_lib
from jaxloco import evaluation as ev
from jaxloco.policy import load_policy


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("run", type=Path, help="a run directory or an exported policy")
    p.add_argument("--step", type=int, default=None, help="checkpoint (default the newest)")
    p.add_argument("--directions", nargs="+", type=float, default=list(ev.SWEEP_DIRECTIONS_DEG),
                   help="degrees to the left of the robot's heading")
    p.add_argument("--num-robots", type=int, default=16)
    p.add_argument("--duration", type=float, default=3.0, help="seconds")
    p.add_argument("--velocity", type=float, default=1.0, help="m/s")
    p.add_argument("--random-heading", action="store_true", help="spawn at random headings")
    p.add_argument("--heading", action="store_true",
                   help="probe heading tracking instead: a target heading at each --offsets "
                        "(degrees to the left) with --velocity m/s along it, for --duration s")
    p.add_argument("--offsets", nargs="+", type=float, default=list(ev.HEADING_OFFSETS_DEG),
                   help="target headings of --heading, degrees to the left of the spawn heading")
    p.add_argument("--terms", action="store_true",
                   help="report the reward terms instead: the protocol's walk along +x on one "
                        "tile, spawned facing each --spawn-headings (0 ahead, 180 backwards)")
    p.add_argument("--spawn-headings", nargs="+", type=float, default=[0.0, 180.0],
                   help="degrees, world frame, for --terms")
    p.add_argument("--terrain", default="smooth", help="the tile of --terms and the others")
    p.add_argument("--level", type=int, default=0, help="its level")
    args = p.parse_args(argv)

    base = config_lib.load_config(args.run).env
    loaded = {}

    def loader(obs):
        loaded["policy"] = load_policy(args.run, args.step, obs_example=obs)
        return loaded["policy"]

    headings = (" ".join(f"{h:g}" for h in args.spawn_headings) if args.terms
                else "random" if args.random_heading else "0")
    print(f"{args.run}: {args.num_robots} robots, {args.velocity} m/s for {args.duration} s, "
          f"heading {headings}")
    tile = dict(terrain_name=args.terrain, level=args.level)
    if args.terms:
        rows = ev.reward_breakdown(loader, base, args.spawn_headings, num_robots=args.num_robots,
                                   duration_s=args.duration, velocity=args.velocity, **tile)
        print(f"{args.terrain} level {args.level}, walked along +x; per step walked:")
        print("heading deg | distance m | tracking m/s | power W | survival | reward | "
              + " | ".join(rows[0]["terms"]))
        for r in rows:
            print(f"{r['spawn_heading_deg']:11.0f} | {r['distance_m']:10.2f} | "
                  f"{r['tracking_error']:12.3f} | {r['power']:7.1f} | {r['survival']:8.2f} | "
                  f"{r['reward']:.5f} | " + " | ".join(f"{v:+.5f}" for v in r["terms"].values()))
        print("per foot (FR, FL, RR, RL), after the first second: share of steps in the air, "
              "mean and peak clearance in the air (m), share of steps striking an edge")
        print("heading deg | " + " | ".join(rows[0]["feet"]))
        for r in rows:
            print(f"{r['spawn_heading_deg']:11.0f} | " + " | ".join(
                " ".join(f"{x:.3f}" for x in v) for v in r["feet"].values()))
    elif args.heading:
        rows = ev.heading_response(loader, base, args.offsets, num_robots=args.num_robots,
                                   duration_s=args.duration, velocity=args.velocity,
                                   random_heading=args.random_heading, **tile)
        print("target deg | turned to 15 deg | time to turn s | error in the last s, deg | "
              "speed along m/s | survival")
        for r in rows:
            print(f"{r['offset_deg']:10.0f} | {r['turned']:16.2f} | {r['time_to_turn_s']:14.2f} | "
                  f"{r['final_error_deg']:24.1f} | {r['speed_along']:15.2f} | "
                  f"{r['survival']:8.2f}")
    else:
        rows = ev.direction_sweep(loader, base, args.directions, num_robots=args.num_robots,
                                  duration_s=args.duration, velocity=args.velocity,
                                  random_heading=args.random_heading, **tile)
        print("direction deg | path m | speed along m/s | base z m | mean max|action| | survival")
        for r in rows:
            print(f"{r['direction_deg']:13.0f} | {r['path_m']:6.2f} | {r['speed_along']:15.2f} | "
                  f"{r['base_z']:8.3f} | {r['max_abs_action']:16.2f} | {r['survival']:8.2f}")

    stats = jax.tree.leaves(loaded["policy"].params.normalizer.mean)
    proprio = np.asarray(stats[0]) if stats and np.ndim(stats[0]) == 1 else None
    if proprio is not None and proprio.shape[0] >= 12:
        lin, cmd = base.obs_scales.lin_vel, base.obs_scales.command
        print(f"training means (normaliser): base velocity "
              f"{np.round(proprio[0:2] / lin, 3)} m/s, observed command "
              f"{np.round(proprio[9:11] / np.asarray(cmd[:2]), 3)} m/s (forward, left)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
