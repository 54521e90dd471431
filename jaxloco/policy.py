"""The one policy type and the one loader: a trained policy from a run directory, a policy
directory (a checkpoint) or an export (ONNX), for the evaluation (MJX) and the player (C MuJoCo).

A :class:`Policy` carries what each side needs: ``apply(params, obs)``, a pure JAX function of the
environment's :class:`~jaxloco.observation.Observation` that the evaluation's compiled rollouts
take (one function object per architecture, so policies of one architecture share a compiled
rollout), and ``act(proprio, scan_xyz, footmap)``, the policy on the three inputs a robot has,
which the player calls with numpy arrays. :func:`load_policy` reads either kind of directory:

* an export (``jaxloco.export``: ``policy.onnx`` and ``policy.json``, the format of
  ``jaxloco.deployment``): run by onnxruntime, ``backend == "onnx"``, no ``apply``;
* a checkpoint (``config.json`` and ``checkpoints/``: a training run or a policy directory of
  ``jaxloco.checkpoint.save_policy``): its train state restored (``params`` is the
  :class:`~jaxloco.ppo.TrainState`: parameters, observation normaliser, optimiser state),
  ``apply`` the deterministic policy (``ppo.mode``, the Gaussian's mean) of the run's network,
  ``backend == "jax"``.

This module imports the standard library and numpy alone: an export loads without JAX (a
robot-side player), and the training stack (JAX, flax, optax, orbax: the ``train`` extra) is
imported only to read a checkpoint, in :func:`load_policy` (``jaxloco._policy_restore``).

Example::

    policy = load_policy("policies/flat-mlp")                 # or an export, or a .onnx file
    action = policy.act(proprio, scan_xyz, footmap)          # (N, 12), numpy in
    rows = evaluation.evaluate_policy(policy, policy.config.env, evaluation.EvalConfig())
"""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal, NamedTuple

import numpy as np

from jaxloco import _extras, deployment

if TYPE_CHECKING:
    from jaxloco.config import TrainConfig

__all__ = ["Policy", "load_policy"]

Backend = Literal["jax", "onnx", "constant"]


class Policy(NamedTuple):
    """A deterministic policy: ``(N, 12)`` actions (joint targets ``q_default + action_scale *
    action``) from batched observations.

    Attributes:
      name: the method's name in tables, plots and messages.
      apply: ``apply(params, obs) -> (..., 12)`` for an :class:`~jaxloco.observation.Observation`
        with any leading batch axes: pure and jit-able (what the evaluation's rollouts take);
        ``None`` for an ONNX export (the evaluation runs a checkpoint).
      params: its parameters (a pytree; a :class:`~jaxloco.ppo.TrainState` for a checkpoint's).
      act: ``act(proprio (N, 48), scan_xyz (N, 17, 11, 3) m, footmap (N, 17, 11, 4)) -> (N,
        12)``, what the player calls with numpy arrays (the input layout is
        ``jaxloco.deployment``'s); a jitted JAX function for ``backend == "jax"`` (returns a
        ``jax.Array``: ``np.asarray`` it), numpy for ``"onnx"`` and ``"constant"``; ``None``
        where a policy was made with ``apply`` alone.
      backend: ``"jax"``, ``"onnx"`` or ``"constant"``.
      directory: where its files are (the run, policy or export directory), or ``None``.
      config: the run's :class:`~jaxloco.config.TrainConfig` (its ``config.json``), for a
        checkpoint's; else ``None``.
      step: the checkpoint step read (iterations done), for a checkpoint's; else ``None``.
      meta: the deployment metadata, ``policy.json``'s dict (``jaxloco.deployment``): an
        export's file, or for a checkpoint the one its export would carry
        (``jaxloco.export.policy_metadata`` of its config, the source the directory and the
        step); ``None`` where a policy was made by hand.
    """

    name: str
    apply: Callable[[Any, Any], Any] | None = None
    params: Any = None
    act: Callable[[Any, Any, Any], Any] | None = None
    backend: Backend = "jax"
    directory: Path | None = None
    config: TrainConfig | None = None
    step: int | None = None
    meta: dict | None = None


def _onnx_policy(onnx_path: Path, meta: dict) -> Policy:
    """The ONNX graph of an export run by onnxruntime on the CPU, one thread."""
    with _extras.required_by("jaxloco.policy (an ONNX export)", "deploy"):
        import onnxruntime as ort

    options = ort.SessionOptions()
    options.log_severity_level = 3  # the graph's unused constants are not worth a warning
    options.intra_op_num_threads = 1
    session = ort.InferenceSession(str(onnx_path), options, providers=["CPUExecutionProvider"])
    names = [i.name for i in session.get_inputs()]

    def act(proprio, scan_xyz, footmap):
        feed = dict(zip(names, (proprio, scan_xyz, footmap), strict=True))
        feed = {k: np.ascontiguousarray(v, np.float32) for k, v in feed.items()}
        return session.run(None, feed)[0]

    return Policy(onnx_path.stem, act=act, backend="onnx", directory=onnx_path.parent, meta=meta)


