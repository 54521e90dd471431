"""A training run's configuration as data: :class:`TrainConfig` and the named presets.

:class:`TrainConfig` and :data:`PRESETS` (``"cpu"``, ``"flat"``, ``"paper"``) are the one source of
truth for an experiment: ``jaxloco.training`` runs one, ``jaxloco.cli`` sets its
fields from a command line, :func:`~jaxloco.config.save_config` writes it next to the checkpoints.
"""

from __future__ import annotations

import dataclasses

from jaxloco import randomization as randomization_lib
from jaxloco import terrain as terrain_lib
from jaxloco.config._env import EnvConfig
from jaxloco.config._learning import NetworkConfig, PPOConfig

__all__ = ["TrainConfig", "PRESETS", "LOGGERS"]

LOGGERS: tuple[str, ...] = ("tensorboard", "wandb")
"""The logger names ``TrainConfig.loggers`` accepts."""


@dataclasses.dataclass(frozen=True)
class TrainConfig:
    """One training run; defaults are the paper's (4096 robots, 24 steps, its PPO table).

    Attributes:
      num_envs: robots simulated in parallel (B); divisible by the device count.
      rollout_steps: control steps per robot per iteration (T, 24).
      iterations: PPO iterations (rollout + update) in the run.
      seed: seed of the network initialisation, the robots and the iteration keys.
      terrain_seed: seed of the terrain grid (evaluation uses another one by default).
      env: the environment.
      network: the actor-critic.
      ppo: PPO hyper-parameters of stage 1.
      stage2_iteration: iteration at which the paper's stage 2 starts (entropy coefficient
        ``stage2_entropy_coef``, everything else unchanged); ``None``: no stage 2.
      stage2_entropy_coef: the stage-2 entropy coefficient (0.002, the paper).
      checkpoint_every: iterations between checkpoints (and one at the end).
      keep_checkpoints: checkpoints kept on disk (the newest).
      log_every: iterations between console summaries and progress-bar updates (metrics are
        written to ``metrics.jsonl`` and TensorBoard every iteration).
      randomize_from_stage: domain randomization (``env.randomization``) and observation noise
        (``env.noise``) are on from this stage; before it the robot is nominal and its
        observations exact. 2 (default): the paper adds noise and randomization "during the
        fine-tuning stage"; 1: from the first iteration.
      random_episode_start: start each robot's first episode at a random step count in
        ``[0, episode length)`` (legged_gym's ``init_at_random_ep_len``), so that time-outs,
        command resampling and curriculum moves do not happen to every robot at once. Robots
        that fall within a few steps of each other (all of them, early in training) start their
        next episodes together again; their commands still resample apart, each on a clock with
        a random phase (``EnvState.resample_phase``).
      loggers: where the metrics go besides ``metrics.jsonl``: ``"tensorboard"`` (``tb/``) and
        ``"wandb"`` (Weights & Biases: the same scalars every iteration, the learning-curve
        figure at the end; project ``wandb_project``, the run's id kept in ``RUN/wandb_id`` so a
        resume continues the same W&B run; ``WANDB_MODE=offline`` works without an account).
      wandb_project: the W&B project of ``"wandb"``.
    """

    num_envs: int = 4096
    rollout_steps: int = 24
    iterations: int = 15000
    seed: int = 0
    terrain_seed: int = 0
    env: EnvConfig = EnvConfig()
    network: NetworkConfig = NetworkConfig()
    ppo: PPOConfig = PPOConfig()
    stage2_iteration: int | None = None
    stage2_entropy_coef: float = 0.002
    checkpoint_every: int = 500
    keep_checkpoints: int = 3
    log_every: int = 1
    randomize_from_stage: int = 2
    random_episode_start: bool = True
    loggers: tuple[str, ...] = ("tensorboard",)
    wandb_project: str = "jaxloco"

    def __post_init__(self) -> None:
        for name in ("num_envs", "rollout_steps", "iterations", "checkpoint_every",
                     "keep_checkpoints", "log_every"):
            value = getattr(self, name)
            if not (isinstance(value, int) and value > 0):
                raise ValueError(
                    f"TrainConfig: argument '{name}' must be an int > 0; got {value!r}"
                )
        unknown = [name for name in self.loggers if name not in LOGGERS]
        if unknown or not isinstance(self.loggers, tuple):
            raise ValueError(
                f"TrainConfig: argument 'loggers' must be a tuple of names from {LOGGERS}; "
                f"got {self.loggers!r}"
            )
        if self.randomize_from_stage not in (1, 2):
            raise ValueError(
                f"TrainConfig: argument 'randomize_from_stage' must be 1 or 2; "
                f"got {self.randomize_from_stage!r}"
            )
        if self.stage2_iteration is not None and self.stage2_iteration < 0:
            raise ValueError(
                f"TrainConfig: argument 'stage2_iteration' must be >= 0 or None; "
                f"got {self.stage2_iteration!r}"
            )
        mb = self.ppo.num_minibatches
        if not (isinstance(mb, int) and mb > 0):
            raise ValueError(
                f"TrainConfig: argument 'ppo.num_minibatches' must be an int > 0; got {mb!r}"
            )
        if (self.num_envs * self.rollout_steps) % mb:
            raise ValueError(
                f"TrainConfig: num_envs x rollout_steps = {self.num_envs} x {self.rollout_steps} "
                f"is not divisible by ppo.num_minibatches = {self.ppo.num_minibatches}"
            )

    @property
    def steps_per_iteration(self) -> int:
        """Environment steps (robot control steps) per iteration, ``T * B``."""
        return self.num_envs * self.rollout_steps


