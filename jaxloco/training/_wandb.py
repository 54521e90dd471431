"""Weights & Biases beside TensorBoard (``TrainConfig.loggers`` ``"wandb"``): the ``wandb``
extra's only module, imported by the training loop's logger only when a run asks for it."""

from __future__ import annotations

import secrets
from collections.abc import Callable
from pathlib import Path

from jaxloco._extras import required_by

__all__: list[str] = []


class WandBRun:
    """One Weights & Biases run per run directory: its id is kept in ``RUN/wandb_id``, so a
    resumed run logs into the same W&B run (``resume="allow"``); its files go under
    ``RUN/wandb/``. ``WANDB_MODE`` (``offline``, ``disabled``) and the other ``WANDB_*``
    variables apply as usual.

    Args:
      run_dir: the run directory.
      config: the run's ``TrainConfig`` (logged as the W&B run's config).
      plot: ``plot(metrics_path, png_path)``, the learning-curve figure logged at the end.
    """

    def __init__(self, run_dir: Path, config, plot: Callable[[Path, Path], None]):
        with required_by("jaxloco.training (loggers 'wandb')", "wandb"):
            import wandb
        from jaxloco.config import config_to_dict

        self.module, self.plot = wandb, plot
        id_path = run_dir / "wandb_id"
        run_id = id_path.read_text().strip() if id_path.exists() else secrets.token_hex(4)
        run_dir.mkdir(parents=True, exist_ok=True)
        id_path.write_text(run_id + "\n")
        self.run = wandb.init(project=config.wandb_project, name=run_dir.name, id=run_id,
                              resume="allow", dir=str(run_dir), config=config_to_dict(config))

    def log(self, iteration: int, env_steps: int, scalars: dict[str, float]) -> None:
        """One iteration's scalars at W&B step ``iteration`` (``env_steps`` logged beside)."""
        self.run.log({**scalars, "env_steps": env_steps}, step=iteration)

    def finish(self, metrics_path: Path, quiet: bool) -> None:
        """The learning-curve figure as ``learning_curve`` (an image, unless ``quiet``: the run
        is ending on an error), then close the run."""
        try:
            if quiet or not metrics_path.exists():
                return
            figure = metrics_path.with_name("learning_curve.png")
            self.plot(metrics_path, figure)
            if figure.exists():
                self.run.log({"learning_curve": self.module.Image(str(figure))})
        finally:
            self.run.finish()
