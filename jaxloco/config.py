"""The training configuration: :class:`TrainConfig`, its presets, overrides and JSON.

* :class:`TrainConfig` and :data:`PRESETS` (``"cpu"``, ``"flat"``, ``"paper"``) are the one source
  of truth for an experiment (STYLE.md, habit 6).
* :func:`parse_cli` reads config fields from command-line arguments with tyro
  (``--num-envs 256 --env.stability com --network.policy-hidden 128 64``): every field is typed,
  so ``--stage2-iteration 1.5`` or ``--env.randomization.friction abc`` is refused at parse time.
* :func:`apply_overrides` is the ``--set dotted.name=value`` form (``"env.stability=com"``,
  ``"env.commands.heading=(-3.1416, 3.1416)"``) over the same parser, plus whole sections by name
  (``env.terrain=TEST``, ``env.noise=None``, ``env.noise=NoiseConfig``).
* :func:`config_to_dict` / :func:`config_from_dict` (:func:`save_config` / :func:`load_config`)
  write and read it as JSON; :func:`config_changes` lists the fields two configs differ in.

Every bad value raises :class:`ConfigError` (a ``ValueError``) with one line that names the field,
what it got and what it wanted.
"""

from __future__ import annotations

import ast
import contextlib
import dataclasses
import io
import json
import re
import types
import typing
from collections.abc import Sequence
from pathlib import Path
from typing import Any

# Imported here, not where it is used: tyro 1.0 hashes every name in ``builtins`` when first
# imported, and the interactive interpreter (and doctest) keeps its last shown value there as
# ``_``; a tuple holding a list then makes ``import tyro`` raise TypeError.
import tyro

from jaxloco import commands as commands_lib
from jaxloco import footmap as footmap_lib
from jaxloco import randomization as randomization_lib
from jaxloco import terrain as terrain_lib
from jaxloco.env import EnvConfig
from jaxloco.networks import NetworkConfig
from jaxloco.ppo import ENTROPY_COEF_BY_STAGE, PPOConfig

