"""Export a training run's policy: the ``jaxloco-export`` console script, from a checkout.

    python examples/export_policy.py runs/flat policies/flat
    python examples/export_policy.py policies/flat-mlp exported/flat-mlp --onnx --no-checkpoint

The command line is ``jaxloco/scripts/export.py`` (``--help`` lists every flag): a small run
directory that ``evaluate.py --run`` can read (``config.json``, ``metrics.jsonl``,
``learning_curve.png`` and a checkpoint with the ``TrainState`` alone), and with ``--onnx`` the
deployable policy (``jaxloco.export``). In code::

    from jaxloco import export
    from jaxloco.scripts.export import export as export_run

    step = export_run("runs/flat", "policies/flat")
    export.export_onnx("policies/flat", "exported/flat")
"""

import sys

from jaxloco.scripts import export_main as main
from jaxloco.scripts.export import export  # noqa: F401  (kept: the function this file had)

if __name__ == "__main__":
    sys.exit(main())
