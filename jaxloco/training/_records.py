"""What the host loop writes and says: ``metrics.jsonl`` and TensorBoard (process 0 only), the
learning curve, the iteration's metrics on the host, the progress bar or lines, the summary."""

from __future__ import annotations

import contextlib
import json
import math
import threading
from pathlib import Path

import jax
import numpy as np

from jaxloco.rundir import disk_full_error, is_disk_full

__all__: list[str] = []

_LEVEL_BY_TYPE = "env/terrain_level/"
"""Prefix of the mean terrain level per terrain type (``env/terrain_level/<type>``)."""
_UNDEFINED_WHEN_EMPTY = (_LEVEL_BY_TYPE, "env/promoted", "env/demoted")
"""Metrics that are NaN where a terrain type had no robot or no reset in the iteration (or no
episode ended at all): left out of that iteration's record rather than written as NaN."""


class _Logger:
    """metrics.jsonl + TensorBoard (+ Weights & Biases with ``"wandb"`` in ``loggers``), written
    by process 0 only.

    A write that fails for want of space raises :class:`~jaxloco.rundir.DiskFullError` (from
    :meth:`write`, or from :meth:`close` for TensorBoard's own writer thread, whose failure is
    recorded here instead of printed as that thread's traceback).
    """

    def __init__(self, run_dir: Path, start: int, enabled: bool, last_good=lambda: None,
                 config=None):
        self.enabled = enabled
        self.run_dir = run_dir
        self.path = run_dir / "metrics.jsonl"
        self.last_good = last_good  # () -> the newest checkpoint on disk, for the messages
        self.tb = None
        self.tb_failed: BaseException | None = None
        self.wandb = None
        if not enabled:
            return
        try:
            self._keep_records_before(start)
        except OSError as e:
            self._raise_if_full(e, "rewriting metrics.jsonl")
            raise
        loggers = ("tensorboard",) if config is None else config.loggers
        if "wandb" in loggers:
            from jaxloco.training._wandb import WandBRun

            self.wandb = WandBRun(run_dir, config, _plot_learning_curve)
        if "tensorboard" not in loggers:
            return
        from tensorboardX import SummaryWriter

        try:
            # a deep queue: tensorboardX's writer thread empties it, and one that failed (a full
            # disk) must not leave add_scalar blocked on a full queue of 10 (its default)
            self.tb = SummaryWriter(str(run_dir / "tb"), max_queue=1_000_000)
        except OSError as e:
            self._raise_if_full(e, "writing TensorBoard events (tb/)")
            raise
        self._hook = threading.excepthook
        threading.excepthook = self._thread_failed

    def _keep_records_before(self, start: int) -> None:
        if self.path.exists():  # drop records of iterations after the checkpoint resumed from
            records, bad = _read_metrics(self.path)
            kept = [r for r in records if r["iteration"] < start]
            if bad:
                print(f"{self.path}: dropped {bad} incomplete or invalid line(s) (a partial "
                      f"last record?); kept the {len(kept)} records before iteration {start}",
                      flush=True)
            tmp = self.path.with_name(self.path.name + ".tmp")
            tmp.write_text("".join(json.dumps(r) + "\n" for r in kept))
            tmp.replace(self.path)

    def _thread_failed(self, args) -> None:
        """``threading.excepthook`` while the writer is open: TensorBoard's writer thread that
        ran out of space is recorded (the next :meth:`write` or :meth:`close` raises)."""
        if type(args.thread).__name__ == "_EventLoggerThread" and is_disk_full(args.exc_value):
            self.tb_failed = args.exc_value
            return
        self._hook(args)

    def _raise_if_full(self, error: BaseException, what: str) -> None:
        if is_disk_full(error):
            raise disk_full_error(what, self.run_dir, self.last_good()) from None

    def write(self, record: dict) -> None:
        if not self.enabled:
            return
        if self.tb_failed is not None:
            self._raise_if_full(self.tb_failed, "writing TensorBoard events (tb/)")
        try:
            with self.path.open("a") as f:
                f.write(json.dumps(record) + "\n")
        except OSError as e:
            self._raise_if_full(e, "writing metrics.jsonl")
            raise
        step = record["env_steps"]
        scalars = {k: v for k, v in record.items() if k not in ("iteration", "env_steps")
                   and isinstance(v, float) and math.isfinite(v)}
        if self.tb is not None:
            for k, v in scalars.items():
                self.tb.add_scalar(k, v, step)
        if self.wandb is not None:
            self.wandb.log(record["iteration"], step, scalars)

    def close(self, quiet: bool = False) -> None:
        """Flush and close TensorBoard's writer (and finish the W&B run, with the learning
        curve); ``quiet``: while another error is on its way out, swallow this one's (the
        first error is the one to report)."""
        if self.wandb is not None:
            wb, self.wandb = self.wandb, None
            wb.finish(self.path, quiet)
        if self.tb is None:
            return
        tb, self.tb = self.tb, None
        try:
            tb.flush()
            tb.close()
        except OSError as e:
            _abandon(tb)
            if not quiet:
                self._raise_if_full(e, "writing TensorBoard events (tb/)")
                raise
        finally:
            if threading.excepthook == self._thread_failed:
                threading.excepthook = self._hook
        if self.tb_failed is not None and not quiet:
            self._raise_if_full(self.tb_failed, "writing TensorBoard events (tb/)")


