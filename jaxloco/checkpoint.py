"""Checkpoints: the public save and load of a training run and of a policy (orbax, no pickle).

A run directory's ``checkpoints/<step>/`` (``step`` = iterations done) holds up to three items:

* ``train_state``: the :class:`~jaxloco.ppo.TrainState` (parameters, optimiser state, observation
  normaliser, learning rate, update count);
* ``robots``: the rest of the training carry (every robot's environment state and running episode
  statistics), only in a run's own checkpoints (:func:`save_carry`); a policy-only checkpoint
  (:func:`save_policy`, what ``examples/export_policy.py`` writes and ``policies/`` holds) has none;
* ``meta``: JSON: ``kind`` (``"carry"`` or ``"policy"``), the iteration, the number of arrays and a
  digest of their shapes (so a checkpoint of another network or robot count is named as such,
  not misread), ``parameters``, the names and shapes of the network's arrays
  (:func:`parameter_names`: a network whose layers were renamed is named as such too, even where
  the shapes agree), and ``observation``, the shapes and dtypes of one robot's observation
  (:func:`observation_spec`), so that :func:`restore_train_state` needs no environment.

Arrays are stored by their flat index in the tree (``leaf_00000``...): orbax refuses zero-size
arrays (``mjx.Data`` has several) and typed PRNG keys, so those are skipped or stored as raw key
data, and the tree structure comes from the abstract tree at restore time.

orbax writes each step to a temporary directory and renames it, so a checkpoint is complete or
absent; a file truncated or deleted afterwards (a full disk, a hand-made copy) is found at restore
time: the restore functions then fall back to the newest intact checkpoint, reporting the skipped
one on one line (``on_skip``), unless a step was asked for.
"""

from __future__ import annotations

import contextlib
import hashlib
import importlib
import io
import math
import shutil
import sys
import time
import warnings
from collections.abc import Callable
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp

from jaxloco import _logs
from jaxloco.config import load_config
from jaxloco.learner import make_stage_ppo
from jaxloco.observation import Observation

__all__ = [
    "CheckpointError",
    "checkpoint_manager",
    "checkpoint_steps",
    "observation_spec",
    "parameter_names",
    "observation_example",
    "save_carry",
    "restore_carry",
    "save_policy",
    "restore_train_state",
    "read_meta",
]


class CheckpointError(ValueError):
    """No usable checkpoint: none on disk, none intact, or one of another configuration; the
    message is one line naming the run directory and the step."""


def _is_key(x) -> bool:
    return jnp.issubdtype(x.dtype, jax.dtypes.prng_key)


def _leaf_name(i: int) -> str:
    return f"leaf_{i:05d}"


def _to_savable(tree) -> dict[str, jax.Array]:
    """The non-empty leaves of ``tree`` by flat index (typed PRNG keys as their raw data)."""
    leaves = jax.tree.leaves(tree)
    return {_leaf_name(i): (jax.random.key_data(x) if _is_key(x) else x)
            for i, x in enumerate(leaves) if math.prod(x.shape) > 0}


def _savable_target(abstract, shardings) -> dict[str, jax.ShapeDtypeStruct]:
    leaves, sh = jax.tree.leaves(abstract), jax.tree.leaves(shardings)
    out = {}
    for i, (x, s) in enumerate(zip(leaves, sh, strict=True)):
        if math.prod(x.shape) > 0:
            raw = jax.eval_shape(jax.random.key_data, x) if _is_key(x) else x
            out[_leaf_name(i)] = jax.ShapeDtypeStruct(raw.shape, raw.dtype, sharding=s)
    return out


def _from_savable(saved: dict, abstract, shardings):
    leaves, treedef = jax.tree.flatten(abstract)
    sh = jax.tree.leaves(shardings)
    out = []
    for i, (x, s) in enumerate(zip(leaves, sh, strict=True)):
        if math.prod(x.shape) == 0:
            out.append(jax.device_put(jnp.zeros(x.shape, x.dtype), s))
        elif _is_key(x):
            out.append(jax.random.wrap_key_data(saved[_leaf_name(i)],
                                                impl=jax.random.key_impl(x)))
        else:
            out.append(saved[_leaf_name(i)])
    return jax.tree.unflatten(treedef, out)


