"""The figures the documents quote are the committed CSVs' own: each table row of README.md,
RESULTS.md and policies/README.md that quotes an evaluation is recomputed here from the CSV it
names, with the library's report (``jaxloco.evaluation.markdown_tables``, the function behind
``examples/evaluate.py`` and ``bench/protocol.py report``), and compared cell by cell as printed.
A row is found by the first cell of its table's header and its own first cells, so rewording the
prose around a table changes nothing, and a changed CSV or a mistyped figure fails.

Also the size of the paper's protocol that the documents state: the robot walks
:func:`jaxloco.evaluation.make_tasks` makes for the default :class:`EvalConfig`.
"""

from __future__ import annotations

import re
from collections.abc import Callable, Sequence
from pathlib import Path

import pytest

from jaxloco import evaluation as ev
from jaxloco import terrain

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "docs" / "results"
PFA = "protocol/paper-footmap-attention-1678"  # the paper's full protocol, one H100, 5 cm terrain
PFA2 = "protocol/paper-footmap-attention-2848"  # retrained on the 2 cm terrain; 12 of 15 terrains
HM = "protocol/heading-mlp-426"


# --------------------------------------------------------------------------------------------
# The rows: sources, selections and the library's figures
# --------------------------------------------------------------------------------------------

def rows_of(source: str) -> list[dict]:
    """The rows of a results CSV, or of every part CSV of a protocol folder (as
    ``bench/protocol.py report`` reads them)."""
    path = RESULTS / source
    if path.is_dir():
        parts = sorted(p for p in path.glob("*.csv") if p.name != "results.csv")
        assert parts, f"{source}: no part CSVs"
        return [r for p in parts for r in ev.read_csv(p)]
    return ev.read_csv(path)


def ahead(rows):
    """The terrain protocol facing ahead (the paper's)."""
    return [r for r in rows if r["protocol"] == "terrain"
            and not r["method"].endswith("random-heading")]


def random_heading(rows):
    """The six training terrains at random spawn headings (rows ``<method>-random-heading``)."""
    return [r for r in rows if r["protocol"] == "terrain"
            and r["method"].endswith("random-heading")]


def training(rows):
    return [r for r in rows if r["terrain"] in terrain.TRAINING_TYPES]


def ood(rows):
    return [r for r in rows if r["terrain"] in terrain.OOD_TYPES]


def levels(*keep: int) -> Callable[[list[dict]], list[dict]]:
    return lambda rows: [r for r in rows if r["level"] in keep]


def method(name: str) -> Callable[[list[dict]], list[dict]]:
    return lambda rows: [r for r in rows if r["method"] == name]


def select(source: str, *filters) -> list[dict]:
    rows = rows_of(source)
    for f in filters:
        rows = f(rows)
    assert rows, f"{source}: nothing selected"
    assert len({r["method"] for r in rows}) == 1, f"{source}: several methods selected"
    return rows


def _tables(markdown: str) -> dict[str, list[list[str]]]:
    """The library's Markdown tables by their section title: header row, then body rows."""
    out, title = {}, None
    for line in markdown.splitlines():
        if line.startswith("## "):
            title = line[3:].split(" [")[0].split(":")[0].strip()
        elif line.startswith("|") and not line.startswith("|---"):
            out.setdefault(title, []).append(_cells(line))
    return out


def overall(rows) -> list[str]:
    """Success %, survival %, tracking error m/s and power W as the library prints them."""
    body = _tables(ev.markdown_tables(rows))["Overall performance"]
    assert len(body) == 2, body
    return body[1][1:]


def per_terrain(rows) -> dict[str, str]:
    """Success % per terrain (mean over levels) as the library prints it."""
    header, row = _tables(ev.markdown_tables(rows))["Success rate per terrain"]
    return dict(zip((h.rstrip("*") for h in header[1:]), row[1:], strict=True))


