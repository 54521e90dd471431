"""The command line of a run: config fields as typed flags (tyro) and ``--set`` overrides.

* :func:`parse_cli` reads config fields from command-line arguments with tyro
  (``--num-envs 256 --env.stability com --network.policy-hidden 128 64``): every field is typed,
  so ``--stage2-iteration 1.5`` or ``--env.randomization.friction abc`` is refused at parse time.
* :func:`apply_overrides` is the ``--set dotted.name=value`` form (``"env.stability=com"``,
  ``"env.commands.heading=(-3.1416, 3.1416)"``) over the same parser, plus whole sections by name
  (``env.terrain=TEST``, ``env.noise=None``, ``env.noise=NoiseConfig``).

Both start from a :class:`~jaxloco.config.TrainConfig` (a preset of
:data:`~jaxloco.config.PRESETS`, or a run's ``config.json``) and return a new, validated one; every
bad value raises :class:`~jaxloco.config.ConfigError` with one line that names the field, what it
got and what it wanted. The configs themselves are plain data (``jaxloco.config``): reading or
writing one never imports tyro.
"""

from __future__ import annotations

import ast
import contextlib
import dataclasses
import io
import re
import types
import typing
from collections.abc import Sequence

from jaxloco import _extras

# Imported here, not where it is used: tyro 1.0 hashes every name in ``builtins`` when first
# imported, and the interactive interpreter (and doctest) keeps its last shown value there as
# ``_``; a tuple holding a list then makes ``import tyro`` raise TypeError. Without tyro (the
# core install) the error is one line naming the train extra.
with _extras.required_by("jaxloco.cli", "train"):
    import tyro

from jaxloco import commands as commands_lib
from jaxloco import footmap as footmap_lib
from jaxloco import randomization as randomization_lib
from jaxloco import terrain as terrain_lib
from jaxloco.config import ConfigError, TrainConfig

__all__ = ["parse_cli", "apply_overrides"]

# Modules whose upper-case constants may be named as the value of a config section, e.g.
# ``env.terrain=TEST``, ``env.randomization=NO_RANDOMIZATION`` or ``env.footmap=PAPER_FOOTMAP``.
_PRESET_MODULES = (terrain_lib, randomization_lib, commands_lib, footmap_lib)


def _tyro_markers():
    # Optional sections (``env.noise``) are set as a whole by apply_overrides, not as tyro
    # subcommands; booleans take a value (``--random-episode-start False``), as --set does.
    return (tyro.conf.AvoidSubcommands, tyro.conf.FlagConversionOff)


def _tyro_message(text: str) -> str:
    """The first paragraph of tyro's boxed error, on one line."""
    lines = []
    for raw in text.splitlines()[1:]:  # the first line is the box's title bar
        line = raw.strip().strip("│").strip()
        if set(line) <= set("─╰╯ ") or line.startswith(("Got errors", "Argument helptext")):
            if lines:
                break
            continue
        lines.append(line)
    message = re.sub(r"\s+", " ", " ".join(lines)).strip()
    message = re.sub(r"^Error parsing (?!--)[\w.]+: ", "", message)  # our own "Class: ..." text
    return message or text.strip() or "invalid arguments"


def parse_cli(args: Sequence[str], default: TrainConfig, prog: str = "train.py") -> TrainConfig:
    """``default`` with fields set from command-line arguments, parsed by tyro.

    Flags are the fields' dotted names (``--num-envs 8``, ``--env.stability com``,
    ``--network.policy-hidden 128 64``, ``--env.randomization.friction None``,
    ``--random-episode-start False``; ``_`` and ``-`` both work); ``--help`` prints them all with
    their documentation and exits. A whole section (``env.terrain=TEST``) is set with
    :func:`apply_overrides`.

    Args:
      args: the arguments, e.g. ``["--num-envs", "8"]``.
      default: the config the arguments change (e.g. a :data:`PRESETS` entry).
      prog: the program name in tyro's messages.

    Returns:
      The new (validated) config.

    Raises:
      ConfigError: an unknown flag or a value of the wrong type (one line, from tyro), or a value
        the config's checks reject.
    """
    args = list(args)
    if not args:
        return default
    if "-h" in args or "--help" in args:  # tyro prints the help and exits 0
        return tyro.cli(TrainConfig, default=default, args=args, prog=prog,
                        config=_tyro_markers())
    err = io.StringIO()
    try:
        with contextlib.redirect_stderr(err):
            return tyro.cli(TrainConfig, default=default, args=args, prog=prog,
                            config=_tyro_markers())
    except SystemExit as e:
        if e.code not in (0, None):
            raise ConfigError(_tyro_message(err.getvalue())) from None
        raise
    except (ValueError, TypeError, ZeroDivisionError) as e:
        raise ConfigError(str(e)) from None


def _field_names(obj) -> list[str]:
    return [f.name for f in dataclasses.fields(obj)]


def _section_class(hint, current) -> type | None:
    """The config dataclass a field holds (``X`` of ``X`` or ``X | None``), else ``None``."""
    if dataclasses.is_dataclass(current):
        return type(current)
    return _dataclass_in_hint(hint)


def _allows_none(hint) -> bool:
    return type(None) in typing.get_args(hint) or hint is type(None)