def _layout(tree) -> str:
    """A digest of the shapes and dtypes of ``tree``'s leaves, in order."""
    text = ";".join(f"{tuple(x.shape)}{x.dtype}" for x in jax.tree.leaves(tree))
    return hashlib.sha1(text.encode()).hexdigest()[:16]


def _key_name(k) -> str:
    for attr in ("key", "name", "idx"):  # DictKey, GetAttrKey, SequenceKey / FlattenedIndexKey
        if hasattr(k, attr):
            return str(getattr(k, attr))
    return str(k)


def parameter_names(train_state) -> list[str]:
    """The network parameters of a train state as ``"path/to/leaf (shape) dtype"`` lines, in the
    order they are stored.

    Checkpoints store arrays by position; these names, recorded in the meta item, let a restore
    tell a network whose layers were renamed or reordered from the one that was saved, which
    positions alone cannot when the shapes agree.

    Args:
      train_state: a :class:`~jaxloco.ppo.TrainState` (or its abstract shapes).

    Returns:
      One line per parameter array.
    """
    flat = jax.tree_util.tree_flatten_with_path(train_state.params)[0]
    return [f"{'/'.join(_key_name(k) for k in path)} {tuple(x.shape)} {x.dtype}"
            for path, x in flat]


def _check_parameter_names(meta: dict, abstract_state, where: str) -> None:
    saved = meta.get("parameters")
    if saved is None:  # written before checkpoints recorded them
        return
    mine = parameter_names(abstract_state)
    if saved != mine:
        i = next((i for i, (a, b) in enumerate(zip(saved, mine, strict=False)) if a != b),
                 min(len(saved), len(mine)))  # or where the shorter list ends
        have, want = (names[i] if i < len(names) else "nothing" for names in (saved, mine))
        raise CheckpointError(
            f"{where} holds {len(saved)} parameter arrays and this network has {len(mine)}; the "
            f"first difference: the checkpoint has {have}, the network {want} (a network of "
            "another configuration or version?)")


def checkpoint_manager(run_dir: str | Path, keep: int = 3, read_only: bool = False):
    """The orbax ``CheckpointManager`` of ``run_dir/checkpoints`` (steps = iterations done).

    Args:
      run_dir: the run directory.
      keep: the most checkpoints kept (older ones are deleted).
      read_only: open for restoring only (no directory is created, nothing deleted).

    Returns:
      An ``orbax.checkpoint.CheckpointManager`` (synchronous saves).
    """
    import orbax.checkpoint as ocp

    options = ocp.CheckpointManagerOptions(
        max_to_keep=None if read_only else keep, create=not read_only, read_only=read_only,
        enable_async_checkpointing=False, save_interval_steps=0 if read_only else 1,
    )
    with _without_read_only_notice():
        return ocp.CheckpointManager(Path(run_dir).absolute() / "checkpoints", options=options)


def _without_read_only_notice():
    """orbax warns "Given directory is read only" for every manager opened read-only, which
    this module does on purpose for each restore: drop that one record."""
    return _logs.dropping(lambda r: str(r.msg).startswith("Given directory is read only"))


def checkpoint_steps(run_dir: str | Path) -> list[int]:
    """The steps of the complete checkpoints in ``run_dir`` (intact or not), ascending.

    Reads the directory only: creates nothing, also when ``run_dir`` does not exist.

    Args:
      run_dir: the run directory.

    Returns:
      The steps (``[]`` when there is none).
    """
    if not (Path(run_dir) / "checkpoints").is_dir():
        return []
    return sorted(int(s) for s in checkpoint_manager(run_dir, read_only=True).all_steps())


def observation_spec(obs, batch_dims: int = 0) -> dict | None:
    """The shapes and dtypes of an observation, as JSON-ready data.

    Args:
      obs: an observation NamedTuple (e.g. :class:`~jaxloco.observation.Observation`) of arrays
        or ``jax.ShapeDtypeStruct`` leaves.
      batch_dims: leading axes to drop (1 for a batch of robots ``(B, ...)``).

    Returns:
      ``{"type": name, "fields": {field: {"shape": [...], "dtype": "float32"}}}``, or ``None``
      when ``obs`` is not a NamedTuple of arrays.
    """
    if not hasattr(obs, "_fields"):
        return None
    fields = {}
    for name in obs._fields:
        x = getattr(obs, name)
        if not hasattr(x, "shape") or not hasattr(x, "dtype"):
            return None
        fields[name] = {"shape": list(x.shape[batch_dims:]), "dtype": str(jnp.dtype(x.dtype))}
    return {"type": type(obs).__name__, "fields": fields}


