"""Reports of the result rows: the CSV, the paper's tables in Markdown, the success figure."""

from __future__ import annotations

import csv
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from jaxloco import terrain as terrain_lib

__all__ = [
    "CSV_COLUMNS",
    "write_csv",
    "read_csv",
    "PAPER_OVERALL",
    "markdown_tables",
    "plot_results",
]


CSV_COLUMNS = ("protocol", "method", "terrain", "level", "velocity", "success", "survival",
               "tracking_error", "power", "n")
"""Columns of the results CSV; success and survival are fractions in [0, 1]."""


def write_csv(rows: Sequence[dict], path: str | Path) -> None:
    """Write rows with the :data:`CSV_COLUMNS` header.

    Args:
      rows: dicts with (at least) the :data:`CSV_COLUMNS` keys, e.g. from :func:`summarize`.
      path: the CSV file to write (overwritten).
    """
    with Path(path).open("w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=CSV_COLUMNS)
        writer.writeheader()
        for r in rows:
            writer.writerow({k: r[k] for k in CSV_COLUMNS})


def read_csv(path: str | Path) -> list[dict]:
    """Read rows written by :func:`write_csv` (numbers as numbers).

    Args:
      path: the CSV file.

    Returns:
      One dict per row, keys :data:`CSV_COLUMNS`; ``level`` and ``n`` int, metrics float.
    """
    with Path(path).open(newline="") as f:
        rows = list(csv.DictReader(f))
    for r in rows:
        r["level"], r["n"] = int(r["level"]), int(r["n"])
        for k in ("velocity", "success", "survival", "tracking_error", "power"):
            r[k] = float(r[k])
    return rows


def _methods(rows) -> list[str]:
    return list(dict.fromkeys(r["method"] for r in rows))


def _mean(rows, key) -> float:
    return float(np.mean([r[key] for r in rows])) if rows else float("nan")


def _table(header: list[str], body: list[list[str]]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    lines += ["| " + " | ".join(row) + " |" for row in body]
    return "\n".join(lines)


PAPER_OVERALL: dict[str, tuple[float, float, float, float]] = {
    "MLP": (58.7, 62.1, 0.268, 69.3),
    "CNN": (69.8, 70.8, 0.249, 60.2),
    "Transformer": (56.8, 57.0, 0.229, 78.7),
    "Attention": (64.2, 68.7, 0.243, 60.2),
    "Ours": (77.0, 78.5, 0.169, 58.5),
}
"""The paper's Table "overall performance" (Isaac Gym, all 15 terrains x levels 0-9, 1000
robots each): success %, survival %, tracking error m/s, power W per method."""


def markdown_tables(rows: Sequence[dict], paper_reference: bool = False) -> str:
    """The paper's tables as Markdown: overall performance, success per terrain, stones by
    level, stones by velocity (rows = methods).

    Overall values are means over all (terrain, level) rows of the ``"terrain"`` protocol (the
    paper's "average success rates of all terrains and all difficulties"). A method evaluated on
    fewer terrains than the widest one (e.g. ``<method>-random-heading``, the six training
    terrains) is not put beside the others in that table: it gets its own, which says over how
    many terrains its means are. A cell a method has no rows for reads ``-``, and the stones
    tables leave out methods without stones (or sweep) rows.

    Args:
      rows: result rows (:data:`CSV_COLUMNS`), any number of methods.
      paper_reference: add the paper's own figures (:data:`PAPER_OVERALL`, rows "paper: ...")
        under the overall table, for comparison (they are over all 15 terrains).

    Returns:
      The Markdown text (success and survival in %, tracking error m/s, power W); sections
      without data are left out.
    """
    methods = _methods(rows)
    terr = [r for r in rows if r["protocol"] == "terrain"]
    sweep = [r for r in rows if r["protocol"] == "velocity"]
    covered = {m: len({r["terrain"] for r in terr if r["method"] == m}) for m in methods}
    widest = max(covered.values(), default=0)

    def overall(m):
        mr = [r for r in terr if r["method"] == m]
        return [m, f"{100 * _mean(mr, 'success'):.1f}", f"{100 * _mean(mr, 'survival'):.1f}",
                f"{_mean(mr, 'tracking_error'):.3f}", f"{_mean(mr, 'power'):.1f}"]

    columns = ["Method", "Success rate [%] ↑", "Survival rate [%] ↑", "Tracking error [m/s] ↓",
               "Power [W] ↓"]
    out = ["## Overall performance", ""]
    body = [overall(m) for m in methods if covered[m] == widest]
    if paper_reference:
        body += [[f"paper: {m}", f"{a:.1f}", f"{b:.1f}", f"{c:.3f}", f"{d:.1f}"]
                 for m, (a, b, c, d) in PAPER_OVERALL.items()]
    out.append(_table(columns, body))
    narrower = [m for m in methods if 0 < covered[m] < widest]
    if narrower:
        out += ["", "## Evaluated on fewer terrains (means over the terrains each ran; not "
                "comparable with the overall table)", ""]
        out.append(_table(columns[:1] + ["Terrains"] + columns[1:],
                          [[m, str(covered[m])] + overall(m)[1:] for m in narrower]))

    def cell(sel):
        return f"{100 * _mean(sel, 'success'):.1f}" if sel else "-"

    terrains = list(dict.fromkeys(r["terrain"] for r in terr))
    if terrains:
        out += ["", "## Success rate per terrain [%] (mean over levels; * out of domain)", ""]
        header = ["Method"] + [t + ("*" if t in terrain_lib.OOD_TYPES else "") for t in terrains]
        body = [[m] + [cell([r for r in terr if r["method"] == m and r["terrain"] == t])
                       for t in terrains] for m in methods]
        out.append(_table(header, body))
    stones = [r for r in terr if r["terrain"] == "stones"]
    if stones:
        levels = sorted({r["level"] for r in stones})
        out += ["", "## Stones: success rate by level [%]", ""]
        body = [[m] + [cell([r for r in stones if r["method"] == m and r["level"] == lv])
                       for lv in levels] for m in _methods(stones)]
        out.append(_table(["Method"] + [str(lv) for lv in levels], body))
    if sweep:
        vels = sorted({r["velocity"] for r in sweep})
        out += ["", f"## {sweep[0]['terrain'].capitalize()}: success rate by commanded velocity "
                "[%] (mean over levels; success = distance > half the commanded)", ""]
        body = [[m] + [cell([r for r in sweep if r["method"] == m and r["velocity"] == v])
                       for v in vels] for m in _methods(sweep)]
        out.append(_table(["Method"] + [f"{v:g} m/s" for v in vels], body))
    return "\n".join(out) + "\n"


def plot_results(rows: Sequence[dict], path: str | Path) -> None:
    """The paper's success figure as one PNG: (a) success per terrain (bars per method),
    (b) stones success by level, (c) stones success by commanded velocity.

    Builds a ``matplotlib.figure.Figure`` directly, so the caller's pyplot backend and state
    are left alone.

    Args:
      rows: result rows (:data:`CSV_COLUMNS`), any number of methods.
      path: the image file to write.
    """
    import matplotlib.ticker
    from matplotlib.figure import Figure

    methods = _methods(rows)
    terr = [r for r in rows if r["protocol"] == "terrain"]
    sweep = [r for r in rows if r["protocol"] == "velocity"]
    terrains = list(dict.fromkeys(r["terrain"] for r in terr))
    fig = Figure(figsize=(15, 3.8), layout="constrained")
    axes = fig.subplots(1, 3, gridspec_kw={"width_ratios": [2.2, 1, 1]})
    width = 0.8 / max(len(methods), 1)
    for i, m in enumerate(methods):
        vals = [100 * _mean([r for r in terr if r["method"] == m and r["terrain"] == t],
                            "success") for t in terrains]
        axes[0].bar(np.arange(len(terrains)) + (i - (len(methods) - 1) / 2) * width, vals,
                    width, label=m)
    for j, t in enumerate(terrains):
        if t in terrain_lib.OOD_TYPES:
            axes[0].axvspan(j - 0.5, j + 0.5, color="0.9", zorder=0)
    axes[0].set_xticks(range(len(terrains)), terrains, rotation=45, ha="right")
    axes[0].set_title("(a) success per terrain (grey: out of domain)")
    for m in methods:
        st = sorted((r["level"], r["success"]) for r in terr
                    if r["method"] == m and r["terrain"] == "stones")
        if st:
            axes[1].plot([a for a, _ in st], [100 * b for _, b in st], "o-", label=m)
        sw = [r for r in sweep if r["method"] == m]
        vels = sorted({r["velocity"] for r in sw})
        if vels:
            axes[2].plot(vels, [100 * _mean([r for r in sw if r["velocity"] == v], "success")
                                for v in vels], "o-", label=m)
    axes[1].xaxis.set_major_locator(matplotlib.ticker.MaxNLocator(integer=True))
    axes[1].set_xlabel("stones difficulty level")
    axes[1].set_title("(b) stones, by level")
    axes[2].set_xlabel("commanded velocity (m/s)")
    axes[2].set_title("(c) stones, by velocity")
    for ax in axes:
        ax.set_ylabel("success rate (%)")
        ax.set_ylim(0, 100)
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8)
    fig.savefig(path, dpi=110)
