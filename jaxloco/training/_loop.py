"""The host loop of a run: :func:`train`, a short loop over named steps.

1. ``_prepare``: every check that can refuse the run (the config, the run directory, the checkpoint
   to resume) before anything is written, and what every later step reads (``_Run``);
2. ``_resume`` or ``_fresh_carry``: the first carry, from the checkpoint resumed from or from fresh
   robots;
3. ``config.json``; ``_Checkpoints`` (the saves, and which step is on disk) and ``_Compiled`` (one
   compilation per stage, timed, checked against the device's memory);
4. ``_iterate``: the iterations, each one call of the jitted iteration, with the time limit, the
   switch to stage 2, the NaN guard, the records (``metrics.jsonl``, TensorBoard, progress) and
   the periodic checkpoints;
5. ``_finish``: the learning curve and the one-line summary.
"""

from __future__ import annotations

import contextlib
import shutil
import threading
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import Mesh

from jaxloco import checkpoint as ckpt
from jaxloco import config as config_lib
from jaxloco import learner, rundir
from jaxloco import normalization as norm
from jaxloco._static import as_argument
from jaxloco.ppo import PPO
from jaxloco.training._iteration import (
    TrainCarry,
    _init_fn,
    _saved_tiles,
    carry_sharding,
    curriculum_of,
    init_carry,
    make_env,
    make_mesh,
    make_train_iteration,
    stage_env,
)
from jaxloco.training._memory import check_memory
from jaxloco.training._records import (
    _host_metrics,
    _Logger,
    _plot_learning_curve,
    _Progress,
    _say,
    _summary,
)

if TYPE_CHECKING:
    from jaxloco.config import TrainConfig

__all__ = ["TrainResult", "train"]


class TrainResult(NamedTuple):
    """What :func:`train` returns.

    Attributes:
      carry: the last good :class:`TrainCarry`.
      iterations: iterations done in total (including those before a resume).
      stopped: ``None`` if the run finished, else why it stopped (the NaN guard's message).
      history: the metrics of every iteration of this call (dicts of floats).
      compile_s: seconds spent compiling the iteration (all stages).
      steps_per_s: environment steps per second over this call's iterations, compile excluded.
      last_checkpoint: step of the newest checkpoint on disk (``None`` if none).
      signal: the number of the stop signal (SIGTERM, SIGINT) that ended the run early, after a
        checkpoint (``None`` if none did); ``jaxloco-train`` exits with ``128 + signal``.
    """

    carry: TrainCarry
    iterations: int
    stopped: str | None
    history: list[dict[str, float]]
    compile_s: float
    steps_per_s: float
    last_checkpoint: int | None
    signal: int | None = None


