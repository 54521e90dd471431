"""The documents point at things that exist: every relative link in the Markdown files and the
notebooks resolves inside the repository (with its ``#anchor``, where it names a heading), no link
leaves the repository, and every ``examples/*.py`` flag that README.md, RESULTS.md and docs/ show
is in that script's ``--help``.
"""

from __future__ import annotations

import functools
import json
import os
import re
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SKIP_TOP = {"runs", "results", "exported", "build", "dist"}  # what the scripts write, at the top
LINK = re.compile(r"!?\[(?:[^\]\[]|\[[^\]]*\])*\]\(\s*<?([^)\s>]+)>?(?:\s+\"[^\"]*\")?\s*\)")
FENCE = re.compile(r"^(```|~~~).*?^\1[^\n]*$", re.M | re.S)
INLINE_CODE = re.compile(r"`(?:[^`\n]|\n(?!\s*\n))+`")  # may wrap, within one paragraph
HEADING = re.compile(r"^#{1,6}\s+(.+?)\s*#*\s*$", re.M)
SCRIPT = re.compile(r"examples/(\w+)\.py\b")
FLAG = re.compile(r"(?<![\w-])--[a-z][a-z0-9.-]*")
PLACEHOLDER = re.compile(r"--[a-z](\.[a-z])+")  # "--a.b value": any config field, by its name


def _tracked(pattern: str) -> list[Path]:
    """Files under ROOT matching ``pattern``, outside generated and hidden directories."""
    out = []
    for p in sorted(ROOT.rglob(pattern)):
        parts = p.relative_to(ROOT).parts[:-1]
        if parts and parts[0] in SKIP_TOP:
            continue
        if not any(d.startswith(".") or d.endswith(".egg-info") or d == "node_modules"
                   for d in parts):
            out.append(p)
    return out


MARKDOWN = _tracked("*.md")
NOTEBOOKS = _tracked("*.ipynb")


def markdown_text(path: Path) -> str:
    """A Markdown file's text, or a notebook's markdown cells joined."""
    if path.suffix == ".ipynb":
        cells = json.loads(path.read_text())["cells"]
        return "\n\n".join("".join(c["source"]) for c in cells if c["cell_type"] == "markdown")
    return path.read_text()


def prose(text: str) -> str:
    """``text`` without fenced code blocks and inline code (links there are not links)."""
    return INLINE_CODE.sub("", FENCE.sub("", text))


def slug(heading: str) -> str:
    """GitHub's anchor for a heading: lower case, punctuation dropped, spaces to hyphens."""
    text = re.sub(r"\[([^\]]*)\]\([^)]*\)", r"\1", heading)  # a link keeps its text
    return re.sub(r"[^\w\- ]", "", text.strip().lower()).replace(" ", "-")


@functools.cache
def anchors(path: Path) -> frozenset[str]:
    """The anchors of a Markdown file's headings (repeats get ``-1``, ``-2``, as GitHub's)."""
    seen: dict[str, int] = {}
    out = set()
    for heading in HEADING.findall(FENCE.sub("", markdown_text(path))):
        s = slug(heading)
        n = seen.get(s, 0)
        out.add(s if n == 0 else f"{s}-{n}")
        seen[s] = n + 1
    return frozenset(out)


def link_problems(path: Path) -> list[str]:
    """What is wrong with each link of one document, as ``"target: why"`` lines."""
    problems = []
    for target in LINK.findall(prose(markdown_text(path))):
        if re.match(r"[a-z][a-z0-9+.-]*:", target, re.I) or target.startswith("//"):
            problems.append(f"{target}: leaves the repository (link to a file in it instead)")
            continue
        where, _, anchor = target.partition("#")
        dest = (path.parent / where).resolve() if where else path
        if not dest.is_relative_to(ROOT):
            problems.append(f"{target}: outside the repository")
        elif not dest.exists():
            problems.append(f"{target}: no such file or directory")
        elif anchor and dest.suffix in (".md", ".ipynb") and anchor not in anchors(dest):
            problems.append(f"{target}: no heading with the anchor #{anchor} in {dest.name}")
    return problems


