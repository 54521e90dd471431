"""The generators' shared signature and its documentation, written once.

A generator is written as a body ``name(c: _Context, *, its own parameters) -> (n, n)`` whose
docstring says only what is its own: its geometry, how it grows with the level, its own
arguments. ``_generator(...)`` makes of the body the public function

    ``name(key, difficulty, tile=TileSpec(), *, its own parameters[, narrow_gap,
    narrow_gap_depth])``

which checks the tile (and takes the tile's fields as the deprecated keywords), clips the
difficulty, checks the notch arguments, and hands the body a ``_Context``; the public function's
signature and docstring are the body's with the shared arguments' entries (this module's
``_ARGS``), and the shared ``Returns`` unless the body states its own.
"""

from __future__ import annotations

import dataclasses
import functools
import inspect
import re
import warnings
from collections.abc import Callable
from typing import NamedTuple

import jax

from jaxloco._terrain_generators._geometry import _check_notch, _clip_difficulty
from jaxloco._terrain_generators._tile import _DEFAULT_TILE, _TILE_FIELDS, TileSpec, _Tile, _tile

_NARROW_GAP = 0.04
"""m, ``narrow_gap``'s default: the A1's foot diameter; a narrower gap is a notch."""

_NARROW_GAP_DEPTH = 0.01
"""m, ``narrow_gap_depth``'s default: a notch's depth below the lowest top around it."""


class _Context(NamedTuple):
    """What a generator's body receives: the shared arguments, checked."""

    key: jax.Array  # PRNG key of the tile's draws
    d: jax.Array | None  # () float32 difficulty clipped to [0, 1] (None where unused)
    t: _Tile  # the tile's node geometry
    tile: TileSpec  # the tile as given (its pit_depth, m)
    narrow_gap: float | None = None  # m (generators with notches)
    narrow_gap_depth: float | None = None  # m (generators with notches)


# The shared arguments' Args entries (used, unused): written once, put into every docstring.
_ARGS = {
    "key": ("key: PRNG key of the tile's random draws.", "key: PRNG key (unused)."),
    "difficulty": (
        "difficulty: scalar in ``[0, 1]`` (clipped; level ``L`` of ``0..9`` is ``L / 9``; may be\n"
        "  traced); every ``Ramp`` parameter is linear in it.",
        "difficulty: scalar (unused).",
    ),
    "tile": (
        "tile: the tile's size, resolution, platform and pit depth (``TileSpec``); the tile has\n"
        "  ``n = tile.cells`` nodes per side.",
        "tile: the tile's size, resolution and platform (``TileSpec``; its ``pit_depth`` is\n"
        "  unused); the tile has ``n = tile.cells`` nodes per side.",
    ),
}
_NOTCH_ARGS = (
    "narrow_gap: m, a gap narrower than this (before rounding to cells; the foot's diameter), or\n"
    "  one that rounds to fewer than two cells, is a notch, not a pit.",
    "narrow_gap_depth: m, depth of a notch below the lowest top around it.",
)
_RETURNS = "``(n, n)`` float32 heights, m."
_UNUSABLE = ("key", "difficulty", "pit_depth")


def _generator(
    *, unused: tuple[str, ...] = (), notches: bool = False
) -> Callable[[Callable[..., jax.Array]], Callable[..., jax.Array]]:
    """Make a generator's body into the public generator (this module's docstring).

    Args:
      unused: which of ``"key"``, ``"difficulty"``, ``"pit_depth"`` (of ``tile``) the body
        ignores; their entries say so, and an unused difficulty is not converted
        (``_Context.d`` is ``None``).
      notches: the terrain has gaps that may be notches: the public function takes
        ``narrow_gap`` and ``narrow_gap_depth`` (checked; ``_Context`` carries them).

    Returns:
      The decorator.
    """
    bad = sorted(set(unused) - set(_UNUSABLE))
    if bad:
        raise ValueError(f"_generator: 'unused' names {bad}; expected some of {_UNUSABLE}")
    return functools.partial(_public, unused=frozenset(unused), notches=notches)