def observation_example(spec: dict):
    """One observation of zeros with the shapes of ``spec`` (from :func:`observation_spec`).

    Args:
      spec: the spec; its ``type`` must be ``"Observation"``.

    Returns:
      A :class:`~jaxloco.observation.Observation` of zeros (one robot).

    Raises:
      CheckpointError: a spec of another type.
    """
    if not isinstance(spec, dict) or spec.get("type") != "Observation":
        raise CheckpointError(f"observation_example: argument 'spec' must describe an "
                              f"Observation; got {spec!r}")
    fields = spec["fields"]
    return Observation(**{name: jnp.zeros(tuple(fields[name]["shape"]), fields[name]["dtype"])
                          for name in Observation._fields})


def save_carry(manager, step: int, carry, meta: dict | None = None) -> None:
    """Write a training carry as checkpoint ``step`` (items ``train_state``, ``robots``, ``meta``).

    Args:
      manager: from :func:`checkpoint_manager`.
      step: iterations done.
      carry: a NamedTuple with a ``train_state`` field (:class:`jaxloco.training.TrainCarry`).
      meta: extra JSON (e.g. ``{"iteration": step, "observation": observation_spec(...)}``).
    """
    import orbax.checkpoint as ocp

    meta = {**(meta or {}), "kind": "carry", "num_leaves": len(jax.tree.leaves(carry)),
            "layout": _layout(carry), "parameters": parameter_names(carry.train_state)}
    manager.save(
        step,
        args=ocp.args.Composite(
            train_state=ocp.args.StandardSave(_to_savable(carry.train_state)),
            robots=ocp.args.StandardSave(_to_savable(carry._replace(train_state=()))),
            meta=ocp.args.JsonSave(meta),
        ),
    )
    manager.wait_until_finished()


def _why(e: BaseException) -> str:
    lines = [ln.strip() for ln in str(e).strip().splitlines() if ln.strip()]
    text = lines[0] if lines else ""
    text = text if len(text) <= 200 else text[:197] + "..."
    return f"{type(e).__name__}: {text}" if text else type(e).__name__


def _is_failed_read_report(unraisable) -> bool:
    """A late report left by the reads of a checkpoint already found unreadable (and reported)."""
    value = unraisable.exc_value
    if isinstance(value, RuntimeError) and str(value) == "Event loop is closed":
        return True
    # the other reads' coroutines of the same restore, garbage-collected after it failed
    return ("Encountered error while reading array index" in str(value)
            or "_read_array_index" in repr(unraisable.object))


def _drop_closed_loop_unraisables() -> None:
    """Wrap ``sys.unraisablehook`` (once, after a failed read) to drop that read's late reports:
    "Event loop is closed", and the array-index read errors of its other coroutines."""
    previous = sys.unraisablehook
    if getattr(previous, "_drops_closed_loop", False):
        return

    def hook(unraisable):
        if _is_failed_read_report(unraisable):
            return
        previous(unraisable)

    hook._drops_closed_loop = True  # type: ignore[attr-defined]
    sys.unraisablehook = hook


@contextlib.contextmanager
def _quiet_failed_reads():
    """Hide the "Event loop is closed" tracebacks that a failed orbax read leaves behind.

    When a restore fails, orbax closes its asyncio loop while tensorstore still completes the
    other reads of the checkpoint; each completion then prints ``RuntimeError: Event loop is
    closed`` from tensorstore's threads (dozens of tracebacks after the real error, which is
    raised and reported). ``sys.stderr`` is held in a buffer while a read runs and, after a
    failed one, for a moment longer; what else was written there is passed on afterwards. The
    last stragglers reach ``sys.unraisablehook``, which then drops exactly that report.
    """
    buffer, real = io.StringIO(), sys.stderr
    sys.stderr = buffer
    try:
        yield
    except Exception:
        _drop_closed_loop_unraisables()
        time.sleep(0.5)  # the stragglers come within milliseconds of the failure
        raise
    finally:
        sys.stderr = real
        kept = []
        for line in buffer.getvalue().splitlines(keepends=True):
            noise = ("Traceback (most recent call last)" in line or "asyncio" in line
                     or "_check_closed" in line or "Event loop is closed" in line)
            if not noise:
                kept.append(line)
        if kept:
            real.write("".join(kept))


