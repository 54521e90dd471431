"""The console scripts' help, one layout (argparse's) for all of them: :class:`HelpFormatter`
ends each option's help with its default; :func:`format_sections` lists a training config's
sections, one line each, and :func:`format_fields` every field of one section (or of all) as its
flag (``--ppo.learning-rate``, the form :func:`jaxloco.cli.parse_cli` reads), its type, its
documentation and its value in the config given: ``jaxloco-train --preset paper --help-all``
shows the paper preset's values.

Imports only the standard library at import time, so that ``jaxloco-play`` of an ONNX policy
stays free of JAX.
"""

from __future__ import annotations

import argparse
import dataclasses
import functools
import operator
import re
import types
import typing

__all__ = ["HelpFormatter", "Section", "TOP", "config_sections", "format_sections",
           "format_fields"]


# --------------------------------------------------------------------------------------------

_STATES_DEFAULT = re.compile(r"\(default[:\s]")


def _shown(value) -> str:
    """A value as it is typed on the command line: ``(128, 64)`` -> ``128 64``."""
    if isinstance(value, list | tuple):
        return " ".join(_shown(v) for v in value) if value else "none"
    if isinstance(value, type(None)):
        return "None"
    return str(value)


class HelpFormatter(argparse.RawDescriptionHelpFormatter):
    """argparse's help layout, each option's help ended by ``(default: VALUE)``.

    The value is written as it is typed (``--levels 0 1 2``: ``(default: 0 1 2)``); a switch
    (``store_true``) shows ``off``. An option whose help already says ``(default ...)`` in words
    (``(default: each run's own)``), a positional or required one and ``--help`` are left as
    they are. The description and epilog keep their line breaks (the docstrings' examples).
    """

    def _get_help_string(self, action: argparse.Action) -> str:
        text = action.help or ""
        if (action.default is argparse.SUPPRESS or action.required or not action.option_strings
                or action.dest == "help" or _STATES_DEFAULT.search(text)):
            return text
        if isinstance(action, argparse._StoreTrueAction):
            shown = "off"
        else:
            shown = _shown(action.default).replace("%", "%%")
        return f"{text} (default: {shown})" if text else f"(default: {shown})"


class Section(typing.NamedTuple):
    """One config section: a dataclass the config holds, or the top level's own fields.

    Attributes:
      name: the dotted name (``"ppo"``, ``"env.terrain"``; ``"top"`` for the top level).
      doc: one line: what the section is (the parent's ``Attributes`` entry).
      value: the section in the config (a dataclass), or ``None`` where an optional section is
        off (``env.noise = None``).
      cls: the section's dataclass.
    """

    name: str
    doc: str
    value: object
    cls: type


TOP = "top"
"""The name :func:`config_sections` gives the top level's own fields (``num_envs``, ...)."""


def _attribute_docs(cls: type) -> dict[str, str]:
    """``{field: text}`` from the ``Attributes:`` block of a class docstring (Google style;
    ``a, b: text`` documents both)."""
    docs: dict[str, str] = {}
    names: list[str] = []
    inside, entry_depth = False, None
    for line in (cls.__doc__ or "").splitlines():
        if line.strip() == "Attributes:":
            inside = True
            continue
        if not inside or not line.strip():
            continue
        depth = len(line) - len(line.lstrip())
        if entry_depth is None:
            entry_depth = depth
        if depth < entry_depth:
            break
        head = re.match(r"\s*([\w, ]+):\s(.*)", line) if depth == entry_depth else None
        if head:
            names = [n.strip() for n in head.group(1).split(",")]
            for n in names:
                docs[n] = head.group(2).strip()
        else:
            for n in names:
                docs[n] += " " + line.strip()
    return docs


def _one_line(text: str, width: int = 56) -> str:
    """The first sentence of ``text``, cut to ``width`` characters at a word."""
    first = re.split(r"(?<=[.;])\s", text.strip(), maxsplit=1)[0].rstrip(".;")
    if first[1:2].islower():  # a class docstring's sentence, as the Attributes entries read
        first = first[0].lower() + first[1:]
    if len(first) <= width:
        return first
    return first[:width].rsplit(" ", 1)[0] + " ..."


def config_sections(config) -> list[Section]:
    """The sections of ``config``, top level first, then depth-first in field order.

    Args:
      config: a run's config (e.g. a :data:`~jaxloco.config.PRESETS` entry).

    Returns:
      One :class:`Section` per nested config dataclass, an optional section that is ``None``
      included (its ``value`` is ``None``).

    Example:
        >>> from jaxloco.config import PRESETS
        >>> [s.name for s in config_sections(PRESETS["paper"])][:4]
        ['top', 'env', 'env.terrain', 'env.commands']
    """
    out = [Section(TOP, "the run: robots, iterations, seeds, checkpoints, logging", config,
                   type(config))]

    def walk(obj, prefix: str) -> None:
        docs = _attribute_docs(type(obj))
        hints = typing.get_type_hints(type(obj))
        for f in dataclasses.fields(obj):
            value = getattr(obj, f.name)
            cls = _section_class(hints[f.name], value)
            if cls is None:
                continue
            doc = docs.get(f.name) or (cls.__doc__ or cls.__name__).strip().splitlines()[0]
            out.append(Section(prefix + f.name, _one_line(doc), value, cls))
            if value is not None:
                walk(value, prefix + f.name + ".")

    walk(config, "")
    return out


