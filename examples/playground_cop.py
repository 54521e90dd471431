"""MuJoCo Playground's Go1 trained by brax PPO with and without the paper's CoP stability term.

The stability term comes from jaxloco's public primitives (``jaxloco.stability.cop_margin`` of
the Go1's own foot sites and contact forces, ``jaxloco.interop.playground``). Two runs, the same
in everything else: environment (``Go1JoystickFlatTerrain`` by default), seed, environment steps,
Playground's tuned brax PPO settings, its Go1 domain randomization and its brax wrapper
(``jaxloco.interop.playground.train_go1``, which calls ``brax.training.agents.ppo.train`` as
Playground's training script does):

* ``stability``: the Go1's reward plus ``weight * stability_reward(margin) * dt``;
* ``baseline``: the same wrapper with weight 0, i.e. Playground's reward and observation
  unchanged (the margin is only logged, so both runs report it).

At each of brax's evaluations (``--num-evals``, each ``num_eval_envs`` episodes of at most
``episode_length`` steps) it records Playground's own episode reward (the total minus the
stability term, so the two runs are scored alike), the stability term's episode sum, the mean
CoP margin per step, the episode length and the velocity tracking term, and writes
``<out>/curves.csv``, ``<out>/curves.png`` and ``<out>/summary.json``.

usage, Playground's settings on a GPU card (8192 robots; Playground trains 200 M steps):
  python examples/playground_cop.py --num-timesteps 100_000_000
usage, tiny on the CPU (32 robots, 82k steps per run, 200-step evaluation episodes):
  python examples/playground_cop.py --preset cpu
"""

from __future__ import annotations

import argparse
import csv
import json
import time
from pathlib import Path

from jaxloco.interop import playground as pg

# Playground's own settings, or a CPU size that shows the two curves in minutes.
PRESETS = {
    "playground": {},
    # 32 training steps of 32 robots x 20 steps x 4 minibatches, one reset per evaluation
    # window (Playground resets the robots 10 times per window, 10x the steps per window)
    "cpu": {
        "num_timesteps": 32 * 32 * 20 * 4,
        "num_envs": 32,
        "batch_size": 32,
        "num_minibatches": 4,
        "num_resets_per_eval": 1,
        "num_evals": 5,
        "num_eval_envs": 32,
        "episode_length": 200,
    },
}

FIELDS = ("arm", "step", "playground_reward", "stability_term", "margin_per_step",
          "episode_length", "tracking_lin_vel", "wall_s")


def _row(arm: str, step: int, m: dict, dt: float, wall: float) -> dict:
    """One evaluation's numbers (brax's ``eval/episode_*`` are sums over each episode, averaged
    over the evaluation's episodes)."""
    length = float(m["eval/avg_episode_length"])
    term = float(m.get("eval/episode_reward/stability", 0.0))
    return {
        "arm": arm,
        "step": int(step),
        "playground_reward": float(m["eval/episode_reward"]) - dt * term,
        "stability_term": term,
        "margin_per_step": float(m["eval/episode_stability/margin"]) / max(length, 1.0),
        "episode_length": length,
        "tracking_lin_vel": float(m["eval/episode_reward/tracking_lin_vel"]),
        "wall_s": wall,
    }


def run_arm(arm: str, args, ppo: dict) -> list[dict]:
    """Train one arm; its evaluation rows."""
    weight = args.weight if arm == "stability" else 0.0
    config = pg.StabilityConfig(weight=weight)
    dt = pg.load_go1(args.env, None).dt
    rows, start = [], time.time()

    def progress(step, metrics):
        row = _row(arm, step, metrics, dt, time.time() - start)
        rows.append(row)
        print(f"[{arm}] step {row['step']:>11,}  playground reward {row['playground_reward']:8.3f}"
              f"  stability term {row['stability_term']:8.3f}  margin/step "
              f"{row['margin_per_step']:.4f} m  length {row['episode_length']:6.1f}  "
              f"({row['wall_s']:.0f} s)", flush=True)

    pg.train_go1(args.env, config, randomize=not args.no_randomization, progress_fn=progress,
                 seed=args.seed, **ppo)
    return rows


def plot(rows: list[dict], path: Path, title: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 3, figsize=(13, 3.6))
    for key, ax, label in (("playground_reward", axes[0], "Playground episode reward"),
                           ("margin_per_step", axes[1], "CoP margin per step (m)"),
                           ("episode_length", axes[2], "episode length (steps)")):
        for arm in ("baseline", "stability"):
            pts = [(r["step"], r[key]) for r in rows if r["arm"] == arm]
            ax.plot(*zip(*pts, strict=True), marker="o", label=arm)
        ax.set_xlabel("environment steps")
        ax.set_title(label, fontsize=10)
    axes[0].legend()
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)


def main(argv: list[str] | None = None) -> dict:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--env", default="Go1JoystickFlatTerrain", choices=pg.GO1_ENVS)
    p.add_argument("--preset", default="playground", choices=sorted(PRESETS))
    p.add_argument("--num-timesteps", type=int, default=None, help="environment steps per arm")
    p.add_argument("--num-envs", type=int, default=None)
    p.add_argument("--num-evals", type=int, default=None)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--weight", type=float, default=1.0, help="stability reward weight (paper 1)")
    p.add_argument("--no-randomization", action="store_true",
                   help="without Playground's Go1 domain randomization")
    p.add_argument("--arms", nargs="+", default=["baseline", "stability"],
                   choices=["baseline", "stability"])
    p.add_argument("--out", type=Path, default=Path("runs/playground_cop"))
    args = p.parse_args(argv)

    ppo = dict(PRESETS[args.preset])
    for name in ("num_timesteps", "num_envs", "num_evals"):
        if getattr(args, name) is not None:
            ppo[name] = getattr(args, name)
    import jax

    d = jax.devices()[0]
    device = d.platform if d.device_kind == d.platform else f"{d.platform} {d.device_kind}"
    print(f"{args.env} on {device}; preset {args.preset}, "
          f"seed {args.seed}, overrides {ppo}", flush=True)
    rows = []
    for arm in args.arms:
        rows += run_arm(arm, args, ppo)

    args.out.mkdir(parents=True, exist_ok=True)
    with open(args.out / "curves.csv", "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=FIELDS)
        writer.writeheader()
        writer.writerows(rows)
    title = (f"{args.env}, brax PPO (Playground's settings, preset {args.preset}), seed "
             f"{args.seed}, {device}")
    if set(args.arms) == {"baseline", "stability"}:
        plot(rows, args.out / "curves.png", title)
    last = {arm: next(r for r in reversed(rows) if r["arm"] == arm) for arm in args.arms}
    summary = {"env": args.env, "device": device,
               "preset": args.preset, "ppo_overrides": ppo, "seed": args.seed,
               "weight": args.weight, "randomization": not args.no_randomization,
               "final": last}
    (args.out / "summary.json").write_text(json.dumps(summary, indent=1) + "\n")
    print("\n| arm | env steps | Playground episode reward | CoP margin per step (m) | "
          "episode length |\n|---|---|---|---|---|")
    for arm, r in last.items():
        print(f"| {arm} | {r['step']:,} | {r['playground_reward']:.3f} | "
              f"{r['margin_per_step']:.4f} | {r['episode_length']:.1f} |")
    print(f"\nwrote {args.out}/curves.csv, curves.png, summary.json")
    return summary


if __name__ == "__main__":
    main()