def _print_skip(where: Path, step: int, why: str) -> None:
    print(f"skipped checkpoint {step} of {where}: {why}", file=sys.stderr, flush=True)


def _read_meta(manager, step: int) -> dict:
    import orbax.checkpoint as ocp

    meta = manager.restore(step, args=ocp.args.Composite(meta=ocp.args.JsonRestore())).meta
    if not isinstance(meta, dict):
        raise ValueError(f"its meta item is a {type(meta).__name__}, not a JSON object")
    return dict(meta)


def read_meta(run_dir: str | Path, step: int) -> dict:
    """The JSON meta item of checkpoint ``step`` of ``run_dir`` (iteration, observation layout,
    and where training saved it, ``"curriculum"``: each robot's terrain type and level).

    Args:
      run_dir: a run or policy directory.
      step: one of :func:`checkpoint_steps`.

    Returns:
      The meta as a dict.

    Raises:
      CheckpointError: there is no such checkpoint, or its meta cannot be read.
    """
    steps = checkpoint_steps(run_dir)
    if int(step) not in steps:
        raise CheckpointError(f"read_meta: {Path(run_dir) / 'checkpoints'} has no checkpoint "
                              f"{step}; it has {steps}")
    try:
        return _read_meta(checkpoint_manager(run_dir, read_only=True), int(step))
    except Exception as e:  # orbax raises many kinds for a damaged item
        raise CheckpointError(f"read_meta: checkpoint {step} of {run_dir}: {_why(e)}") from None


def _candidates(manager, run_dir: Path, step: int | None) -> list[int]:
    steps = sorted((int(s) for s in manager.all_steps()), reverse=True)
    if not steps:
        raise CheckpointError(f"no checkpoint under {run_dir / 'checkpoints'}")
    if step is None:
        return steps
    if step not in steps:
        raise CheckpointError(f"{run_dir / 'checkpoints'} has no checkpoint {step}; it has "
                              f"{sorted(steps)}")
    return [step]


def _no_intact(run_dir: Path, skipped: list[str]) -> CheckpointError:
    return CheckpointError(f"no intact checkpoint under {run_dir / 'checkpoints'} "
                           f"({'; '.join(skipped)})")


_SkipFn = Callable[[Path, int, str], None]


