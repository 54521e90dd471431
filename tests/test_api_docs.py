"""The public API is declared and documented: every public module of ``jaxloco`` has ``__all__``,
every name in it exists, and what it exports carries a docstring that says what it takes and gives.

Rules (each a test, parametrized over modules so a failure names the module and lists every gap):

* ``__all__`` exists, is a list or tuple of unique strings, and every name in it is defined.
* Every function and class in ``__all__`` has its own docstring: not inherited, and not the
  signature that ``dataclasses`` / ``NamedTuple`` write when there is none (``"Name(a, b)"``).
  Public methods defined in an exported class have one too.
* Every module-level constant in ``__all__`` assigned in that module has an attribute docstring
  (a string literal right after the assignment, the convention of this code base).
* A function in ``__all__`` that takes parameters has an ``Args:`` section naming every one of
  them (grouped entries such as ``length_x, length_y: ...`` count), and a ``Returns:`` section
  (``Yields:`` for a generator or context manager) unless it is annotated ``-> None``.
* In the primitive modules (``frames``, ``stability``, ``commands``, ``kinematics``, ``footmap``,
  ``terrain``: arrays in, arrays out), every array parameter's ``Args`` entry states a shape, as
  does the ``Returns`` section of a function returning an array. A parameter is an array when
  its annotation names ``Array``, ``ndarray`` or ``ArrayLike``; a PRNG key (``key``) is exempt.
  A shape is a parenthesised tuple of dimensions such as ``(..., 4, 2)``, ``(*G, H, W, 2)``,
  ``(n, n)``, ``(4,)`` or ``(...)``.
"""

from __future__ import annotations

import ast
import importlib
import inspect
import pkgutil
import re
import textwrap

import pytest

import jaxloco

PRIMITIVES = ("frames", "stability", "commands", "kinematics", "footmap", "terrain")

MODULES = sorted(
    info.name
    for info in pkgutil.walk_packages(jaxloco.__path__, prefix="jaxloco.")
    if not any(part.startswith("_") for part in info.name.split("."))
)

# One dimension: ``...``, ``*G``, an integer or a short name (``n``, ``H``, ``Nx``, ``B``); a
# shape is one or more of them in parentheses, comma separated (``(4,)`` included).
_DIM = r"(?:\.\.\.|\*\w*|\d+|[A-Za-z]\w{0,2})"
SHAPE = re.compile(rf"\(\s*{_DIM}(?:\s*,\s*{_DIM})*\s*,?\s*\)")
_ARRAY_ANNOTATION = re.compile(r"\b(?:Array|ndarray|ArrayLike)\b")
_SECTION = re.compile(r"^(\w[\w ]*):\s*$")  # "Args:", "Returns:", "Raises:", "Example:" ...
_AUTO_DOC = re.compile(r"^\w+\(.*\)$", re.S)  # dataclass / NamedTuple generated docstrings
_EXEMPT_ARRAY_PARAMS = {"key"}
# Functions whose array result has no data shape to state (say why).
_EXEMPT_RETURNS = {"jaxloco.terrain.tile_key": "returns a PRNG key, shaped like its 'key'"}


def _module(name: str):
    return importlib.import_module(name)


def _exported(name: str) -> list[tuple[str, object]]:
    mod = _module(name)
    return [(n, getattr(mod, n)) for n in getattr(mod, "__all__", ()) if hasattr(mod, n)]


def _own_doc(obj) -> str:
    """The object's own docstring ("" if none, inherited or auto-generated)."""
    doc = obj.__dict__.get("__doc__") if inspect.isclass(obj) else obj.__doc__
    if not isinstance(doc, str) or not doc.strip():
        return ""
    if inspect.isclass(obj) and _AUTO_DOC.match(doc.strip()) and doc.startswith(obj.__name__):
        return ""
    return doc


