"""Configs to and from JSON, and the errors of a config that cannot be used.

* :func:`config_to_dict` / :func:`config_from_dict` (:func:`save_config` / :func:`load_config`)
  write and read a config as JSON: a run's ``config.json``, read back with jax and numpy alone;
* :func:`config_changes` lists the fields two configs differ in.

Every bad value raises :class:`ConfigError` (a ``ValueError``) with one line that names the field,
what it got and what it wanted.
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import types
import typing
from pathlib import Path
from typing import Any

from jaxloco.config._train import TrainConfig

__all__ = [
    "ConfigError",
    "ConfigFileError",
    "config_to_dict",
    "config_from_dict",
    "config_changes",
    "save_config",
    "load_config",
]


class ConfigError(ValueError):
    """A configuration value, override or file that cannot be used; the message is one line."""


class ConfigFileError(ConfigError, FileNotFoundError):
    """A config file (or run directory) that does not exist; a :class:`ConfigError` and a
    ``FileNotFoundError``."""


def _field_names(obj) -> list[str]:
    return [f.name for f in dataclasses.fields(obj)]


def config_to_dict(config) -> dict:
    """A config dataclass (nested) as JSON-ready dicts and lists.

    Args:
      config: a (possibly nested) config dataclass instance, e.g. a :class:`TrainConfig`.

    Returns:
      A dict of its fields; nested dataclasses become dicts, tuples become lists.
    """
    return json.loads(json.dumps(dataclasses.asdict(config)))


def _json_value(hint, value, where: str):
    """``value`` read from JSON as the type ``hint`` says: lists become tuples, dicts become
    config dataclasses; anything of another type raises a :class:`ConfigError` naming ``where``.
    """

    def bad(wanted: str):
        return ConfigError(f"config_from_dict: {where} is {value!r}; wanted {wanted}")

    origin, args = typing.get_origin(hint), typing.get_args(hint)
    if hint is type(None):
        if value is not None:
            raise bad("null")
        return None
    if isinstance(hint, types.UnionType) or origin is typing.Union:
        if value is None and type(None) in args:
            return None
        for arg in (a for a in args if a is not type(None)):
            with contextlib.suppress(ConfigError):
                return _json_value(arg, value, where)
        raise bad(" or ".join(_type_name(a) for a in args))
    if origin is typing.Literal:
        if value not in args or isinstance(value, bool) != isinstance(args[0], bool):
            raise bad("one of " + ", ".join(repr(a) for a in args))
        return value
    if dataclasses.is_dataclass(hint):
        if not isinstance(value, dict):
            raise bad(f"an object of {hint.__name__}'s fields")
        return _from_json(hint, value, where)
    if origin is tuple:
        if not isinstance(value, list | tuple):
            raise bad(f"a list ({_type_name(hint)})")
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_json_value(args[0], v, f"{where}[{i}]") for i, v in enumerate(value))
        if len(value) != len(args):
            raise bad(f"a list of {len(args)} ({_type_name(hint)})")
        return tuple(_json_value(a, v, f"{where}[{i}]")
                     for i, (a, v) in enumerate(zip(args, value, strict=True)))
    if hint is bool:
        if not isinstance(value, bool):
            raise bad("true or false")
        return value
    if hint is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise bad("an integer")
        return value
    if hint is float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise bad("a number")
        return float(value)
    if hint is str:
        if not isinstance(value, str):
            raise bad("a string")
        return value
    raise ConfigError(f"config_from_dict: {where} has a type this reader does not know: {hint!r}")


def _type_name(hint) -> str:
    if hint is type(None):
        return "null"
    if typing.get_origin(hint) is not None:  # tuple[float, float], Literal[...]
        return repr(hint).replace("typing.", "")
    return getattr(hint, "__name__", repr(hint))


def _from_json(cls: type, data: dict, where: str):
    hints = typing.get_type_hints(cls)
    unknown = sorted(set(data) - set(_field_names(cls())))
    if unknown:
        raise ConfigError(f"config_from_dict: unknown fields {unknown} in {where or cls.__name__}")
    kwargs = {name: _json_value(hints[name], value, f"{where}.{name}" if where else name)
              for name, value in data.items()}
    try:
        return cls(**kwargs)
    except (ValueError, TypeError) as e:  # a dataclass's own check (__post_init__)
        raise ConfigError(f"config_from_dict: {where or cls.__name__}: {e}") from None


def config_from_dict(data: dict) -> TrainConfig:
    """Inverse of :func:`config_to_dict` for a :class:`TrainConfig`.

    Args:
      data: a dict as written by :func:`config_to_dict` (fields left out keep their defaults).

    Returns:
      The :class:`TrainConfig`.

    Raises:
      ConfigError: a field the current :class:`TrainConfig` does not have, or a value of
        another type than the field's (an integer for a number is fine; a list must have the
        tuple's length; a string must be one of a ``Literal``'s choices), naming the field.
    """
    return _from_json(TrainConfig, data, "")


def save_config(config: TrainConfig, path: str | Path) -> None:
    """Write ``config`` as indented JSON to ``path``.

    Args:
      config: the training configuration.
      path: the JSON file to write (overwritten).
    """
    Path(path).write_text(json.dumps(config_to_dict(config), indent=2) + "\n")


def load_config(path: str | Path) -> TrainConfig:
    """Read a :class:`TrainConfig` from a JSON file or from a run directory's ``config.json``.

    Args:
      path: a JSON file (from :func:`save_config`) or a run directory.

    Returns:
      The :class:`TrainConfig` (see :func:`config_from_dict`).

    Raises:
      ConfigFileError: the file (or the directory) does not exist.
      ConfigError: the file is not a JSON object of :class:`TrainConfig` fields (the message
        names the file).
    """
    path = Path(path)
    if path.is_dir():
        path = path / "config.json"
    if not path.is_file():
        where = path.parent if path.name == "config.json" else path
        what = "no config.json (not a run directory?)" if where.is_dir() else "does not exist"
        raise ConfigFileError(f"{where if where.is_dir() else path}: {what}")
    try:
        data = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as e:
        raise ConfigError(f"{path}: not a valid config file ({e})") from None
    if not isinstance(data, dict):
        raise ConfigError(f"{path}: not a valid config file (a JSON {type(data).__name__}, "
                          f"expected an object of TrainConfig fields)")
    try:
        return config_from_dict(data)
    except (ValueError, TypeError) as e:
        raise ConfigError(f"{path}: not a valid config file ({e})") from None


def config_changes(old, new, prefix: str = "") -> dict[str, tuple[Any, Any]]:
    """The fields in which two configs of one class differ, by dotted name.

    Args:
      old, new: config dataclass instances of the same class (e.g. two :class:`TrainConfig`).
      prefix: prepended to every name (used for the recursion).

    Returns:
      ``{"ppo.learning_rate": (old value, new value), ...}``; a section that is ``None`` on one
      side is one entry.

    Example:
        >>> from jaxloco.config import PRESETS
        >>> config_changes(PRESETS["cpu"], dataclasses.replace(PRESETS["cpu"], seed=3))
        {'seed': (0, 3)}
    """
    out: dict[str, tuple[Any, Any]] = {}
    for f in dataclasses.fields(old):
        a, b = getattr(old, f.name), getattr(new, f.name)
        name = f"{prefix}{f.name}"
        if dataclasses.is_dataclass(a) and type(a) is type(b):
            out.update(config_changes(a, b, name + "."))
        elif a != b:
            out[name] = (a, b)
    return out