def by_level(rows, name: str) -> dict[str, str]:
    """Success % of one terrain per level, printed as the library prints percentages."""
    return {str(r["level"]): f"{100 * r['success']:.1f}"
            for r in sorted(rows, key=lambda r: r["level"]) if r["terrain"] == name}


# --------------------------------------------------------------------------------------------
# The documents' tables
# --------------------------------------------------------------------------------------------

def _cells(line: str) -> list[str]:
    cells = [c.strip().replace("**", "") for c in line.strip().strip("|").split("|")]
    return [re.sub(r"\[([^\]]*)\]\([^)]*\)", r"\1", c) for c in cells]  # a link keeps its text


def doc_tables(path: Path, header_first: str) -> list[list[list[str]]]:
    """Every table of a Markdown file whose header's first cell is ``header_first``."""
    found, table = [], None
    for line in path.read_text().splitlines() + [""]:
        if line.startswith("|"):
            if table is None:
                table = [_cells(line)]
            elif not line.startswith("|---"):
                table.append(_cells(line))
        elif table is not None:
            if table[0][0] == header_first:
                found.append(table)
            table = None
    assert found, f"{path.name}: no table whose header starts with {header_first!r}"
    return found


def doc_row(path: Path, header_first: str, *first: str,
            where: dict[str, str] | None = None) -> dict[str, str]:
    """The one row whose leading cells are ``first`` (and whose columns named in ``where`` hold
    those values), as ``{header cell: cell}``."""
    hits = [dict(zip(t[0], row, strict=True)) for t in doc_tables(path, header_first)
            for row in t[1:] if tuple(row[:len(first)]) == first]
    hits = [h for h in hits if all(h.get(k) == v for k, v in (where or {}).items())]
    assert len(hits) == 1, f"{path.name}: {len(hits)} rows {first} under {header_first!r}"
    return hits[0]


METRICS = ("success %", "survival %", "tracking error m/s", "power W")


def assert_overall(row: dict[str, str], rows, columns: Sequence[str] = METRICS) -> None:
    assert [row[c] for c in columns] == overall(rows)


def assert_terrains(row: dict[str, str], rows) -> None:
    want = per_terrain(rows)
    shown = {k: v for k, v in row.items() if k in want and v != ""}
    assert shown and shown == {k: want[k] for k in shown}


README = ROOT / "README.md"
RESULTS_MD = ROOT / "RESULTS.md"
POLICIES = ROOT / "policies" / "README.md"


@pytest.mark.parametrize("path", [README, RESULTS_MD], ids=["README", "RESULTS"])
def test_the_papers_rows_are_the_papers(path):
    names = {"Ours": "Ours (footmap + attention)"}
    for name, figures in ev.PAPER_OVERALL.items():
        row = doc_row(path, "method", f"paper: {names.get(name, name)}")
        assert [row[c] for c in METRICS] == [f"{figures[0]:.1f}", f"{figures[1]:.1f}",
                                             f"{figures[2]:.3f}", f"{figures[3]:.1f}"], name


def _of_15(rows) -> str:
    """What a cell adds to an overall figure of fewer than the protocol's 15 terrains."""
    n, every = len({r["terrain"] for r in rows}), len(terrain.TRAINING_TYPES + terrain.OOD_TYPES)
    return "" if n == every else f" ({n} of {every} terrains)"


def test_results_retrained_tables():
    """The 2,848-iteration state's tables (12 of the 15 terrains), beside the 1,678-iteration
    state's cells of the same terrains."""
    header = "paper-footmap-attention @2,848"
    new = select(PFA2, ahead)
    kept = {r["terrain"] for r in new}
    old = [r for r in select(PFA, ahead) if r["terrain"] in kept]
    for first, rows in [
        ("12 of the 15 terrains", new),
        ("six training terrains", select(PFA2, ahead, training)),
        ("six out-of-domain terrains (beams, circles, gaps, pallets, pits, small stones)",
         select(PFA2, ahead, ood)),
        ("@1,678 on the 5 cm terrain, the same 12 terrains", old),
        ("@1,678 on the 5 cm terrain, the same six out-of-domain terrains", ood(old)),
    ]:
        assert_overall(doc_row(RESULTS_MD, header, first), rows)
    header = "state and terrain, success % (mean over levels 0-9)"
    for first, rows in [("@1,678, 5 cm terrain", old), ("@2,848, 2 cm terrain", new)]:
        row = doc_row(RESULTS_MD, header, first)
        assert len(row) == 13 and row == {header: first, **per_terrain(rows)}
    header = "@2,848, success % by level, 1000 robots"
    for name in ("stones", "gaps", "pits", "stairs_up"):
        row = doc_row(RESULTS_MD, header, name)
        assert {k: v for k, v in row.items() if k.isdigit()} == by_level(new, name), name


