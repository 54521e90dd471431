"""The paper's evaluation protocol: success, survival, tracking error and power per terrain and
level, and the stones velocity sweep; CSV, Markdown and plots.

Protocol (the paper's section "Evaluation Details"):

* ``"terrain"``: every terrain (the six training ones and the out-of-domain ones) at every
  difficulty level 0..9, each level on its own (the robot never walks onto another level); N
  robots (1000) per terrain and level spawn facing world +x and are commanded 1.0 m/s forward in
  the world frame for 20 s, without domain randomization or observation noise, with the
  deterministic policy (the Gaussian's mean). **success**: the base never touched the terrain
  (the episode never terminated) and the robot ended more than 4 m from its start;
  **survival**: the episode never terminated (base contact, or tilt beyond ``max_tilt``).
* ``"velocity"``: stones at each level, commands 0.1..1.0 m/s; success: no termination and a
  distance of more than half the commanded distance (``v * 20 s / 2``).
* **tracking error** (m/s): mean over robot steps of ``|B_v_cmd_xy - B_v_xy|``
  (``EnvMetrics.tracking_error``); **power** (W): mean of ``EnvMetrics.power``
  (``sum |tau * qdot|``). Only each robot's first episode counts: the environment resets a robot
  inside ``step`` when its episode ends, and everything after that is masked out.

The evaluation grid (``jaxloco.terrain.build_eval_grid``): one column per (terrain, level),
``rows`` copies of that tile along +x (the walking direction), so a robot walks 20 m over one
difficulty; the tiles are those of ``jaxloco.terrain.build_grid`` with the same key
(``terrain_seed``; training uses 0, evaluation 1 by default, i.e. unseen instances of the same
terrain families). All (terrain, level) pairs share one environment and one compiled rollout;
robots are simulated in chunks of ``batch_size``.

Commands: the environment samples ``(v, 0, 0)`` with ``v = EvalConfig.velocity`` (its command
ranges are set to that point); robots of the velocity sweep get their own ``v`` written into
``EnvState.W_command`` and into the command entries of the first observation
(:func:`set_commands`), since ``LocomotionEnv.reset_at`` takes no command.

Policies: every one a ``jaxloco.policy.Policy``; a run's comes from the one loader,
``jaxloco.policy.load_policy`` (``evaluate_policy(lambda obs: load_policy(run,
obs_example=obs), ...)`` loads it with an observation of the evaluation's environment).

The package's rooms, each one concept: ``_setup`` (:class:`EvalConfig`, the evaluation
environment, the robots and their commands), ``_policies`` (constant policies), ``_protocol``
(the masked rollout, :func:`run_robots`, :func:`summarize`, :func:`evaluate_policy`),
``_diagnostics`` (:func:`direction_sweep`, :func:`heading_response`, :func:`reward_breakdown`),
``_report`` (CSV, Markdown tables, the success figure), ``_render`` (:func:`render_gif`) and
``_sim2sim`` (:func:`compare_with_mjx`, :func:`compare_grid`: the same robots in MJX and in the
player's C MuJoCo). Every public name is imported from here.

Example::

    cfg = EvalConfig(terrains=("smooth", "stones"), levels=(0, 5), num_robots=100)
    rows = evaluate_policy(constant_policy("zero"), EnvConfig(), cfg)
    write_csv(rows, "results.csv"); print(markdown_tables(rows))
"""

from __future__ import annotations

from jaxloco._moved import moved
from jaxloco.evaluation._diagnostics import (
    HEADING_OFFSETS_DEG,
    SWEEP_DIRECTIONS_DEG,
    direction_sweep,
    heading_response,
    reward_breakdown,
)
from jaxloco.evaluation._policies import DUMMY_ACTIONS, constant_policy
from jaxloco.evaluation._policies import load_policy as load_policy  # deprecated: it warns
from jaxloco.evaluation._protocol import (
    RobotOutcome,
    evaluate_policy,
    make_rollout,
    run_robots,
    summarize,
)
from jaxloco.evaluation._render import render_gif
from jaxloco.evaluation._report import (
    CSV_COLUMNS,
    PAPER_OVERALL,
    markdown_tables,
    plot_results,
    read_csv,
    write_csv,
)
from jaxloco.evaluation._setup import (
    EvalConfig,
    Task,
    eval_env_config,
    make_eval_env,
    make_tasks,
    set_commands,
)
from jaxloco.evaluation._sim2sim import compare_grid, compare_with_mjx

__all__ = [
    "EvalConfig",
    "RobotOutcome",
    "Task",
    "CSV_COLUMNS",
    "DUMMY_ACTIONS",
    "constant_policy",
    "eval_env_config",
    "make_tasks",
    "make_eval_env",
    "set_commands",
    "make_rollout",
    "run_robots",
    "summarize",
    "evaluate_policy",
    "SWEEP_DIRECTIONS_DEG",
    "direction_sweep",
    "HEADING_OFFSETS_DEG",
    "heading_response",
    "reward_breakdown",
    "write_csv",
    "read_csv",
    "PAPER_OVERALL",
    "markdown_tables",
    "plot_results",
    "render_gif",
    "compare_with_mjx",
    "compare_grid",
]

# The evaluation grid is a terrain function (jaxloco.terrain), the policy type jaxloco.policy's;
# the old paths warn.
__getattr__ = moved(__name__, {"build_eval_grid": "jaxloco.terrain", "Policy": "jaxloco.policy"})