def restore_carry(
    run_dir: str | Path,
    abstract,
    shardings,
    step: int | None = None,
    *,
    on_skip: _SkipFn | None = None,
) -> tuple[Any, Any | None, int, dict]:
    """Read the newest intact checkpoint of a run (or checkpoint ``step``) for training on.

    A checkpoint that cannot be read (a truncated or deleted file, a missing item) is skipped
    with one ``on_skip`` report and the next older one tried; with ``step`` given, only that one.

    Args:
      run_dir: the run directory.
      abstract: ``jax.eval_shape`` of the carry (a NamedTuple with ``train_state``).
      shardings: the carry's shardings (same structure).
      step: the checkpoint to read (default: the newest intact one).
      on_skip: ``f(run_dir, step, why)`` for each skipped checkpoint (default: one line on
        stderr).

    Returns:
      ``(train_state, robots, step, meta)``: ``robots`` is the carry with ``train_state=()``, or
      ``None`` for a policy-only checkpoint (:func:`save_policy`).

    Raises:
      CheckpointError: no checkpoint, none intact, or one of another configuration (a carry of
        another size or shapes: not skipped, since every older one would differ too).
    """
    import orbax.checkpoint as ocp

    run_dir = Path(run_dir)
    on_skip = on_skip or _print_skip
    manager = checkpoint_manager(run_dir, read_only=True)
    rest, rest_sh = abstract._replace(train_state=()), shardings._replace(train_state=())
    n_leaves, layout = len(jax.tree.leaves(abstract)), _layout(abstract)
    skipped = []
    for s in _candidates(manager, run_dir, step):
        try:
            meta = _read_meta(manager, s)
        except Exception as e:  # noqa: BLE001 - any failure to read means: not intact
            why = f"its meta item cannot be read ({_why(e)})"
        else:
            policy_only = meta.get("kind") == "policy" or "num_leaves" not in meta
            if not policy_only and (meta["num_leaves"] != n_leaves
                                    or meta.get("layout", layout) != layout):
                raise CheckpointError(
                    f"checkpoint {s} of {run_dir} holds a carry of {meta['num_leaves']} arrays "
                    f"(layout {meta.get('layout', '?')}); this config's has {n_leaves} (layout "
                    f"{layout}): a different num_envs, environment or network?"
                )
            _check_parameter_names(meta, abstract.train_state, f"checkpoint {s} of {run_dir}")
            items = {"train_state": ocp.args.StandardRestore(
                _savable_target(abstract.train_state, shardings.train_state))}
            if not policy_only:
                items["robots"] = ocp.args.StandardRestore(_savable_target(rest, rest_sh))
            try:
                with _quiet_failed_reads():
                    restored = manager.restore(s, args=ocp.args.Composite(**items))
                ts = _from_savable(restored.train_state, abstract.train_state,
                                   shardings.train_state)
                robots = None if policy_only else _from_savable(restored.robots, rest, rest_sh)
                return ts, robots, s, meta
            except Exception as e:  # noqa: BLE001
                why = f"it cannot be read ({_why(e)})"
        if step is not None:
            raise CheckpointError(f"checkpoint {s} of {run_dir}: {why}")
        on_skip(run_dir, s, why)
        skipped.append(f"{s}: {why}")
    raise _no_intact(run_dir, skipped)


def save_policy(
    run_dir: str | Path,
    train_state,
    step: int,
    *,
    obs_example=None,
    meta: dict | None = None,
    overwrite: bool = False,
) -> Path:
    """Write a policy-only checkpoint (the train state, no robots) as ``run_dir/checkpoints/step``.

    With ``config.json`` beside it (:func:`jaxloco.config.save_config`) the directory is a run
    that ``restore_train_state``, ``examples/evaluate.py --run`` and ``train(resume=True)`` read.
    A policy directory holds one policy: where ``run_dir`` already has checkpoints, the call
    raises ``FileExistsError`` unless ``overwrite``, which replaces them all: the new checkpoint
    is written completely in ``run_dir/.save_policy-<ns>/`` first and then swapped in by two
    renames, so an interruption leaves the old policy in place (or, between the renames, both
    in that staging directory), never a half-written one.

    Args:
      run_dir: the output directory (created).
      train_state: the :class:`~jaxloco.ppo.TrainState`.
      step: the step it is saved as (the iterations it was trained for, >= 0).
      obs_example: one robot's observation (recorded as :func:`observation_spec`, so that
        loading needs no environment); ``None`` records none.
      meta: extra JSON (e.g. where the policy came from).
      overwrite: replace the checkpoints ``run_dir`` already holds.

    Returns:
      The checkpoint's directory.

    Raises:
      FileExistsError: ``run_dir`` holds checkpoints and ``overwrite`` is false.
      ValueError: ``step`` is negative.
    """
    import orbax.checkpoint as ocp

    if int(step) < 0:
        raise ValueError(f"save_policy: step must be >= 0, got {step}")
    run_dir = Path(run_dir).absolute()
    existing = checkpoint_steps(run_dir)
    if existing and not overwrite:
        raise FileExistsError(
            f"save_policy: run_dir={str(run_dir)!r} already holds checkpoint step(s) {existing}; "
            "pass overwrite=True to replace them, or choose another directory")
    spec = None if obs_example is None else observation_spec(obs_example)
    meta = {**(meta or {}), "kind": "policy", "step": int(step), "observation": spec,
            "parameters": parameter_names(train_state)}
    staging = run_dir / f".save_policy-{time.time_ns()}"  # its own manager: no step to skip
    manager = checkpoint_manager(staging, keep=1)
    saved = manager.save(
        int(step),
        args=ocp.args.Composite(
            train_state=ocp.args.StandardSave(_to_savable(jax.device_get(train_state))),
            meta=ocp.args.JsonSave(meta),
        ),
    )
    manager.wait_until_finished()
    manager.close()
    if not saved:  # orbax declines without raising; never leave a directory that looks saved
        shutil.rmtree(staging, ignore_errors=True)
        raise RuntimeError(f"save_policy: orbax did not save step {step} in {staging}")
    target = run_dir / "checkpoints"
    retired = staging / "replaced"
    if target.exists():
        target.rename(retired)
    (staging / "checkpoints").rename(target)
    shutil.rmtree(staging, ignore_errors=True)
    return target / str(int(step))