def _public(body: Callable[..., jax.Array], unused: frozenset[str], notches: bool):
    name = body.__name__
    defaults = {"narrow_gap": _NARROW_GAP, "narrow_gap_depth": _NARROW_GAP_DEPTH} if notches else {}
    use_difficulty = "difficulty" not in unused

    @functools.wraps(body)
    def gen(key, difficulty, tile: TileSpec = _DEFAULT_TILE, **params):
        tile = _replace_tile_fields(name, tile, params)
        t = _tile(name, tile)
        narrow = [params.pop(k, v) for k, v in defaults.items()]
        if notches:
            _check_notch(name, *narrow)
        d = _clip_difficulty(difficulty) if use_difficulty else None
        return body(_Context(key, d, t, tile, *narrow), **params)

    gen.__signature__ = _signature(body, defaults)
    gen.__doc__ = _docstring(body, unused, notches)
    return gen


def _replace_tile_fields(fn: str, tile: TileSpec, params: dict) -> TileSpec:
    """``tile`` with the fields passed as keywords (popped from ``params``), the signature before
    ``TileSpec`` (``stones(key, d, tile_size=4.0)``), with a ``DeprecationWarning``."""
    fields = {k: params.pop(k) for k in _TILE_FIELDS if k in params}
    if not fields:
        return tile
    warnings.warn(
        f"{fn}: the keywords {', '.join(fields)} are deprecated; pass "
        f"tile=TileSpec({', '.join(f'{k}=...' for k in fields)})",
        DeprecationWarning,
        stacklevel=3,
    )
    return dataclasses.replace(tile, **fields)


def _signature(body: Callable[..., jax.Array], defaults: dict[str, float]) -> inspect.Signature:
    """``(key, difficulty, tile=TileSpec(), *, the body's own parameters, the notch ones)``."""
    P = inspect.Parameter
    first, *own = inspect.signature(body).parameters.values()
    if first.name != "c" or any(p.kind is not P.KEYWORD_ONLY for p in own):
        raise TypeError(f"_generator: {body.__name__} must be (c, *, own parameters)")
    shared = [
        P("key", P.POSITIONAL_OR_KEYWORD, annotation="jax.Array"),
        P("difficulty", P.POSITIONAL_OR_KEYWORD),
        P("tile", P.POSITIONAL_OR_KEYWORD, default=_DEFAULT_TILE, annotation="TileSpec"),
    ]
    notch = [P(k, P.KEYWORD_ONLY, default=v, annotation="float") for k, v in defaults.items()]
    return inspect.Signature(shared + own + notch, return_annotation="jax.Array")


def _docstring(body: Callable[..., jax.Array], unused: frozenset[str], notches: bool) -> str:
    """The body's docstring with the shared entries first in ``Args`` (the notch ones last) and
    the shared ``Returns`` unless the body has one, sections in the order prose, ``Args``,
    ``Returns``, the others; in ``inspect.cleandoc`` form."""
    prose, sections = _sections(body.__doc__ or "")
    flag = {"key": "key", "difficulty": "difficulty", "tile": "pit_depth"}
    first = [_ARGS[a][flag[a] in unused] for a in ("key", "difficulty", "tile")]
    last = list(_NOTCH_ARGS) if notches else []
    sections = {
        "Args": _indent(first) + sections.pop("Args", []) + _indent(last),
        "Returns": sections.pop("Returns", ["  " + _RETURNS]),
        **sections,
    }
    out = prose + [line for title, text in sections.items() for line in ("", f"{title}:", *text)]
    return "\n".join(out) + "\n"


def _sections(doc: str) -> tuple[list[str], dict[str, list[str]]]:
    """A cleaned docstring's prose lines and its sections (header -> indented lines, no trailing
    blank lines), in order."""
    prose: list[str] = []
    sections: dict[str, list[str]] = {}
    current = prose
    for line in inspect.cleandoc(doc).splitlines():
        if re.fullmatch(r"\w[\w ]*:", line):
            current = sections[line[:-1]] = []
        else:
            current.append(line)
    for lines in (prose, *sections.values()):
        while lines and not lines[-1]:
            lines.pop()
    return prose, sections


def _indent(entries: list[str]) -> list[str]:
    return ["  " + line for entry in entries for line in entry.splitlines()]