def _abandon(tb) -> None:
    """Mark a SummaryWriter's event files closed after a failed close, so that tensorboardX's
    exit hook does not try (and fail, with a traceback) again."""
    for writer in (getattr(tb, "all_writers", None) or {}).values():
        events = getattr(writer, "event_writer", None)
        if events is None:
            continue
        worker = getattr(events, "_worker", None)
        if worker is not None:  # its queue is closed at exit: stop it first
            with contextlib.suppress(Exception):
                worker.stop()
        if hasattr(events, "_closed"):
            events._closed = True
    tb.file_writer = tb.all_writers = None


def _read_metrics(path: Path) -> tuple[list[dict], int]:
    """The complete records of a ``metrics.jsonl`` and the number of lines that are not one."""
    records, bad = [], 0
    for line in path.read_text(errors="replace").splitlines():
        if not line.strip():
            continue
        try:
            record = json.loads(line)
        except json.JSONDecodeError:
            bad += 1
            continue
        if isinstance(record, dict) and isinstance(record.get("iteration"), int) \
                and "env_steps" in record:
            records.append(record)
        else:
            bad += 1
    return records, bad


def _changes(values) -> bool:
    """Whether the finite ones of ``values`` (any shape; NaN where a row has none) differ."""
    finite = np.asarray(values, np.float64)
    finite = finite[np.isfinite(finite)]
    return finite.size > 0 and finite.max() > finite.min()


def _types_logged(rows: list[dict]) -> list[str]:
    """The terrain types with an ``env/terrain_level/<type>`` in any row, in first-seen order."""
    seen = dict.fromkeys(k[len(_LEVEL_BY_TYPE):] for r in rows for k in r
                         if k.startswith(_LEVEL_BY_TYPE))
    return list(seen)


def _plot_learning_curve(metrics_path: Path, out: Path) -> None:
    """``learning_curve.png`` vs env steps: mean reward per step, mean length of the episodes that
    ended (steps), the mean terrain level where it changes (a one-level terrain has none), the
    mean level of each terrain type (one line each, a legend) where the run has more than one
    type and their levels change, and with heading commands the mean heading error (degrees;
    about 90 for robots that ignore their target headings, 0 for robots that hold them).

    A row without a type's level (no robot on it in that iteration) leaves a gap in its line.

    Builds a ``matplotlib.figure.Figure`` directly: no pyplot, so the caller's backend and
    figures are left alone.
    """
    from matplotlib.figure import Figure

    rows, _ = _read_metrics(metrics_path)
    if not rows:
        return
    x = np.asarray([r["env_steps"] for r in rows], np.float64)
    panels = [("reward/total", "mean reward per step"),
              ("episode/length", "mean episode length (steps)")]
    levels = [r.get("env/terrain_level", np.nan) for r in rows]
    if _changes(levels):
        panels.append(("env/terrain_level", "mean terrain level"))
    types = _types_logged(rows)
    by_type = np.asarray([[r.get(_LEVEL_BY_TYPE + t, np.nan) for t in types] for r in rows],
                         np.float64).reshape(len(rows), len(types))
    if len(types) > 1 and _changes(by_type):
        panels.append((_LEVEL_BY_TYPE, "mean terrain level by type"))
    heading = np.asarray([r.get("env/heading_error", np.nan) for r in rows], np.float64)
    if np.any(heading[np.isfinite(heading)] > 0):  # no warning where no row has one (a toy)
        panels.append(("env/heading_error", "mean heading error (deg)"))
    fig = Figure(figsize=(4.5 * len(panels), 3.2), layout="constrained")
    axes = fig.subplots(1, len(panels))
    for ax, (key, label) in zip(axes, panels, strict=True):
        if key == _LEVEL_BY_TYPE:
            for i, name in enumerate(types):
                ax.plot(x, by_type[:, i], label=name)
            ax.legend(fontsize="small", ncol=2 if len(types) > 5 else 1)
        else:
            scale = np.rad2deg(1.0) if key == "env/heading_error" else 1.0
            ax.plot(x, [r.get(key, np.nan) * scale for r in rows])
        ax.set_ylabel(label)
        ax.set_xlabel("environment steps")
        ax.grid(alpha=0.3)
    fig.savefig(out, dpi=100)