def test_readme_headline_is_the_full_protocol():
    for first, rows in [
        ("jaxloco: the paper's method (`paper-footmap-attention`), 2,848 iterations, 2 cm terrain",
         select(PFA2, ahead)),
        ("jaxloco: the paper's method, 1,678 iterations, 5 cm terrain", select(PFA, ahead)),
        ("jaxloco: MLP baseline, heading-tied (`heading-mlp`), 426 iterations", select(HM, ahead)),
        ("jaxloco: the paper's method @2,848, six training terrains",
         select(PFA2, ahead, training)),
        ("jaxloco: the paper's method @1,678, six training terrains",
         select(PFA, ahead, training)),
        ("jaxloco: MLP baseline, six training terrains", select(HM, ahead, training)),
    ]:
        assert_overall(doc_row(README, "method", first), rows)


def test_results_full_protocol_tables():
    header = "paper-footmap-attention @1,678"
    for first, rows in [
        ("all 15 terrains (the paper's overall)", select(PFA, ahead)),
        ("six training terrains", select(PFA, ahead, training)),
        ("nine out-of-domain terrains", select(PFA, ahead, ood)),
        ("six training terrains, random spawn headings", select(PFA, random_heading)),
    ]:
        assert_overall(doc_row(RESULTS_MD, header, first), rows)
    header = "success % per terrain, mean over levels 0-9"
    assert_terrains(doc_row(RESULTS_MD, header, "facing ahead (the protocol)"),
                    select(PFA, ahead, training))
    assert_terrains(doc_row(RESULTS_MD, header, "random spawn headings"),
                    select(PFA, random_heading))
    header = "success % by level, 1000 robots"
    for first, rows, name in [("stairs_up, facing ahead", select(PFA, ahead), "stairs_up"),
                              ("stairs_up, random spawn headings", select(PFA, random_heading),
                               "stairs_up"),
                              ("stones, facing ahead", select(PFA, ahead), "stones")]:
        row = doc_row(RESULTS_MD, header, first)
        assert {k: v for k, v in row.items() if k.isdigit()} == by_level(rows, name), first
    header = "heading-mlp @426, 1000 robots per level"
    for first, rows in [
        ("all 15 terrains (the paper's overall)", select(HM, ahead)),
        ("six training terrains", select(HM, ahead, training)),
        ("nine out-of-domain terrains", select(HM, ahead, ood)),
        ("five training terrains (no stones), random spawn headings", select(HM, random_heading)),
    ]:
        row = doc_row(RESULTS_MD, header, first)
        assert_overall(row, rows)
        if row["smooth"]:
            assert_terrains(row, rows)