def _metavar(hint) -> str:
    """tyro's type names for a field: ``INT``, ``{cop,com}``, ``FLOAT FLOAT``, ``{None}|INT``."""
    args = typing.get_args(hint)
    if type(None) in args:
        rest = [a for a in args if a is not type(None)]
        inner = _metavar(rest[0] if len(rest) == 1 else functools.reduce(operator.or_, rest))
        return "{None}|" + inner
    if typing.get_origin(hint) is typing.Literal:
        return "{" + ",".join(str(a) for a in args) + "}"
    if typing.get_origin(hint) is tuple:
        if len(args) == 2 and args[1] is Ellipsis:
            one = _metavar(args[0])
            return f"{one} [{one} ...]"
        return " ".join(_metavar(a) for a in args)
    if hint is bool:
        return "{True,False}"
    return getattr(hint, "__name__", str(hint)).upper()


def _flag_of(path: str) -> str:
    return "--" + path.replace("_", "-")


def format_sections(config, source: str) -> str:
    """The config's sections, one line each, and how to see their fields.

    Args:
      config: the config whose sections are listed (e.g. the preset named on the command line).
      source: where its values come from, in words (``"preset 'cpu' (the default)"``).

    Returns:
      The text, argparse's layout.
    """
    sections = config_sections(config)
    width = max(len(s.name) for s in sections) + 4
    lines = [f"config sections (values: {source}):"]
    for s in sections:
        note = f" (off: --set {s.name}={s.cls.__name__})" if s.value is None else ""
        lines.append(f"  {s.name:<{width - 2}}{s.doc}{note}")
    lines += ["", "Every config field is a flag by its dotted name (--num-envs 8, "
              "--ppo.learning-rate 3e-4)", "or --set dotted.name=value. --help-section NAME "
              "lists a section's fields with their", "values, --help-all every field."]
    return "\n".join(lines)


def format_fields(config, source: str, section: str | None = None,
                  prog: str = "train.py") -> str:
    """Every field of one section (or of all) as its flag, type, documentation and value.

    Args:
      config: the config whose values are shown (e.g. the preset named on the command line).
      source: where its values come from, in words (``"preset 'paper'"``).
      section: a :func:`config_sections` name (``"ppo"``, ``"env.terrain"``, ``"top"``);
        ``None``: all of them.
      prog: the program name in the usage line.

    Returns:
      The text, argparse's layout: one group per section, each flag's help ended by
      ``(default: VALUE)``, the value in ``config``.

    Raises:
      ConfigError: ``section`` is not one of the config's sections (the message lists them).

    Example:
        >>> from jaxloco.config import PRESETS
        >>> text = format_fields(PRESETS["paper"], "preset 'paper'", "top")
        >>> "--num-envs INT" in text and "(default: 4096)" in text
        True
    """
    from jaxloco.config import ConfigError

    sections = config_sections(config)
    names = [s.name for s in sections]
    if section is not None:
        section = section.replace("-", "_")
    if section is not None and section not in names:
        raise ConfigError(f"--help-section {section!r} is not a config section; "
                          f"the sections are {names}")
    parser = argparse.ArgumentParser(
        prog=prog, add_help=False, formatter_class=HelpFormatter,
        usage=f"{prog} [--preset NAME] [--FIELD VALUE ...] [--set dotted.name=value ...]",
        description=f"Config fields with the values of {source}; each flag sets its field.")
    for s in sections:
        if section is not None and s.name != section:
            continue
        prefix = "" if s.name == TOP else s.name + "."
        title = f"{s.name}: {s.doc}"
        if s.value is None:
            parser.add_argument_group(title, f"None in this config; --set {s.name}="
                                             f"{s.cls.__name__} turns it on with its defaults")
            continue
        group = parser.add_argument_group(title)
        docs = _attribute_docs(s.cls)
        hints = typing.get_type_hints(s.cls)
        for f in dataclasses.fields(s.value):
            value = getattr(s.value, f.name)
            if _section_class(hints[f.name], value) is not None:
                continue
            # the value always ends the help, even where the doc says "(default)" in words
            doc = f"{docs.get(f.name, '')} (default: {_shown(value)})".strip().replace("%", "%%")
            group.add_argument(_flag_of(prefix + f.name), metavar=_metavar(hints[f.name]),
                               default=value, help=doc)
    return parser.format_help().rstrip()


def _section_class(hint, current) -> type | None:
    """The config dataclass a field holds (``X`` of ``X`` or ``X | None``), else ``None``."""
    if dataclasses.is_dataclass(current):
        return type(current)
    if dataclasses.is_dataclass(hint):
        return hint
    if isinstance(hint, types.UnionType) or typing.get_origin(hint) is typing.Union:
        for arg in typing.get_args(hint):
            if dataclasses.is_dataclass(arg):
                return arg
    return None