def test_the_documents_are_found():
    names = {p.relative_to(ROOT).as_posix() for p in MARKDOWN + NOTEBOOKS}
    assert {"README.md", "RESULTS.md", "BENCHMARKS.md", "docs/reproduce.md",
            "bench/results/physics.md", "policies/README.md"} <= names
    assert len(NOTEBOOKS) >= 5


def test_slugs_are_githubs():
    assert slug("GPU: the paper preset (2026-12-21, NVIDIA H100 80GB HBM3)") == \
        "gpu-the-paper-preset-2026-12-21-nvidia-h100-80gb-hbm3"
    assert slug("The paper's method: `policies/paper-footmap-attention`") == \
        "the-papers-method-policiespaper-footmap-attention"


def test_link_problems_are_found(tmp_path, monkeypatch):
    """The checker itself: a broken file link, a broken anchor and an outside link are named."""
    monkeypatch.setattr(sys.modules[__name__], "ROOT", tmp_path)
    (tmp_path / "a.md").write_text("# Title here\n\n[ok](a.md#title-here) [gone](b.md) "
                                   "[anchor](a.md#nope) [out](../x.md) [web](https://x.org) "
                                   "`[code](not-checked.md)`\n")
    got = link_problems(tmp_path / "a.md")
    assert [g.split(":")[0] for g in got] == ["b.md", "a.md#nope", "../x.md", "https"]


@pytest.mark.parametrize("path", MARKDOWN + NOTEBOOKS,
                         ids=[p.relative_to(ROOT).as_posix() for p in MARKDOWN + NOTEBOOKS])
def test_every_link_resolves_inside_the_repository(path):
    assert not link_problems(path), "\n".join(link_problems(path))


# --------------------------------------------------------------------------------------------
# Flags of the example scripts
# --------------------------------------------------------------------------------------------

FLAG_DOCS = [ROOT / "README.md", ROOT / "RESULTS.md"] + [p for p in MARKDOWN
                                                         if p.is_relative_to(ROOT / "docs")]


def shown_commands(text: str) -> list[str]:
    """The command lines a document shows: fenced lines (``\\`` continuations joined) and inline
    code spans."""
    lines = []
    for block in FENCE.finditer(text):
        lines += block.group(0).replace("\\\n", " ").splitlines()[1:-1]
    spans = INLINE_CODE.findall(FENCE.sub("", text))
    lines += [" ".join(span.strip("`").split()) for span in spans]
    return lines


def script_flags(line: str) -> list[tuple[str | None, str]]:
    """``(script, flag)`` for each flag of a command line: the flags after ``examples/NAME.py``
    up to a comment or the next command belong to NAME; a code span that is nothing but flags
    (``--spawn-heading 180``) belongs to no script in particular (``None``)."""
    line = line.split(" #")[0]
    found = []
    hits = list(SCRIPT.finditer(line))
    for i, hit in enumerate(hits):
        end = hits[i + 1].start() if i + 1 < len(hits) else len(line)
        tail = re.split(r"&&|\|\||;|\|", line[hit.end():end])[0]
        found += [(hit.group(1), f) for f in FLAG.findall(tail)]
    if not hits and line.lstrip().startswith("--"):
        found += [(None, f) for f in FLAG.findall(line)]
    return found