def _sections(doc: str) -> dict[str, str]:
    """Google-style sections of a docstring: ``{"Args": text, "Returns": text, ...}``."""
    lines = inspect.cleandoc(doc).splitlines()
    out: dict[str, list[str]] = {}
    current = None
    for line in lines:
        m = _SECTION.match(line)
        if m and not line.startswith(" "):
            current = m.group(1)
            out[current] = []
        elif current is not None:
            if line and not line.startswith(" "):  # dedented prose ends the section
                current = None
            else:
                out[current].append(line)
    return {k: textwrap.dedent("\n".join(v)) for k, v in out.items()}


def _arg_entries(args_text: str) -> dict[str, str]:
    """``Args`` entries by parameter name; ``a, b: text`` gives both names the same text."""
    entries: dict[str, str] = {}
    names: list[str] = []
    for line in args_text.splitlines():
        m = re.match(r"^([*\w][\w, *]*?):(\s|$)", line)
        if m and not line.startswith(" "):
            names = [n.strip().lstrip("*") for n in m.group(1).split(",")]
            for n in names:
                entries[n] = line[m.end():]
        else:
            for n in names:
                entries[n] += "\n" + line
    return entries


def _params(fn) -> list[inspect.Parameter]:
    try:
        sig = inspect.signature(fn)
    except (TypeError, ValueError):
        return []
    return [p for p in sig.parameters.values() if p.name not in ("self", "cls")]


def _functions(name: str) -> list[tuple[str, object]]:
    return [(n, obj) for n, obj in _exported(name)
            if inspect.isfunction(obj) or isinstance(obj, type(len))]


def _report(gaps: list[str]) -> str:
    return "\n  " + "\n  ".join(gaps)


@pytest.mark.parametrize("name", MODULES)
def test_module_declares_all_and_every_name_exists(name):
    mod = _module(name)
    assert hasattr(mod, "__all__"), f"{name} has no __all__"
    names = mod.__all__
    assert isinstance(names, list | tuple) and all(isinstance(n, str) for n in names), name
    dupes = sorted({n for n in names if names.count(n) > 1})
    missing = [n for n in names if not hasattr(mod, n)]
    assert not dupes and not missing, f"{name}: duplicated {dupes}, undefined {missing}"


@pytest.mark.parametrize("name", MODULES)
def test_exported_functions_and_classes_have_docstrings(name):
    gaps = []
    for n, obj in _exported(name):
        if not (inspect.isclass(obj) or inspect.isfunction(obj)):
            continue
        if not _own_doc(obj):
            gaps.append(f"{name}.{n}: no docstring")
        if inspect.isclass(obj):
            for attr, member in vars(obj).items():
                fn = member.fget if isinstance(member, property) else member
                if isinstance(fn, staticmethod | classmethod):
                    fn = fn.__func__
                if attr.startswith("_") or not inspect.isfunction(fn):
                    continue
                if not (fn.__doc__ or "").strip():
                    gaps.append(f"{name}.{n}.{attr}: no docstring")
    assert not gaps, _report(gaps)


def _constant_docstrings(name: str) -> dict[str, bool]:
    """Module-level names assigned in the module's source -> whether a string literal follows."""
    tree = ast.parse(inspect.getsource(_module(name)))
    body = tree.body
    out: dict[str, bool] = {}
    for i, node in enumerate(body):
        targets = []
        if isinstance(node, ast.Assign):
            targets = [t.id for t in node.targets if isinstance(t, ast.Name)]
        elif isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name):
            targets = [node.target.id]
        nxt = body[i + 1] if i + 1 < len(body) else None
        documented = (isinstance(nxt, ast.Expr) and isinstance(nxt.value, ast.Constant)
                      and isinstance(nxt.value.value, str))
        for t in targets:
            out[t] = documented
    return out


@pytest.mark.parametrize("name", MODULES)
def test_exported_constants_have_docstrings(name):
    assigned = _constant_docstrings(name)
    gaps = [f"{name}.{n}: constant without a docstring (a string literal after it)"
            for n, obj in _exported(name)
            if n in assigned and n != "__all__" and not assigned[n]
            and not (inspect.isclass(obj) or inspect.isfunction(obj))]
    assert not gaps, _report(gaps)