def _is_checkpoint(path: Path) -> bool:
    return path.is_dir() and (path / "config.json").exists() and (path / "checkpoints").is_dir()


def load_policy(
    path: str | Path,
    step: int | None = None,
    *,
    obs_example: Any = None,
    name: str | None = None,
    on_skip: Callable[[Path, int, str], None] | None = None,
    prefer: Literal["jax", "onnx"] = "jax",
    compute_dtype: str | None = None,
) -> Policy:
    """The deterministic policy of an export, a run directory or a policy directory.

    An export (a directory with ``policy.onnx``, or a ``.onnx`` file with its JSON beside it) is
    run by onnxruntime; a checkpoint through JAX (``jaxloco-export --onnx`` writes both into one
    directory: ``prefer`` picks one). For a checkpoint the PPO comes from the run's
    ``config.json`` (``jaxloco.learner.make_stage_ppo``), the parameter shapes from
    ``obs_example``, else from the observation spec the checkpoint records, else the
    environment's default shapes; the train state is restored by
    ``jaxloco.checkpoint.restore_train_state`` (a damaged newest checkpoint is skipped, one
    ``on_skip`` report, for the newest intact one, unless ``step`` is given). A run that another
    process is training at that moment (``jaxloco.rundir.holder``) is read all the same, from
    its newest complete checkpoint, and one line on stderr says which.

    Args:
      path: an export directory or ``.onnx`` file, or a directory with ``config.json`` and
        ``checkpoints/`` (a ``jaxloco.training.train`` run or a ``save_policy`` one).
      step: checkpoint step (iterations done); default the newest intact one. Not for an export.
      obs_example: one robot's observation, which fixes the parameter shapes (checkpoints).
      name: the policy's name (default: the directory's name, ``<name>@<step>`` when ``step`` is
        given; an ONNX file's stem).
      on_skip: ``f(run_dir, step, why)`` for each skipped checkpoint (default: one line on
        stderr).
      prefer: where ``path`` holds both a checkpoint and an export, read the checkpoint
        (``"jax"``, what the evaluation runs) or the export (``"onnx"``, the player's choice;
        the checkpoint all the same where ``step`` is given).
      compute_dtype: a checkpoint's network arithmetic (``"float32"`` or ``"bfloat16"``) in
        place of the run's ``network.compute_dtype`` (the parameters are float32 either way);
        default: the run's own, as it trained. The export converts the float32 forward.

    Returns:
      The :class:`Policy` (a checkpoint's on the default device).

    Raises:
      FileNotFoundError: ``path`` is none of these (names argument ``'path'`` and what was
        looked for), or a ``.onnx`` file has no JSON beside it.
      ValueError: an export's ``policy.json`` of another format, or ``step`` given for an
        export.
      jaxloco.config.ConfigError: a checkpoint's ``config.json`` is invalid.
      jaxloco.checkpoint.CheckpointError: no checkpoint, none intact, ``step`` absent or
        unreadable, or one of another network.
    """
    path = Path(path)
    if prefer not in ("jax", "onnx"):
        raise ValueError(f"load_policy: argument 'prefer' is {prefer!r}; expected 'jax' or 'onnx'")
    found = deployment.find_export(path)
    both = found is not None and _is_checkpoint(path)  # jaxloco-export --onnx writes both
    if found is not None and not (both and (prefer == "jax" or step is not None)):
        if step is not None:
            raise ValueError(f"load_policy: argument 'step' is {step}, but {str(path)!r} is an "
                             "export (one policy, no checkpoints); expected None")
        onnx_path, meta_path = found
        meta = deployment.check_metadata(json.loads(meta_path.read_text()),
                                         f"load_policy({str(path)!r})")
        policy = _onnx_policy(onnx_path, meta)
        return policy if name is None else policy._replace(name=name)
    if _is_checkpoint(path):
        # the training stack, the train extra, only for a checkpoint: an export needs none of it
        with _extras.required_by("jaxloco.policy (a checkpoint)", "train"):
            from jaxloco import _policy_restore

        got = _policy_restore.restore(path, step, obs_example, on_skip, compute_dtype)
        name = name or (path.name + (f"@{got.step}" if step is not None else ""))
        return Policy(name, got.apply, got.params, got.act, "jax", path, got.config, got.step,
                      got.meta)
    raise FileNotFoundError(
        f"load_policy: argument 'path' is {str(path)!r}; expected a .onnx file, a directory with "
        f"{deployment.ONNX_FILE}, or a run directory with config.json and checkpoints/")