def train(
    config: TrainConfig,
    run_dir: str | Path,
    resume: bool = False,
    progress: bool = True,
    *,
    env=None,
    mesh: Mesh | None = None,
    distributed: bool = False,
    distributed_args: dict | None = None,
    time_limit_s: float | None = None,
    resume_from: int | None = None,
) -> TrainResult:
    """Train ``config`` into ``run_dir``: the host loop around :func:`make_train_iteration`.

    Writes ``config.json``, ``metrics.jsonl`` (one JSON record per iteration: ``iteration``,
    ``env_steps``, ``time_s``, ``stage`` and the metrics), TensorBoard events under ``tb/``,
    orbax checkpoints under ``checkpoints/`` every ``checkpoint_every`` iterations and at the end,
    and ``learning_curve.png``. Prints a summary (steps/s excluding compilation, compile time).
    Every check that can refuse the run (the config, the run directory, the checkpoint to resume)
    comes before anything is written.

    NaN guard: when an iteration's parameters or loss are not finite, the run stops without
    using that iteration; the carry before it is checkpointed (if not already) so the newest
    checkpoint is the last good state, and ``TrainResult.stopped`` says so.

    Resume: from the newest intact checkpoint (a damaged one is skipped with one line saying
    why) or from ``resume_from``; checkpoints newer than the one resumed from are moved to
    ``checkpoints_skipped/``. ``config`` may differ from the run's ``config.json``: a new
    ``ppo.learning_rate`` replaces the checkpoint's (adaptive) learning rate; ``num_envs`` and
    ``random_episode_start`` act only on fresh robots and are refused when the checkpoint holds
    the robots; a network or environment of another shape is refused by the checkpoint's layout.
    ``config.json`` is rewritten only once the resume is known to work.

    Args:
      config: the run.
      run_dir: output directory (created).
      resume: continue from the newest intact checkpoint in ``run_dir`` (train state,
        environment states, episode statistics and iteration count; iteration keys are
        ``fold_in(PRNGKey(seed), i)``, so the continuation equals an uninterrupted run). Starts
        fresh if there is none. A policy-only checkpoint (no robots) resumes with fresh robots,
        each on the terrain tile it had (the meta's ``"curriculum"``, :func:`curriculum_of`,
        where it has one for ``num_envs`` robots; else levels ``0..max_init_level``).
      progress: show a tqdm progress bar (else print a line every ``log_every`` iterations).
      env: an environment to use instead of :func:`make_env` (tests use a tiny one).
      mesh: device mesh (default :func:`make_mesh` over all devices).
      distributed: call ``jax.distributed.initialize(**distributed_args)`` first (multi-host).
      distributed_args: keyword arguments of ``jax.distributed.initialize``.
      time_limit_s: wall-clock budget of this call, s (compilation included): the run stops
        after the iteration that crosses it, checkpointed, and ``--resume`` continues it.
      resume_from: resume from this checkpoint step (implies ``resume``); it must be intact.

    Returns:
      A :class:`TrainResult`.

    Raises:
      ConfigError: the config is invalid, ``run_dir`` is a file or under one, it has checkpoints
        and ``resume`` is off, or a change on resume cannot apply (one-line messages).
      CheckpointError: ``resume_from`` is absent or damaged, no checkpoint is intact, or the
        checkpoint is of another configuration.
      jaxloco.rundir.RunBusyError: another live process trains ``run_dir`` (a ``ConfigError``;
        the run holds ``run_dir/.lock`` for its lifetime, :mod:`jaxloco.rundir`).
      jaxloco.rundir.DiskFullError: a checkpoint, ``metrics.jsonl``, TensorBoard or
        ``config.json`` write failed for want of space: one line naming what failed, the newest
        good checkpoint and the resume command (a partial checkpoint is removed).
    """
    wall0 = time.perf_counter()
    if distributed:
        jax.distributed.initialize(**(distributed_args or {}))
    run_dir = Path(run_dir)
    resume = resume or resume_from is not None
    _check_run_dir(run_dir)
    held = (rundir.hold(run_dir, "training") if jax.process_index() == 0
            else contextlib.nullcontext())
    with held:
        try:
            return _train_held(config, run_dir, resume, resume_from, progress, env, mesh,
                               time_limit_s, wall0)
        except rundir.DiskFullError:
            raise
        except Exception as e:  # a write that failed for want of space, wherever it was
            if not rundir.is_disk_full(e):
                raise
            steps = ckpt.checkpoint_steps(run_dir)
            raise rundir.disk_full_error("a write", run_dir, steps[-1] if steps else None) \
                from None