@pytest.mark.parametrize("name", MODULES)
def test_functions_document_args_and_returns(name):
    gaps = []
    for n, fn in _functions(name):
        params = _params(fn)
        doc = _own_doc(fn)
        if not params or not doc:
            continue  # no docstring is reported by test_exported_functions_and_classes_...
        sections = _sections(doc)
        if "Args" not in sections:
            gaps.append(f"{name}.{n}: no 'Args:' section (parameters "
                        f"{', '.join(p.name for p in params)})")
        else:
            entries = _arg_entries(sections["Args"])
            undocumented = [p.name for p in params if p.name not in entries]
            if undocumented:
                gaps.append(f"{name}.{n}: 'Args:' does not name {', '.join(undocumented)}")
        returns = inspect.signature(fn).return_annotation
        if returns not in (None, "None") and not {"Returns", "Yields"} & set(sections):
            gaps.append(f"{name}.{n}: no 'Returns:' section")
    assert not gaps, _report(gaps)


@pytest.mark.parametrize("name", [f"jaxloco.{m}" for m in PRIMITIVES])
def test_primitives_state_array_shapes(name):
    gaps = []
    for n, fn in _functions(name):
        doc = _own_doc(fn)
        if not doc:
            continue
        sections = _sections(doc)
        entries = _arg_entries(sections.get("Args", ""))
        for p in _params(fn):
            annotation = p.annotation if isinstance(p.annotation, str) else str(p.annotation)
            if p.name in _EXEMPT_ARRAY_PARAMS or not _ARRAY_ANNOTATION.search(annotation):
                continue
            if not SHAPE.search(entries.get(p.name, "")):
                gaps.append(f"{name}.{n}: argument '{p.name}' has no shape in 'Args:'")
        returns = inspect.signature(fn).return_annotation
        returns = returns if isinstance(returns, str) else str(returns)
        # A missing 'Returns:' section is test_functions_document_args_and_returns' to report.
        if (_ARRAY_ANNOTATION.search(returns) and "Returns" in sections
                and f"{name}.{n}" not in _EXEMPT_RETURNS
                and not SHAPE.search(sections["Returns"])):
            gaps.append(f"{name}.{n}: 'Returns:' states no shape")
    assert not gaps, _report(gaps)


def test_shape_pattern_accepts_shapes_and_rejects_prose():
    for text in ("``(..., 4, 2)`` m", "(*G, H, W, 2)", "(n, n) heights", "(4,)", "``(...)`` m",
                 "(Nx, Ny)", "[T, B] and (T, B, 12)"):
        assert SHAPE.search(text), text
    for text in ("a PRNG key", "m, the point (CoP, projected CoM)", "rad (hip abduction)",
                 "(see below)", "()"):
        assert not SHAPE.search(text), text


def test_docstring_parser_finds_sections_and_every_argument():
    def documented(x, length_x, length_y, *, weight=1.0, **attrs):
        """Summary.

        Args:
          x: ``(..., 4, 2)`` m, the feet.
          length_x, length_y: m, as for ``scan_grid``.
          weight: the peak (prose that mentions
            a name: on a continuation line).
          **attrs: further attributes.

        Returns:
          ``(..., H, W, 4)``.
        """

    sections = _sections(documented.__doc__)
    assert set(sections) == {"Args", "Returns"}
    entries = _arg_entries(sections["Args"])
    assert set(entries) == {"x", "length_x", "length_y", "weight", "attrs"}
    assert SHAPE.search(entries["x"]) and not SHAPE.search(entries["weight"])
    assert SHAPE.search(sections["Returns"])
    undocumented = _arg_entries("x: ``(..., 2)`` m.\n  y: indented, so part of x's entry.")
    assert set(undocumented) == {"x"}


def test_every_module_is_checked():
    """The walk finds the modules the README lists (a broken walk must not pass vacuously)."""
    for m in PRIMITIVES + ("env", "networks", "ppo", "training", "evaluation"):
        assert f"jaxloco.{m}" in MODULES
