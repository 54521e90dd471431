"""Learning curves of several runs side by side, and how far apart they end (``gpu.sh curve``).

Reads each run's ``metrics.jsonl`` (a run directory or the file itself, as ``LABEL=PATH``) and
draws, against environment steps, the mean reward per step, the mean terrain level, the mean
level of each terrain type where the runs log it (``env/terrain_level/<type>``) and the
environment steps per second. Prints a table of the last ``--window`` iterations' means per run.

Usage::

    python bench/plot_curves.py float32=runs/curve-f32 fast=runs/curve-fast \\
        --out docs/results/update_curves.png
    python bench/plot_curves.py --csv docs/results/update_curves_h200.csv \\
        --out docs/results/update_curves_h200.png      # the committed table of both runs

``--csv`` reads a table with ``iteration``, ``env_steps`` and ``LABEL:KEY`` columns (one run per
label) instead; it has no wall times, so no steps-per-second panel.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np


def read(path: str) -> list[dict]:
    """The rows of a run's ``metrics.jsonl`` (``path``: the run directory or the file)."""
    p = Path(path)
    p = p / "metrics.jsonl" if p.is_dir() else p
    rows = []
    for line in p.read_text().splitlines():
        try:
            rows.append(json.loads(line))
        except json.JSONDecodeError:
            continue
    return [r for r in rows if "env_steps" in r]


def read_csv(path: str) -> dict[str, list[dict]]:
    """The runs of a ``LABEL:KEY`` table, by label."""
    import csv

    runs: dict[str, list[dict]] = {}
    with open(path, newline="") as f:
        for row in csv.DictReader(f):
            base = {"iteration": int(row["iteration"]), "env_steps": float(row["env_steps"])}
            for col, value in row.items():
                label, sep, key = col.partition(":")
                if sep:
                    runs.setdefault(label, {})
                    runs[label].setdefault(base["iteration"], dict(base))[key] = float(value)
    return {label: [rows[i] for i in sorted(rows)] for label, rows in runs.items()}


def steps_per_s(rows: list[dict]) -> np.ndarray:
    """Environment steps per second of each row's iteration (``time_s`` is the iteration's wall
    time; the first row of a call holds the compile: NaN where the step count does not grow)."""
    x = np.asarray([r["env_steps"] for r in rows], float)
    t = np.asarray([r.get("time_s", np.nan) for r in rows], float)
    out = np.full(len(rows), np.nan)
    out[1:] = np.diff(x) / np.maximum(t[1:], 1e-9)
    return np.where(out > 0, out, np.nan)


def summary(rows: list[dict], window: int) -> dict[str, float]:
    """Means over the last ``window`` rows: reward per step, terrain level, per-type levels,
    env steps per second (median)."""
    tail = rows[-window:]
    out = {"iterations": float(rows[-1]["iteration"] + 1) if rows else 0.0}
    keys = {"reward/total", "env/terrain_level"}
    keys |= {k for r in tail for k in r if k.startswith("env/terrain_level/")}
    for k in sorted(keys):
        vals = [r[k] for r in tail if isinstance(r.get(k), (int, float))]
        out[k] = float(np.nanmean(vals)) if vals else float("nan")
    sps = steps_per_s(rows)[-window:]
    out["env_steps_per_s"] = float(np.nanmedian(sps)) if np.isfinite(sps).any() else float("nan")
    return out


def plot(runs: dict[str, list[dict]], out: Path) -> None:
    from matplotlib.figure import Figure

    types = sorted({k.split("/", 2)[2] for rows in runs.values() for r in rows for k in r
                    if k.startswith("env/terrain_level/")})
    panels = [("reward/total", "mean reward per step"), ("env/terrain_level", "mean terrain level")]
    panels += [(f"env/terrain_level/{t}", f"level: {t}") for t in types]
    if any("time_s" in r for rows in runs.values() for r in rows):
        panels.append(("sps", "env steps / s"))
    cols = min(4, len(panels))
    rows_n = -(-len(panels) // cols)
    fig = Figure(figsize=(4.2 * cols, 3.0 * rows_n), layout="constrained")
    axes = np.atleast_1d(fig.subplots(rows_n, cols)).ravel()
    for ax, (key, label) in zip(axes, panels, strict=False):
        for name, rows in runs.items():
            x = np.asarray([r["env_steps"] for r in rows], float)
            y = steps_per_s(rows) if key == "sps" else np.asarray(
                [r.get(key, np.nan) for r in rows], float)
            ax.plot(x, y, label=name)
        ax.set_title(label, fontsize=9)
        ax.set_xlabel("environment steps")
        ax.grid(alpha=0.3)
    axes[0].legend()
    for ax in axes[len(panels):]:
        ax.set_visible(False)
    fig.savefig(out, dpi=100)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("runs", nargs="*", help="LABEL=PATH (a run directory or metrics.jsonl)")
    p.add_argument("--csv", default=None, help="a LABEL:KEY table instead of runs")
    p.add_argument("--out", type=Path, default=None, help="the figure (PNG)")
    p.add_argument("--window", type=int, default=20, help="iterations averaged at the end")
    a = p.parse_args(argv)
    runs = read_csv(a.csv) if a.csv else {}
    if not runs and not a.runs:
        p.error("give LABEL=PATH runs or --csv TABLE")
    for spec in a.runs:
        label, sep, path = spec.partition("=")
        if not sep:
            p.error(f"argument runs: expected LABEL=PATH; got {spec!r}")
        runs[label] = read(path)
    for label, rows in runs.items():
        s = summary(rows, a.window)
        print(f"{label:10s} " + "  ".join(f"{k} {v:.4g}" for k, v in s.items()))
    if a.out:
        plot(runs, a.out)
        print(f"wrote {a.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
