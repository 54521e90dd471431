"""Training: the jitted PPO iteration and the host loop around it.

A run is configured by a :class:`~jaxloco.config.TrainConfig` (``jaxloco.config``: presets, JSON;
``jaxloco.cli``: the command line), learns with the PPO of :func:`jaxloco.learner.make_stage_ppo`
and saves its carry with ``jaxloco.checkpoint``.

* :func:`make_train_iteration` builds ONE jitted function ``(carry, key) -> (carry, metrics)``:
  a ``lax.scan`` of ``rollout_steps`` vmapped environment steps for every robot, the
  :class:`~jaxloco.ppo.Rollout`, then ``ppo.update``. It is generic over the environment: anything
  with ``reset(key) -> state`` and ``step(state, action) -> state`` for ONE robot, whose state has
  ``obs``, ``reward``, ``termination``, ``truncation`` (``()`` per robot, the step just taken,
  auto-reset inside ``step``) and ``metrics`` (a NamedTuple of ``()`` values, possibly with a
  nested ``reward_terms`` NamedTuple), such as :class:`jaxloco.env.LocomotionEnv`. An
  environment with a terrain grid (``grid.type_names``, a ``terrain_type`` in its state, a
  ``terrain_level`` and ``episode_done`` / ``promoted`` / ``demoted`` in its metrics) also gets
  the curriculum per terrain type (``env/terrain_level/<type>``, ``env/promoted/<type>``,
  ``env/demoted/<type>``).
* :func:`train` is the host loop, a short loop over named steps (``_loop``): prepare (every
  check first), resume or start fresh, compile per stage, iterate (time limit, NaN guard,
  ``metrics.jsonl``, TensorBoard, progress, orbax checkpoints), finish (learning curve, summary).

The package's rooms: ``_iteration`` (the carry, its sharding, :func:`init_carry`,
:func:`make_train_iteration`), ``_loop`` (:func:`train`), ``_records`` (what the loop writes and
prints) and ``_memory`` (:func:`check_memory`). Every public name is imported from here.

Data parallelism. Robots are split across all devices of a :func:`make_mesh` mesh (one axis,
``"data"``): every leaf of the environment state has the robot axis first and is placed with
``NamedSharding(mesh, PartitionSpec("data"))``; the :class:`~jaxloco.ppo.TrainState` is
replicated (``PartitionSpec()``). The iteration is one ``jax.jit`` program with these in/out
shardings, so XLA's SPMD partitioner splits the environment steps across devices and inserts the
collectives the update needs. Why the update equals the single-device update: ``jit`` keeps the
semantics of the unsharded program whatever the shardings are. The loss of each minibatch is a
mean over its samples drawn from the whole ``T x B`` batch, so its gradient is the global mean
(an all-reduce over devices), not a per-device mean; the minibatch permutation comes from the
same replicated key on every device (``jax.random.permutation`` of ``T * B``), and the sampled
actions come from one key over the whole batch with JAX's partitionable threefry
(``jax_threefry_partitionable``, on by default), so they do not depend on the device count either.
Only the summation order of reductions differs, i.e. results agree to float rounding
(``tests/test_training.py::test_two_devices_give_the_single_device_update``).

Multi-host. ``train(..., distributed=True)`` (``examples/train.py --distributed``) calls
``jax.distributed.initialize()`` first (coordinator, process count and id from its arguments or
the cluster's environment, e.g. SLURM); the mesh then spans every process's devices, every process
runs the same program with the same seed (the initial carry is created inside ``jit`` with its
output sharding, so no host data has to be scattered), orbax writes the checkpoint cooperatively,
and only process 0 writes logs. Not testable on one machine.

Checkpoints (:mod:`jaxloco.checkpoint`: orbax under ``run_dir/checkpoints``, each step written
to a temporary directory and renamed, so a checkpoint is either complete or absent; the last
``keep_checkpoints`` are kept). A checkpoint holds the whole :class:`TrainCarry` (train state,
every robot's environment state and running episode statistics) and the number of iterations
done; the key of iteration ``i`` is ``fold_in(PRNGKey(seed), i)``, so ``resume=True`` continues
exactly as an uninterrupted run would (``test_resume_gives_the_same_next_iteration``). A damaged
newest checkpoint is skipped for the newest intact one (one line says which and why).
"""

from __future__ import annotations

from jaxloco._moved import moved
from jaxloco._static import as_argument as _as_argument  # noqa: F401 - bench/compile_split.py
from jaxloco._static import unwrap as _unwrap  # noqa: F401 - times the iteration's parts with
from jaxloco.training._iteration import (  # these three, as training builds them
    DATA_AXIS,
    TrainCarry,
    _iteration_fn,  # noqa: F401
    carry_sharding,
    curriculum_of,
    flatten_metrics,
    init_carry,
    make_env,
    make_mesh,
    make_train_iteration,
    stage_env,
)
from jaxloco.training._loop import TrainResult, train
from jaxloco.training._memory import check_memory, device_memory_bytes

__all__ = [
    "DATA_AXIS",
    "TrainCarry",
    "TrainResult",
    "make_mesh",
    "carry_sharding",
    "make_env",
    "stage_env",
    "init_carry",
    "curriculum_of",
    "make_train_iteration",
    "flatten_metrics",
    "train",
    "device_memory_bytes",
    "check_memory",
]

# Names this module used to re-export; each has one home now, and the old path warns.
__getattr__ = moved(__name__, {
    **dict.fromkeys(("TrainConfig", "PRESETS", "ConfigError", "ConfigFileError", "config_to_dict",
                     "config_from_dict", "config_changes", "save_config", "load_config"),
                    "jaxloco.config"),
    **dict.fromkeys(("parse_cli", "apply_overrides"), "jaxloco.cli"),
    **dict.fromkeys(("CheckpointError", "checkpoint_manager", "checkpoint_steps",
                     "observation_spec", "save_carry", "restore_carry", "save_policy",
                     "restore_train_state", "_to_savable"), "jaxloco.checkpoint"),
    "make_stage_ppo": "jaxloco.learner",
})