_CPU_TERRAIN = terrain_lib.FLAT

PRESETS: dict[str, TrainConfig] = {
    # The README's main command: a few minutes on 2 CPU cores. 64 robots on one flat tile, only
    # the feet collide with the ground (10x faster MJX contacts on a CPU than feet+legs), no
    # domain randomization and no observation noise, the paper's MLP baseline encoder (flattened
    # heightmap; the footmap_attention encoder even at d = 16 makes an iteration 3.5x slower
    # here) with [128, 64] MLPs, learning rate 1e-3 (rsl_rl's default; the paper's 1e-4 moves
    # too little in a few hundred iterations). Shows the reward rising, not a finished gait.
    "cpu": TrainConfig(
        num_envs=64,
        iterations=300,
        env=EnvConfig(
            terrain=_CPU_TERRAIN,
            terrain_collision="feet",
            randomization=randomization_lib.NO_RANDOMIZATION,
            noise=None,
        ),
        network=NetworkConfig(encoder="mlp", policy_hidden=(128, 64), critic_hidden=(128, 64)),
        ppo=PPOConfig(learning_rate=1e-3),
        checkpoint_every=50,
        log_every=10,
    ),
    # Walking on flat ground (a GPU, 4096 robots): legged_gym learns this in minutes.
    "flat": TrainConfig(
        num_envs=4096,
        iterations=300,
        env=EnvConfig(terrain=terrain_lib.FLAT),
        checkpoint_every=50,
        randomize_from_stage=1,
    ),
    # The paper: 4096 robots, the six-terrain curriculum, its PPO table, two entropy stages.
    # The paper gives no iteration counts (25 h on an RTX 4090); 15000 + the switch at 10000 are
    # ours. The heightmap encoders compute in bfloat16 (float32 accumulation; the MLPs, the
    # action distribution and the losses in float32): 1.38x the env steps/s of float32 on one
    # H200 with the same learning curve over 200 iterations from one seed (BENCHMARKS.md).
    "paper": TrainConfig(
        num_envs=4096,
        iterations=15000,
        env=EnvConfig(terrain=terrain_lib.TRAINING),
        network=NetworkConfig(compute_dtype="bfloat16"),
        stage2_iteration=10000,
        checkpoint_every=500,
    ),
}
"""Named experiments; start from one and override fields (``jaxloco.cli.apply_overrides``)."""