def restore_train_state(
    run_dir: str | Path,
    ppo=None,
    obs_example=None,
    step: int | None = None,
    *,
    on_skip: _SkipFn | None = None,
) -> tuple[Any, int]:
    """Load only the :class:`~jaxloco.ppo.TrainState` of a run or a policy directory.

    Needs no environment: the PPO comes from the run's ``config.json`` and the parameter shapes
    from the observation spec the checkpoint records (both can be given instead). A checkpoint
    that cannot be read is skipped (one ``on_skip`` report) for the next older one, unless
    ``step`` is given.

    Args:
      run_dir: a :func:`jaxloco.training.train` run directory or a :func:`save_policy` one.
      ppo: PPO functions of the run's network (default: from ``run_dir/config.json``).
      obs_example: one observation (default: from the checkpoint's observation spec).
      step: checkpoint step (iterations done); default the newest intact one.
      on_skip: ``f(run_dir, step, why)`` for each skipped checkpoint (default: one line on
        stderr).

    Returns:
      ``(train_state, step)``, on the default device.

    Raises:
      CheckpointError: no checkpoint, none intact, ``step`` absent or unreadable, or no
        observation spec and no ``obs_example``.
      jaxloco.config.ConfigError: ``ppo`` not given and ``config.json`` missing or invalid.
    """
    import orbax.checkpoint as ocp

    run_dir = Path(run_dir)
    on_skip = on_skip or _print_skip
    if ppo is None:
        ppo = make_stage_ppo(load_config(run_dir))
    if not run_dir.is_dir():
        raise CheckpointError(f"{run_dir}: not a directory")
    manager = checkpoint_manager(run_dir, read_only=True)
    device = jax.sharding.SingleDeviceSharding(jax.local_devices()[0])
    skipped = []
    for s in _candidates(manager, run_dir, step):
        try:
            meta = _read_meta(manager, s)
            obs = obs_example
            if obs is None:
                if not meta.get("observation"):
                    raise CheckpointError(
                        f"restore_train_state: checkpoint {s} of {run_dir} records no "
                        f"observation spec (written before it did); pass obs_example")
                obs = observation_example(meta["observation"])
            abstract = jax.eval_shape(ppo.init, jax.random.PRNGKey(0), obs)
            _check_parameter_names(meta, abstract, f"checkpoint {s} of {run_dir}")
            shardings = jax.tree.map(lambda _: device, abstract)
            with _quiet_failed_reads():
                restored = manager.restore(s, args=ocp.args.Composite(
                    train_state=ocp.args.StandardRestore(_savable_target(abstract, shardings))))
            return _from_savable(restored.train_state, abstract, shardings), int(s)
        except CheckpointError:
            raise
        except Exception as e:  # noqa: BLE001 - any failure to read means: not intact
            why = f"it cannot be read ({_why(e)})"
        if step is not None:
            raise CheckpointError(f"checkpoint {s} of {run_dir}: {why}")
        on_skip(run_dir, s, why)
        skipped.append(f"{s}: {why}")
    raise _no_intact(run_dir, skipped)


# The policy of a run is read by the one loader, jaxloco.policy; the old paths warn.
_MOVED = {"load_policy": "load_policy", "LoadedPolicy": "Policy"}


def __getattr__(name: str):
    if name not in _MOVED:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    warnings.warn(f"{__name__}.{name} moved to jaxloco.policy.{_MOVED[name]}; import it from "
                  "there", DeprecationWarning, stacklevel=2)
    return getattr(importlib.import_module("jaxloco.policy"), _MOVED[name])