@functools.cache
def help_flags() -> dict[str, frozenset[str]]:
    """Every ``examples/*.py``'s flags, from its ``--help`` (one subprocess per script)."""
    scripts = sorted((ROOT / "examples").glob("*.py"))
    env = {**os.environ, "JAX_PLATFORMS": "cpu"}

    def run(script: Path) -> tuple[str, frozenset[str]]:
        out = subprocess.run([sys.executable, str(script), "--help"], capture_output=True,
                             text=True, timeout=300, cwd=ROOT, env=env)
        assert out.returncode == 0, f"{script.name} --help failed:\n{out.stderr[-2000:]}"
        text = out.stdout
        if "--help-all" in text:  # train: the config fields are behind --help-all
            text += subprocess.run([sys.executable, str(script), "--help-all"], capture_output=True,
                                   text=True, timeout=300, cwd=ROOT, env=env, check=True).stdout
        return script.stem, frozenset(FLAG.findall(text))

    with ThreadPoolExecutor(max_workers=4) as pool:
        return dict(pool.map(run, scripts))


def test_script_flags_are_read_from_a_command_line():
    line = ("python examples/train.py --preset paper --set a=1 \\\n  --time-limit 60  # --not-this"
            .replace("\\\n", " "))
    assert script_flags(line) == [("train", "--preset"), ("train", "--set"),
                                  ("train", "--time-limit")]
    assert script_flags("examples/play.py x --headless && examples/evaluate.py --run y") == \
        [("play", "--headless"), ("evaluate", "--run")]
    assert script_flags("--spawn-heading 180") == [(None, "--spawn-heading")]
    assert script_flags("pip install -e .; tensorboard --logdir runs") == []


@pytest.mark.slow
@pytest.mark.parametrize("path", FLAG_DOCS, ids=[p.relative_to(ROOT).as_posix() for p in FLAG_DOCS])
def test_every_example_flag_shown_exists(path):
    flags = help_flags()
    known_anywhere = frozenset().union(*flags.values())
    shown = [sf for line in shown_commands(path.read_text()) for sf in script_flags(line)]
    wrong = sorted({f"examples/{s}.py {f}" if s else f"{f} (no script has it)" for s, f in shown
                    if not PLACEHOLDER.fullmatch(f)
                    and (f not in flags.get(s, frozenset()) if s else f not in known_anywhere)})
    assert not wrong, f"{path.name} shows flags the scripts' --help does not list: {wrong}"


# --------------------------------------------------------------------------------------------
# Pointers out of the project
# --------------------------------------------------------------------------------------------

SOURCES = [p for pattern in ("*.py", "*.xml", "*.sh", "*.toml", "*.md", "*.ipynb", "Makefile")
           for p in _tracked(pattern)]
# A document by name (``REFERENCE.md``, ``STYLE.md``): the upper-case names the project writes.
DOCUMENT_NAME = re.compile(r"(?<![\w/.-])([A-Z][A-Z_]+\.md)\b")
OUTSIDE = re.compile(r"\.\./shared\b|\bshared (?:REFERENCE|bench|runs)\b")


def outside_pointers(path: Path) -> list[str]:
    """The names in one file that point outside the project: a document by name that the
    repository does not have, or the ``../shared`` folder beside a working copy."""
    text = path.read_text(errors="replace")
    have = {p.name for p in MARKDOWN}
    found = [f"{name}: no such document in the repository"
             for name in sorted(set(DOCUMENT_NAME.findall(text))) if name not in have]
    found += [f"{m.group(0)!r}: outside the repository" for m in OUTSIDE.finditer(text)]
    return found


def test_outside_pointers_are_found(tmp_path):
    (tmp_path / "a.py").write_text('"""As in ../shared/bench/x.py; see REFERENCE.md and '
                                   'README.md."""\n')
    assert [g.split(":")[0] for g in outside_pointers(tmp_path / "a.py")] == \
        ["REFERENCE.md", "'../shared'"]


def test_no_project_file_points_outside_the_project():
    """Sources, documents and robot files cite what a user can open: files of the repository,
    or public sources by their address (legged_gym's URDF, MuJoCo Menagerie, arXiv)."""
    this = Path(__file__).resolve()
    problems = {p.relative_to(ROOT).as_posix(): outside_pointers(p) for p in SOURCES
                if p.resolve() != this and outside_pointers(p)}
    assert not problems, problems