def _host_metrics(metrics: dict) -> dict[str, float]:
    """The iteration's replicated scalar metrics as floats, in one device-to-host transfer (in
    a multi-host run, from this process's own copies)."""
    local = {k: v if v.is_fully_addressable else v.addressable_data(0)
             for k, v in metrics.items()}
    host = {k: float(v) for k, v in jax.device_get(local).items()}  # one transfer for all
    if host.get("episode/count", 0.0) == 0.0:  # no episode ended: no return to report
        for k in ("episode/return", "episode/length"):
            host.pop(k, None)
    # a terrain type without robots or resets this iteration: no level or share to report
    return {k: v for k, v in host.items()
            if not (math.isnan(v) and k.startswith(_UNDEFINED_WHEN_EMPTY))}


def _say(lead: bool, text: str) -> None:
    if lead:
        print(text, flush=True)


def _summary(config, history, done, n_run, compile_s, sps, saved, run_dir) -> str:
    first = history[0]["reward/total"] if history else float("nan")
    last = history[-1]["reward/total"] if history else float("nan")
    return (
        f"done {done}/{config.iterations} iterations ({n_run} in this call, "
        f"{n_run * config.steps_per_iteration:,} env steps); compile {compile_s:.1f} s; "
        f"{sps:,.0f} env steps/s excluding compile; reward/step {first:.4f} -> {last:.4f}; "
        f"last checkpoint {saved}; run dir {run_dir}"
    )


class _Progress:
    """A tqdm bar (``bar``), or else (on process 0, ``lead``) a line every ``log_every``
    iterations: reward per step, mean terrain level (and the lowest terrain type's, where the
    run logs them), environment steps per second."""

    def __init__(self, config, start: int, bar: bool, lead: bool):
        self.config, self.start, self.lead = config, start, lead
        self.bar = None
        if bar:
            from tqdm import tqdm

            self.bar = tqdm(total=config.iterations, initial=start, unit="it",
                            dynamic_ncols=True)

    def update(self, it: int, done: int, dt: float, host: dict[str, float]) -> None:
        config = self.config
        if (it - self.start) % config.log_every == 0 or done == config.iterations:
            sps = config.steps_per_iteration / dt
            if self.bar is not None:
                self.bar.set_postfix({"steps/s": f"{sps:,.0f}",
                                      "reward": f"{host['reward/total']:.4f}"})
            elif self.lead:
                print(f"it {it}: reward/step {host['reward/total']:.4f}  "
                      f"level {host.get('env/terrain_level', float('nan')):.2f}"
                      f"{_lowest_type(host)}  {sps:,.0f} steps/s", flush=True)
        if self.bar is not None:
            self.bar.update(1)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


def _lowest_type(host: dict[str, float]) -> str:
    """`` (lowest <type> <level>)`` for the progress line, or ``""`` with fewer than two types."""
    by_type = {k[len(_LEVEL_BY_TYPE):]: v for k, v in host.items() if k.startswith(_LEVEL_BY_TYPE)}
    if len(by_type) < 2:
        return ""
    name = min(by_type, key=by_type.get)
    return f" (lowest {name} {by_type[name]:.2f})"