def _train_held(config: TrainConfig, run_dir: Path, resume: bool, resume_from: int | None,
                progress: bool, env, mesh: Mesh | None, time_limit_s: float | None,
                wall0: float) -> TrainResult:
    """:func:`train`'s steps, with the run directory held."""
    run, steps, saved_config = _prepare(config, run_dir, resume, resume_from, env, mesh)
    if resume and steps:
        carry, start = _resume(run, steps, saved_config, resume_from)
    else:
        carry, start = _fresh_carry(run), 0
    if run.lead:  # written only now that the resume is known to work
        run_dir.mkdir(parents=True, exist_ok=True)
        try:
            config_lib.save_config(config, run_dir / "config.json")
        except OSError as e:
            if rundir.is_disk_full(e):
                raise rundir.disk_full_error("writing config.json", run_dir,
                                             steps[-1] if steps else None) from None
            raise
    checkpoints, compiled = _Checkpoints(run), _Compiled(run)
    with rundir.stop_signals() as stop:
        if start < config.iterations:  # compile before the progress bar starts its clock
            compiled(_stage_of(config, start), carry)
        logger = _Logger(run_dir, start, run.lead, last_good=lambda: checkpoints.saved,
                         config=config)
        bar = _Progress(config, start, progress and run.lead, run.lead)
        try:
            loop = _iterate(run, carry, start, compiled, checkpoints, logger, bar, wall0,
                            time_limit_s, stop)
        except BaseException:
            bar.close()
            logger.close(quiet=True)  # the first error is the one to report
            raise
        bar.close()
        logger.close()
        return _finish(run, loop, start, compiled.seconds, checkpoints.saved, stop.signum)


def _finish(run: _Run, loop: _Loop, start: int, compile_s: float,
            saved: int | None, signum: int | None = None) -> TrainResult:
    """The learning curve, the summary line, and the :class:`TrainResult`."""
    config = run.config
    n_run = loop.done - start
    sps = n_run * config.steps_per_iteration / loop.run_s if loop.run_s > 0 else 0.0
    metrics = run.run_dir / "metrics.jsonl"
    if run.lead and metrics.exists():
        _plot_learning_curve(metrics, run.run_dir / "learning_curve.png")
    if loop.stopped:
        _say(run.lead, loop.stopped)
    _say(run.lead, _summary(config, loop.history, loop.done, n_run, compile_s, sps, saved,
                            run.run_dir))
    return TrainResult(loop.carry, loop.done, loop.stopped, loop.history, compile_s, sps, saved,
                       signum if loop.stopped and loop.stopped.startswith("SIG") else None)


class _Run(NamedTuple):
    """What every step of a run reads; fixed once :func:`_prepare` has checked the run."""

    config: TrainConfig
    run_dir: Path
    lead: bool  # process 0: the one that writes logs and says things
    env: Any
    mesh: Mesh
    ppos: dict[int, PPO]  # by stage
    key: jax.Array  # PRNGKey(config.seed); iteration i runs on fold_in(key, i)
    abstract: TrainCarry  # the carry's shapes
    shardings: TrainCarry
    obs_spec: dict | None  # one robot's observation, recorded in every checkpoint


def _prepare(config: TrainConfig, run_dir: Path, resume: bool, resume_from: int | None, env,
             mesh: Mesh | None) -> tuple[_Run, list[int], TrainConfig | None]:
    """Every check that can refuse the run, before anything is written; returns the run, the
    checkpoint steps on disk and the run's own ``config.json`` (when resuming one)."""
    _check_run_dir(run_dir)
    try:
        ppos = {1: learner.make_stage_ppo(config, 1)}
        if config.stage2_iteration is not None:
            ppos[2] = learner.make_stage_ppo(config, 2)
    except ValueError as e:
        raise config_lib.ConfigError(str(e)) from None
    steps = ckpt.checkpoint_steps(run_dir)
    if not resume and steps:
        raise config_lib.ConfigError(
            f"train: {run_dir} already has checkpoints {steps}; pass resume=True (--resume) to "
            f"continue it or choose a new run directory"
        )
    if resume_from is not None and resume_from not in steps:
        raise ckpt.CheckpointError(f"train: {run_dir / 'checkpoints'} has no checkpoint "
                                   f"{resume_from}; it has {steps}")
    saved_config = None
    if resume and steps and (run_dir / "config.json").exists():
        saved_config = config_lib.load_config(run_dir)
    mesh = make_mesh() if mesh is None else mesh
    env = make_env(config) if env is None else env
    key = jax.random.PRNGKey(config.seed)
    abstract = jax.eval_shape(_init_fn(ppos[1], config), as_argument(env), key)
    run = _Run(config, run_dir, jax.process_index() == 0, env, mesh, ppos, key, abstract,
               carry_sharding(abstract, mesh),
               ckpt.observation_spec(abstract.env_state.obs, batch_dims=1))
    return run, steps, saved_config


