"""What the host loop writes and says: ``metrics.jsonl`` and TensorBoard (process 0 only), the
learning curve, the iteration's metrics on the host, the progress bar or lines, the summary."""

from __future__ import annotations

import json
import math
from pathlib import Path

import jax
import numpy as np

__all__: list[str] = []


class _Logger:
    """metrics.jsonl + TensorBoard, written by process 0 only."""

    def __init__(self, run_dir: Path, start: int, enabled: bool):
        self.enabled = enabled
        self.path = run_dir / "metrics.jsonl"
        self.tb = None
        if not enabled:
            return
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
        from tensorboardX import SummaryWriter

        self.tb = SummaryWriter(str(run_dir / "tb"))

    def write(self, record: dict) -> None:
        if not self.enabled:
            return
        with self.path.open("a") as f:
            f.write(json.dumps(record) + "\n")
        step = record["env_steps"]
        for k, v in record.items():
            if k not in ("iteration", "env_steps") and isinstance(v, float) and math.isfinite(v):
                self.tb.add_scalar(k, v, step)

    def close(self) -> None:
        if self.tb is not None:
            self.tb.flush()
            self.tb.close()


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


def _plot_learning_curve(metrics_path: Path, out: Path) -> None:
    """``learning_curve.png`` vs env steps: mean reward per step, mean length of the episodes that
    ended (steps), the mean terrain level where it changes (a one-level terrain has none), and
    with heading commands the mean heading error (degrees; about 90 for robots that ignore
    their target headings, 0 for robots that hold them).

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
    if np.nanmax(levels, initial=0.0) != np.nanmin(levels, initial=0.0):
        panels.append(("env/terrain_level", "mean terrain level"))
    if np.nanmax([r.get("env/heading_error", np.nan) for r in rows], initial=0.0) > 0:
        panels.append(("env/heading_error", "mean heading error (deg)"))
    fig = Figure(figsize=(4.5 * len(panels), 3.2), layout="constrained")
    axes = fig.subplots(1, len(panels))
    for ax, (key, label) in zip(axes, panels, strict=True):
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
    return host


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
    iterations: reward per step, mean terrain level, environment steps per second."""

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
                      f"level {host.get('env/terrain_level', float('nan')):.2f}  "
                      f"{sps:,.0f} steps/s", flush=True)
        if self.bar is not None:
            self.bar.update(1)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()
