"""The peer's training throughput: MuJoCo Playground's brax PPO on a Go1 joystick env.

    python bench/peer_ppo.py Go1JoystickRoughTerrain 8192 655360

The peer is MuJoCo Playground (Zakka et al., "MuJoCo Playground", arXiv 2502.08844;
https://github.com/google-deepmind/mujoco_playground, ``playground==0.2.0``): its Go1 joystick
environment as ``registry.load`` builds it (MJX impl "jax", placeholder meshes for the Go1's visual
assets, which never collide, so physics cost is unchanged) trained with brax's PPO and
Playground's own tuned settings (``mujoco_playground.config.locomotion_params.brax_ppo_config``).
Brax times each training epoch (rollout + SGD, no evaluation) in ``training/walltime``; the figure
to use is the env steps between the last two evaluations over the walltime between them
(``PEER_TRAIN_SPS``), which leaves out the compiling first epoch.
Brax's own ``training/sps`` multiplies one epoch's steps by ``num_resets_per_eval`` (10 in
Playground's Go1 settings) but divides by one epoch's time, so it reads 10x too high.

Runs only where ``playground`` and ``brax`` are installed (``pip install -e ".[interop]"``, or
the wheels ``bench/make_wheels.sh`` downloads for a machine without a package index).
"""

from __future__ import annotations

import functools
import os
import struct
import sys
import time


def _placeholder_meshes() -> None:
    """Tiny tetrahedra for the Go1's visual meshes (menagerie assets are not in the wheel)."""
    from mujoco_playground._src import mjx_env

    folder = mjx_env.MENAGERIE_PATH / "unitree_go1" / "assets"
    os.makedirs(folder, exist_ok=True)
    tris = [((0, 0, 0), (0.01, 0, 0), (0, 0.01, 0)), ((0, 0, 0), (0, 0.01, 0), (0, 0, 0.01)),
            ((0, 0, 0), (0, 0, 0.01), (0.01, 0, 0)), ((0.01, 0, 0), (0, 0.01, 0), (0, 0, 0.01))]
    for name in ("trunk", "hip", "thigh_mirror", "calf", "thigh"):
        with open(folder / f"{name}.stl", "wb") as f:
            f.write(b"\0" * 80 + struct.pack("<I", len(tris)))
            for tri in tris:
                f.write(struct.pack("<3f", 0, 0, 0))
                for vertex in tri:
                    f.write(struct.pack("<3f", *vertex))
                f.write(b"\0\0")


def main() -> None:
    env_name, num_envs, num_steps = sys.argv[1], int(sys.argv[2]), int(sys.argv[3])
    _placeholder_meshes()
    import jax
    import jax.numpy as jnp
    from brax.training.agents.ppo import networks as ppo_networks
    from brax.training.agents.ppo import train as ppo
    from mujoco_playground import registry, wrapper
    from mujoco_playground.config import locomotion_params

    cfg = registry.get_default_config(env_name)
    cfg.impl = "jax"
    env = registry.load(env_name, config=cfg)
    print("device", jax.devices()[0], "env", env_name, "impl", cfg.impl, flush=True)
    if not hasattr(jax, "device_put_replicated"):  # brax 0.14.2 calls an API newer jax removed
        jax.device_put_replicated = lambda x, devices: jax.tree.map(
            lambda a: jax.device_put(jnp.stack([jnp.asarray(a)] * len(devices))), x)

    params = locomotion_params.brax_ppo_config(env_name)
    params.num_timesteps, params.num_evals = num_steps, 3
    params.num_envs, params.num_eval_envs = num_envs, 128
    kwargs = dict(params)
    net = kwargs.pop("network_factory", None)
    factory = (functools.partial(ppo_networks.make_ppo_networks, **net) if net
               else ppo_networks.make_ppo_networks)
    t0 = time.time()
    marks: list[tuple[int, float]] = []

    def progress(step, metrics):
        walltime = float(metrics.get("training/walltime", float("nan")))
        marks.append((int(step), walltime))
        reward = metrics.get("eval/episode_reward", float("nan"))
        sps = metrics.get("training/sps", float("nan"))
        print(f"step {step} reward {reward:.2f} t={time.time() - t0:.1f} training/sps {sps:.0f} "
              f"training/walltime {walltime:.1f}", flush=True)

    ppo.train(environment=env, progress_fn=progress, network_factory=factory,
              wrap_env_fn=wrapper.wrap_for_brax_training,
              eval_env=registry.load(env_name, config=cfg), **kwargs)
    (s0, w0), (s1, w1) = marks[-2], marks[-1]
    print(f"PEER_TRAIN_SPS {env_name} n={num_envs} {(s1 - s0) / (w1 - w0):.0f} "
          f"({s1 - s0} env steps in {w1 - w0:.2f} s of brax training/walltime; "
          f"wall {time.time() - t0:.0f} s incl. compile and evaluations)", flush=True)


if __name__ == "__main__":
    main()