def _fresh_carry(run: _Run) -> TrainCarry:
    """Fresh robots (levels ``0..max_init_level``) and a fresh network, in stage 1's environment."""
    return init_carry(stage_env(run.env, run.config, 1), run.ppos[1], run.config, run.key,
                      run.mesh)


def _resume(run: _Run, steps: list[int], saved_config: TrainConfig | None,
            resume_from: int | None) -> tuple[TrainCarry, int]:
    """The carry of the newest intact checkpoint (or of ``resume_from``) and its step.

    A policy-only checkpoint (parameters, optimiser, normaliser: what a committed run keeps) gets
    fresh robots, each on the tile it had where the checkpoint recorded the curriculum. A new
    ``ppo.learning_rate`` replaces the checkpoint's; checkpoints newer than the one resumed from
    are moved to ``checkpoints_skipped/``.
    """
    config, run_dir, lead = run.config, run.run_dir, run.lead
    ts, robots, start, meta = ckpt.restore_carry(
        run_dir, run.abstract, run.shardings, resume_from,
        on_skip=lambda d, s, why: _say(lead, f"skipped checkpoint {s} of {d}: {why}"))
    changes = _resume_changes(saved_config, config, robots is not None, start, run_dir)
    if "ppo.learning_rate" in changes:
        old, new = changes["ppo.learning_rate"]
        _say(lead, f"ppo.learning_rate: {new:g} replaces the checkpoint's learning rate "
                   f"{float(np.asarray(ts.learning_rate)):g} (config.json had {old:g})")
        ts = ts._replace(learning_rate=jax.device_put(
            jnp.asarray(new, jnp.float32), run.shardings.train_state.learning_rate))
    if robots is not None:
        carry = robots._replace(train_state=ts)
        _say(lead, f"resumed {run_dir} from checkpoint {start}")
    else:
        fresh_env = stage_env(run.env, config, _stage_of(config, start))
        tiles = None
        if hasattr(fresh_env, "reset_at") and hasattr(fresh_env, "grid"):
            tiles = _saved_tiles(meta, config, *fresh_env.grid.tile_origins.shape[:2])
        carry = init_carry(fresh_env, run.ppos[1], config, jax.random.fold_in(run.key, start),
                           run.mesh, tiles=tiles)._replace(train_state=ts)
        where = ("on the curriculum's saved levels, mean "
                 f"{float(np.mean(tiles[1])):.2f}" if tiles is not None else
                 f"on levels 0..{config.env.terrain.max_init_level}")
        _say(lead, f"resumed {run_dir} from the policy-only checkpoint {start} "
                   f"(training state restored, robots reset {where})")
    newer = [s for s in steps if s > start]
    if newer:
        _move_aside(run_dir, newer, f"resuming from {start}", lead)
    return carry, start


class _Checkpoints:
    """The run's checkpoint manager and the newest step on disk (``saved``)."""

    def __init__(self, run: _Run):
        self.run = run
        self.manager = ckpt.checkpoint_manager(run.run_dir, keep=run.config.keep_checkpoints)
        self.saved = self.manager.latest_step()

    def save(self, step: int, carry: TrainCarry) -> None:
        """Checkpoint ``carry`` as ``step`` (with the curriculum), unless ``step`` is on disk.

        A save that fails for want of space removes its partial folder (so that the space it
        took is free again) and raises :class:`~jaxloco.rundir.DiskFullError`; the checkpoints
        before it are untouched.
        """
        if step == self.saved:
            return
        meta = {"iteration": step, "observation": self.run.obs_spec}
        curriculum = curriculum_of(carry)
        if curriculum is not None:
            meta["curriculum"] = curriculum
        with rundir.quiet_disk_full_logs():
            try:
                ckpt.save_carry(self.manager, step, carry, meta)
            except Exception as e:
                if not rundir.is_disk_full(e):
                    raise
                with contextlib.suppress(Exception):
                    self.manager.close()
                _join_writer_threads()  # orbax's, still failing, before the clean-up
                checkpoints = self.run.run_dir / "checkpoints"
                for partial in checkpoints.glob(f"{step}.orbax-checkpoint-tmp*"):
                    shutil.rmtree(partial, ignore_errors=True)
                raise rundir.disk_full_error(f"saving checkpoint {step}", self.run.run_dir,
                                             self.saved) from None
        self.saved = step