__all__ = [
    "TrainConfig",
    "PRESETS",
    "ConfigError",
    "ConfigFileError",
    "parse_cli",
    "apply_overrides",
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


@dataclasses.dataclass(frozen=True)
class TrainConfig:
    """One training run; defaults are the paper's (4096 robots, 24 steps, its PPO table).

    Attributes:
      num_envs: robots simulated in parallel (B); divisible by the device count.
      rollout_steps: control steps per robot per iteration (T, 24).
      iterations: PPO iterations (rollout + update) in the run.
      seed: seed of the network initialisation, the robots and the iteration keys.
      terrain_seed: seed of the terrain grid (evaluation uses another one by default).
      env: the environment.
      network: the actor-critic.
      ppo: PPO hyper-parameters of stage 1.
      stage2_iteration: iteration at which the paper's stage 2 starts (entropy coefficient
        ``stage2_entropy_coef``, everything else unchanged); ``None``: no stage 2.
      stage2_entropy_coef: the stage-2 entropy coefficient (0.002, the paper).
      checkpoint_every: iterations between checkpoints (and one at the end).
      keep_checkpoints: checkpoints kept on disk (the newest).
      log_every: iterations between console summaries and progress-bar updates (metrics are
        written to ``metrics.jsonl`` and TensorBoard every iteration).
      randomize_from_stage: domain randomization (``env.randomization``) and observation noise
        (``env.noise``) are on from this stage; before it the robot is nominal and its
        observations exact. 2 (default): the paper adds noise and randomization "during the
        fine-tuning stage"; 1: from the first iteration.
      random_episode_start: start each robot's first episode at a random step count in
        ``[0, episode length)`` (legged_gym's ``init_at_random_ep_len``), so that time-outs,
        command resampling and curriculum moves do not happen to every robot at once. Robots
        that fall within a few steps of each other (all of them, early in training) start their
        next episodes together again; their commands still resample apart, each on a clock with
        a random phase (``EnvState.resample_phase``).
    """

    num_envs: int = 4096
    rollout_steps: int = 24
    iterations: int = 15000
    seed: int = 0
    terrain_seed: int = 0
    env: EnvConfig = EnvConfig()
    network: NetworkConfig = NetworkConfig()
    ppo: PPOConfig = PPOConfig()
    stage2_iteration: int | None = None
    stage2_entropy_coef: float = ENTROPY_COEF_BY_STAGE[2]
    checkpoint_every: int = 500
    keep_checkpoints: int = 3
    log_every: int = 1
    randomize_from_stage: int = 2
    random_episode_start: bool = True

    def __post_init__(self) -> None:
        for name in ("num_envs", "rollout_steps", "iterations", "checkpoint_every",
                     "keep_checkpoints", "log_every"):
            value = getattr(self, name)
            if not (isinstance(value, int) and value > 0):
                raise ValueError(
                    f"TrainConfig: argument '{name}' must be an int > 0; got {value!r}"
                )
        if self.randomize_from_stage not in (1, 2):
            raise ValueError(
                f"TrainConfig: argument 'randomize_from_stage' must be 1 or 2; "
                f"got {self.randomize_from_stage!r}"
            )
        if self.stage2_iteration is not None and self.stage2_iteration < 0:
            raise ValueError(
                f"TrainConfig: argument 'stage2_iteration' must be >= 0 or None; "
                f"got {self.stage2_iteration!r}"
            )
        mb = self.ppo.num_minibatches
        if not (isinstance(mb, int) and mb > 0):
            raise ValueError(
                f"TrainConfig: argument 'ppo.num_minibatches' must be an int > 0; got {mb!r}"
            )
        if (self.num_envs * self.rollout_steps) % mb:
            raise ValueError(
                f"TrainConfig: num_envs x rollout_steps = {self.num_envs} x {self.rollout_steps} "
                f"is not divisible by ppo.num_minibatches = {self.ppo.num_minibatches}"
            )

    @property
    def steps_per_iteration(self) -> int:
        """Environment steps (robot control steps) per iteration, ``T * B``."""
        return self.num_envs * self.rollout_steps


_CPU_TERRAIN = terrain_lib.FLAT

PRESETS: dict[str, TrainConfig] = {
    # The README's main command: a few minutes on 2 CPU cores. 64 robots on one flat tile, only
    # the feet collide with the ground (10x faster MJX contacts on a CPU than feet+legs), no
    # domain randomization and no observation noise, the paper's MLP baseline encoder (flattened
    # heightmap; the footmap_attention encoder even at d = 16 makes an iteration 3.5x slower
    # here) with [128, 64] MLPs, learning rate 1e-3 (rsl_rl's default; the paper's 1e-4 moves
    # too little in a few hundred iterations). Shows the reward rising, not a finished gait.
    "cpu": TrainConfig(
        num_envs=64,
        iterations=300,
        env=EnvConfig(
            terrain=_CPU_TERRAIN,
            terrain_collision="feet",
            randomization=randomization_lib.NO_RANDOMIZATION,
            noise=None,
        ),
        network=NetworkConfig(encoder="mlp", policy_hidden=(128, 64), critic_hidden=(128, 64)),
        ppo=PPOConfig(learning_rate=1e-3),
        checkpoint_every=50,
        log_every=10,
    ),
    # Walking on flat ground (a GPU, 4096 robots): legged_gym learns this in minutes.
    "flat": TrainConfig(
        num_envs=4096,
        iterations=300,
        env=EnvConfig(terrain=terrain_lib.FLAT),
        checkpoint_every=50,
        randomize_from_stage=1,
    ),
    # The paper: 4096 robots, the six-terrain curriculum, its PPO table, two entropy stages.
    # The paper gives no iteration counts (25 h on an RTX 4090); 15000 + the switch at 10000 are
    # ours.
    "paper": TrainConfig(
        num_envs=4096,
        iterations=15000,
        env=EnvConfig(terrain=terrain_lib.TRAINING),
        ppo=PPOConfig.for_stage(1),
        stage2_iteration=10000,
        stage2_entropy_coef=ENTROPY_COEF_BY_STAGE[2],
        checkpoint_every=500,
    ),
}
"""Named experiments; start from one and override fields (:func:`apply_overrides`)."""


# --------------------------------------------------------------------------------------------
# The command line (tyro) and dotted overrides
# --------------------------------------------------------------------------------------------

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


# --------------------------------------------------------------------------------------------
# JSON
# --------------------------------------------------------------------------------------------


def config_to_dict(config) -> dict:
    """A config dataclass (nested) as JSON-ready dicts and lists.

    Args:
      config: a (possibly nested) config dataclass instance, e.g. a :class:`TrainConfig`.

    Returns:
      A dict of its fields; nested dataclasses become dicts, tuples become lists.
    """
    return json.loads(json.dumps(dataclasses.asdict(config)))


def _dataclass_in_hint(hint) -> type | None:
    if dataclasses.is_dataclass(hint):
        return hint
    if isinstance(hint, types.UnionType) or typing.get_origin(hint) is typing.Union:
        for arg in typing.get_args(hint):
            if dataclasses.is_dataclass(arg):
                return arg
    return None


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
        >>> config_changes(PRESETS["cpu"], apply_overrides(PRESETS["cpu"], ["seed=3"]))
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
