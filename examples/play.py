"""Play a policy in plain MuJoCo (the C engine): the ``jaxloco-play`` console script, from a
checkout.

    python examples/play.py policies/flat-mlp                        # viewer (needs a display)
    python examples/play.py exported/flat-mlp --terrain stones --level 5
    python examples/play.py exported/flat-mlp/policy.onnx --headless --duration 10 \
        --command 1 0 0 --json out.json --video out.gif               # no JAX on flat ground

The command line is ``jaxloco/scripts/play.py`` (``--help`` lists every flag). In code::

    from jaxloco import play

    policy, meta = play.load_policy("exported/flat-mlp")     # or a run dir, or a .onnx file
    model, spawn = play.load_world(meta, "flat", 0, policy.directory)
    result = play.run_headless(policy, meta, model, spawn, command=(1.0, 0.0, 0.0))
"""

import sys

from jaxloco.scripts import play_main as main

if __name__ == "__main__":
    sys.exit(main())
