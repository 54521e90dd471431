"""Train a locomotion policy: the ``jaxloco-train`` console script, from a checkout.

    python examples/train.py                                  # the "cpu" preset, a few minutes
    python examples/train.py --preset flat --run-dir runs/flat
    python examples/train.py --preset paper --encoder attention --stability com --seed 1
    python examples/train.py --preset paper --set ppo.learning_rate=3e-4 --set env.terrain=TEST
    python examples/train.py --preset paper --ppo.learning-rate 3e-4 --network.policy-hidden 256 128
    python examples/train.py --run-dir runs/flat --resume --iterations 2000   # continue a run
    python examples/train.py --run-dir runs/flat --resume 1500   # continue from checkpoint 1500

The command line is ``jaxloco/scripts/train.py`` (``--help``: its flags and the config's
sections; ``--help-section ppo``: one section's fields; ``--help-all``: every field): a preset
(``jaxloco.config.PRESETS``) or the resumed run's ``config.json``, its fields set by flags
(``jaxloco.cli``), then ``jaxloco.training.train``. In code::

    from jaxloco import cli, config, training

    cfg = cli.apply_overrides(config.PRESETS["cpu"], ["iterations=50"])
    result = training.train(cfg, "runs/cpu")
"""

import sys

from jaxloco.scripts import train_main as main

if __name__ == "__main__":
    sys.exit(main())