def _join_writer_threads(timeout_s: float = 30.0) -> None:
    """Wait (at most ``timeout_s``) for orbax's background writer threads of a failed save,
    which otherwise go on writing into the partial checkpoint and report their own failures
    when the interpreter exits."""
    deadline = time.monotonic() + timeout_s
    for thread in threading.enumerate():
        if type(thread).__name__ == "_SignalingThread" and thread.is_alive():
            with contextlib.suppress(Exception):  # orbax's join re-raises the thread's error
                thread.join(max(0.0, deadline - time.monotonic()))


class _Compiled:
    """The jitted iteration of each stage, compiled once, timed, checked against the device."""

    def __init__(self, run: _Run):
        self.run = run
        self.fns: dict[int, Any] = {}
        self.seconds = 0.0

    def __call__(self, stage: int, carry: TrainCarry):
        if stage not in self.fns:
            run = self.run
            t0 = time.perf_counter()
            fn = make_train_iteration(stage_env(run.env, run.config, stage), run.ppos[stage],
                                      run.config, run.mesh)
            lowered = fn.lower(carry, run.key)
            t1 = time.perf_counter()
            self.fns[stage] = lowered.compile()
            t2 = time.perf_counter()
            check_memory(self.fns[stage].memory_analysis(), jax.local_devices()[0])
            self.seconds += t2 - t0
            # where compile time goes: tracing + lowering to StableHLO (Python, JAX) vs XLA
            _say(run.lead, f"compiled stage {stage}: trace + lower {t1 - t0:.1f} s, "
                           f"XLA {t2 - t1:.1f} s")
        return self.fns[stage]


class _Loop(NamedTuple):
    """What :func:`_iterate` hands back."""

    carry: TrainCarry  # the last good carry
    done: int  # iterations done in total
    stopped: str | None
    history: list[dict[str, float]]
    run_s: float  # seconds in the jitted iterations


def _iterate(run: _Run, carry: TrainCarry, start: int, compiled: _Compiled,
             checkpoints: _Checkpoints, logger: _Logger, progress: _Progress, wall0: float,
             time_limit_s: float | None, stop: rundir.StopRequest | None = None) -> _Loop:
    """Iterations ``start .. config.iterations``: stops once ``time_limit_s`` since ``wall0`` has
    passed or a stop signal came (both checkpointed), or at the first non-finite iteration (the
    NaN guard: that iteration is not used, the carry before it is checkpointed)."""
    config, lead = run.config, run.lead
    history: list[dict[str, float]] = []
    run_s, stopped, done = 0.0, None, start
    for it in range(start, config.iterations):
        if stop is not None and stop.signum is not None:
            checkpoints.save(it, carry)
            stopped = (f"{stop.name}: stopped after {it} iterations, checkpoint "
                       f"{checkpoints.saved} written; resume: {rundir.resume_command(run.run_dir)}")
            break
        if time_limit_s is not None and time.perf_counter() - wall0 > time_limit_s:
            checkpoints.save(it, carry)
            stopped = (f"time limit: stopped after {it} iterations ({time_limit_s:.0f} s); "
                       f"--resume continues from checkpoint {checkpoints.saved}")
            break
        stage = _stage_of(config, it)
        if it == config.stage2_iteration and it > 0 and config.randomize_from_stage == 2:
            # noise and randomization start: let the statistics follow the new observations
            carry = _forget_statistics(carry, config.steps_per_iteration)
            _say(lead, f"stage 2 from iteration {it}: observation statistics now weigh as "
                       f"one iteration's {config.steps_per_iteration:,} samples")
        fn = compiled(stage, carry)
        t0 = time.perf_counter()
        new_carry, metrics = fn(carry, jax.random.fold_in(run.key, it))
        host = _host_metrics(metrics)
        dt = time.perf_counter() - t0
        if host.pop("nonfinite"):
            checkpoints.save(it, carry)
            stopped = (f"NaN guard: iteration {it} produced non-finite parameters or loss; "
                       f"stopped, the last good state is checkpoint {checkpoints.saved} in "
                       f"{run.run_dir / 'checkpoints'}")
            break
        carry, done, run_s = new_carry, it + 1, run_s + dt
        record = {"iteration": it, "env_steps": done * config.steps_per_iteration,
                  "time_s": dt, "stage": stage, **host}
        history.append(record)
        logger.write(record)
        if done % config.checkpoint_every == 0 or done == config.iterations:
            checkpoints.save(done, carry)
        progress.update(it, done, dt, host)
    return _Loop(carry, done, stopped, history, run_s)


