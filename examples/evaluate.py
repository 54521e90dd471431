"""Evaluate policies with the paper's protocol: the ``jaxloco-evaluate`` console script, from a
checkout.

    python examples/evaluate.py --run runs/paper                       # the full protocol
    python examples/evaluate.py --run runs/ours --run runs/mlp --out results/compare
    python examples/evaluate.py --run runs/ours@5000 --run runs/ours@10000   # two checkpoints
    python examples/evaluate.py --policy zero --num-robots 8 --terrains smooth stones \
        --levels 0 9 --duration 4 --velocities 0.5 1.0                 # a tiny CPU run
    python examples/evaluate.py --combine results/a/results.csv results/b/results.csv

The command line is ``jaxloco/scripts/evaluate.py`` (``--help`` lists every flag). In code::

    from jaxloco import config, evaluation
    from jaxloco.policy import load_policy

    base = config.load_config("policies/flat-mlp").env
    cfg = evaluation.EvalConfig(terrains=("smooth",), levels=(0, 5), num_robots=100)
    rows = evaluation.evaluate_policy(
        lambda obs: load_policy("policies/flat-mlp", obs_example=obs), base, cfg)
    print(evaluation.markdown_tables(rows))
"""

import sys

from jaxloco.scripts import evaluate_main as main

if __name__ == "__main__":
    sys.exit(main())