def _resolve(config, path: list[str], key: str):
    """``(section object, field name, type hint, current value)`` of a dotted path."""
    obj = config
    for depth, name in enumerate(path):
        if not dataclasses.is_dataclass(obj):
            raise ConfigError(
                f"config override '{key}': {'.'.join(path[:depth])} is not a config section "
                f"(it holds {obj!r})"
            )
        names = _field_names(obj)
        if name not in names:
            raise ConfigError(
                f"config override '{key}': unknown field {name!r} of {type(obj).__name__}; "
                f"its fields are {names}"
            )
        hint = typing.get_type_hints(type(obj)).get(name)
        current = getattr(obj, name)
        if depth == len(path) - 1:
            return obj, name, hint, current
        if current is None and _section_class(hint, None) is not None:
            cls = _section_class(hint, None)
            raise ConfigError(
                f"config override '{key}': {'.'.join(path[:depth + 1])} is None; set it as a "
                f"whole first, e.g. {'.'.join(path[:depth + 1])}={cls.__name__}"
            )
        obj = current
    raise AssertionError("unreachable")


def _section_value(cls: type, hint, text: str, key: str):
    if text.lower() in ("none", "null"):
        if not _allows_none(hint):
            raise ConfigError(f"config override '{key}': got None; {cls.__name__} is required")
        return None
    if text == cls.__name__:
        return cls()
    for module in _PRESET_MODULES:
        obj = getattr(module, text, None)
        if isinstance(obj, cls):
            return obj
    raise ConfigError(
        f"config override '{key}': {text!r} is not a preset of {cls.__name__} (name a constant "
        f"such as terrain.TEST or randomization.NO_RANDOMIZATION, {cls.__name__} for its "
        f"defaults{', None' if _allows_none(hint) else ''}, or set its fields: {key}.<field>=...; "
        f"fields: {[f.name for f in dataclasses.fields(cls)]})"
    )


def _replace_path(obj, path: list[str], value):
    if len(path) == 1:
        return dataclasses.replace(obj, **{path[0]: value})
    return dataclasses.replace(
        obj, **{path[0]: _replace_path(getattr(obj, path[0]), path[1:], value)})


def _tokens(text: str, key: str) -> list[str]:
    """The value of ``key=text`` as command-line tokens: ``[128, 64]`` -> ``128 64``."""
    low = text.lower()
    if low in ("none", "null"):
        return ["None"]
    if low in ("true", "false"):
        return [low.capitalize()]
    try:
        value = ast.literal_eval(text)
    except (ValueError, SyntaxError):
        return [text]
    if isinstance(value, list | tuple):
        if any(isinstance(v, list | tuple | dict | set) for v in value):
            raise ConfigError(f"config override '{key}': nested sequences are not supported; "
                              f"got {text!r}")
        return ["None" if v is None else str(v) for v in value]
    return [value] if isinstance(value, str) else [text]


def apply_overrides(config: TrainConfig, overrides: Sequence[str]) -> TrainConfig:
    """``config`` with fields set by dotted name, e.g. ``["num_envs=256", "env.stability=com"]``.

    A value is parsed for the field's declared type by tyro (:func:`parse_cli`): Python literals
    for sequences (``[128, 64]``, ``(-3.1416, 3.1416)``), ``None``/``none`` where the type allows
    it, ``True``/``true``, numbers and bare strings (``cop``). A config section (a nested
    dataclass) takes the name of a preset constant of ``jaxloco.terrain``,
    ``jaxloco.randomization`` or ``jaxloco.commands`` (``env.terrain=TEST``,
    ``env.randomization=NO_RANDOMIZATION``), its class name for its defaults
    (``env.noise=NoiseConfig``) or ``None`` where the section is optional. Overrides apply in
    order.

    Args:
      config: the starting config (e.g. a :data:`PRESETS` entry).
      overrides: ``"dotted.name=value"`` strings, applied in order.

    Returns:
      The new (validated) config.

    Raises:
      ConfigError: a malformed item, an unknown field (the message names it and lists the
        section's fields), a value of the wrong type, or a value the config's checks reject.

    Example:
        >>> from jaxloco.config import PRESETS
        >>> cfg = apply_overrides(PRESETS["cpu"], ["num_envs=32", "network.policy_hidden=[64]"])
        >>> cfg.num_envs, cfg.network.policy_hidden
        (32, (64,))
    """
    pending: list[str] = []  # field flags for one tyro call
    items: list[str] = []
    for item in overrides:
        if "=" not in item:
            raise ConfigError(f"config override {item!r} is not of the form dotted.name=value")
        key, text = (s.strip() for s in item.split("=", 1))
        if not key or any(not part for part in key.split(".")):
            raise ConfigError(f"config override {item!r} has an empty field name")
        path = key.split(".")
        _, _, hint, current = _resolve(config, path, key)
        cls = _section_class(hint, current)
        if cls is not None:  # a whole section: apply what is pending, then replace it
            config = _parse_items(config, pending, items)
            pending, items = [], []
            try:
                config = _replace_path(config, path, _section_value(cls, hint, text, key))
            except ConfigError:
                raise
            except (ValueError, TypeError) as e:
                raise ConfigError(f"config override {item!r}: {e}") from None
        else:
            pending += [f"--{key}", *_tokens(text, key)]
            items.append(item)
    return _parse_items(config, pending, items)


def _parse_items(config: TrainConfig, args: list[str], items: list[str]) -> TrainConfig:
    if not args:
        return config
    try:
        return parse_cli(args, config)
    except ConfigError as e:
        text = str(e)
        named = [it for it in items if _flag(it) in text.replace("_", "-")]
        what = (named or items)[0] if len(named or items) == 1 else ", ".join(items)
        raise ConfigError(f"config override {what!r}: {text}") from None


def _flag(item: str) -> str:
    return "--" + item.split("=", 1)[0].strip().replace("_", "-")


def _dataclass_in_hint(hint) -> type | None:
    if dataclasses.is_dataclass(hint):
        return hint
    if isinstance(hint, types.UnionType) or typing.get_origin(hint) is typing.Union:
        for arg in typing.get_args(hint):
            if dataclasses.is_dataclass(arg):
                return arg
    return None