def _forget_statistics(carry: TrainCarry, keep: int) -> TrainCarry:
    """``carry`` with its normaliser weighted as ``keep`` samples (``normalization.forget``).

    At the switch to stage 2: stage 1's exact observations and nominal robot leave features of
    variance 0 (the privileged friction, payload), which the cumulative statistics of ~1e9
    samples would otherwise keep normalising with the largest gain, clipped, for hundreds of
    iterations once they vary.
    """
    ts = carry.train_state
    stats = norm.forget(ts.normalizer, keep)
    count = jax.device_put(stats.count, ts.normalizer.count.sharding)
    return carry._replace(train_state=ts._replace(normalizer=stats._replace(count=count)))


def _stage_of(config: TrainConfig, iteration: int) -> int:
    s2 = config.stage2_iteration
    return 2 if s2 is not None and iteration >= s2 else 1


def _check_run_dir(run_dir: Path) -> None:
    """A one-line error if ``run_dir`` cannot be a run directory (a file, or under one)."""
    if run_dir.exists() and not run_dir.is_dir():
        raise config_lib.ConfigError(f"train: run directory {run_dir} is a file, not a directory")
    for parent in run_dir.parents:
        if parent.exists():
            if not parent.is_dir():
                raise config_lib.ConfigError(
                    f"train: run directory {run_dir} is under {parent}, a file")
            break


# Fields that act only when the robots are created: with a whole carry restored they do nothing.
_FRESH_START_ONLY = ("num_envs", "random_episode_start")


def _resume_changes(saved: TrainConfig | None, config: TrainConfig, robots_restored: bool,
                    step: int, run_dir: Path) -> dict[str, tuple[Any, Any]]:
    """The changes against the run's config.json; refuses those a resume cannot apply."""
    if saved is None:
        return {}
    changes = config_lib.config_changes(saved, config)
    if robots_restored:
        for name in _FRESH_START_ONLY:
            if name in changes:
                old, new = changes[name]
                raise config_lib.ConfigError(
                    f"train: {name} = {new!r} cannot apply on resume: checkpoint {step} of "
                    f"{run_dir} holds the robots of {name} = {old!r} (start a new run directory "
                    f"to change it)"
                )
    return changes


def _move_aside(run_dir: Path, steps: list[int], why: str, lead: bool) -> None:
    """Move checkpoints out of ``checkpoints/`` (kept under ``checkpoints_skipped/``), so that
    the run's next saves do not collide with them."""
    if not lead:
        return
    for s in steps:
        src = run_dir / "checkpoints" / str(s)
        dst = run_dir / "checkpoints_skipped" / str(s)
        n = 1
        while dst.exists():
            dst, n = run_dir / "checkpoints_skipped" / f"{s}.{n}", n + 1
        dst.parent.mkdir(parents=True, exist_ok=True)
        shutil.move(str(src), str(dst))
        _say(lead, f"moved checkpoint {s} to {dst} ({why})")