def test_results_reduced_evaluations():
    ours, mlp = method("ours"), method("mlp")
    training_cells = [  # the training-progress table of the paper's method
        ("111", select("paper_heading_held_cpu.csv", ours, levels(0, 3, 6, 9))),
        ("1,274", select("paper_footmap_attention_1274_training_h100.csv")),
        ("1,678 (5 cm terrain)", select("paper_footmap_attention_1678_training_cpu.csv")),
    ]
    for first, rows in training_cells:
        row = doc_row(RESULTS_MD, "iterations", first)
        assert_overall(row, rows)
        assert_terrains(row, rows)
    header = "20 robots per level, levels 0-9 (2-core CPU)"
    hm_cpu = "heading_mlp426_all_terrains_cpu.csv"
    for first, rows in [
        ("heading-mlp, six training terrains", select(hm_cpu, ahead, training)),
        ("heading-mlp, nine out-of-domain terrains", select(hm_cpu, ahead, ood)),
        ("heading-mlp, all 15 terrains", select(hm_cpu, ahead)),
        ("heading-mlp, six training terrains, random spawn headings",
         select("heading_mlp426_random_heading_cpu.csv")),
        ("paper-mlp, six training terrains", select("paper_heading_held_cpu.csv", mlp)),
    ]:
        row = doc_row(RESULTS_MD, header, first)
        assert_overall(row, rows)
        if row["smooth"]:
            assert_terrains(row, rows)


def test_results_comparison_and_policy_tables():
    at_0369 = levels(0, 3, 6, 9)
    for first, rows in [
        (("ours: paper-footmap-attention @1,678 (5 cm terrain)", "all 15"), select(PFA, ahead)),
        (("ours: paper-footmap-attention @2,848 (committed, 2 cm terrain)", "12 of 15"),
         select(PFA2, ahead)),
        (("ours: paper-footmap-attention @2,848 (committed, 2 cm terrain)", "six training"),
         select(PFA2, ahead, training)),
        (("ours: heading-mlp @426", "all 15"), select(HM, ahead)),
        (("ours: paper-footmap-attention @1,678 (5 cm terrain)", "six training"),
         select(PFA, ahead, training)),
        (("ours: heading-mlp @426", "six training"), select(HM, ahead, training)),
        (("ours: paper-footmap-attention @1,274",),
         select("paper_footmap_attention_1274_training_h100.csv")),
        (("ours: paper-footmap-attention @1,678 (5 cm terrain; evaluated on the CPU)",),
         select("paper_footmap_attention_1678_training_cpu.csv")),
        (("ours: heading-mlp @426 (evaluated on the CPU)",),
         select("heading_mlp426_all_terrains_cpu.csv", ahead, training, at_0369)),
        (("ours: paper-mlp @111",), select("paper_heading_held_cpu.csv", method("mlp"), at_0369)),
    ]:
        assert_overall(doc_row(RESULTS_MD, "method", *first), rows)
    columns = ("success %, the paper's protocol", "success %, six training terrains")
    for path, header in [(RESULTS_MD, "policy"), (POLICIES, "folder")]:
        for name, source in [("paper-footmap-attention", PFA2), ("heading-mlp", HM)]:
            first = name if path == RESULTS_MD else f"`{name}`"
            row = doc_row(path, header, first)
            assert [row[c] for c in columns] == [
                overall(select(source, ahead))[0] + _of_15(select(source, ahead)),
                overall(select(source, ahead, training))[0]]


def test_the_flat_policy_table():
    for first, delay, name in [("1,250 iterations", "0 ms", "flat-mlp@1250"),
                               ("1,750 iterations", "0 ms", "flat-mlp@1750"),
                               ("2,370 iterations (committed)", "0 ms", "flat-mlp@2370"),
                               ("2,370 iterations (committed)", "20 ms", "flat-mlp@2370-20ms")]:
        row = doc_row(RESULTS_MD, "checkpoint", first, where={"action delay": delay})
        assert_overall(row, select("flat_results.csv", method(name)))


def test_the_protocols_size_is_what_the_documents_say():
    walks = len(ev.make_tasks(ev.EvalConfig()).groups) * ev.EvalConfig().num_robots
    assert walks == 240_000  # 15 x 10 x 1000 + the sweep's 9 other speeds x 10 x 1000
    said = f"{walks:,} robot walks"
    for path in (README, ROOT / "docs" / "reproduce.md",
                 ROOT / "notebooks" / "05_committed_policy.ipynb"):
        text = " ".join(path.read_text().split())
        assert said in text.replace('\\n", "', " "), path.name
        assert "250,000" not in text, path.name
