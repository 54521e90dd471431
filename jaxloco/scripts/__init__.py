"""The console scripts an installed package runs without the checkout: ``jaxloco-train``
(:mod:`jaxloco.scripts.train`), ``jaxloco-evaluate`` (:mod:`jaxloco.scripts.evaluate`),
``jaxloco-play`` (:mod:`jaxloco.scripts.play`) and ``jaxloco-export``
(:mod:`jaxloco.scripts.export`); ``examples/train.py``, ``evaluate.py``, ``play.py`` and
``export_policy.py`` run the same entry points. Each is also ``python -m jaxloco.scripts.<name>``.

The entry points (:func:`train_main`, ...) import their script only when called, so that an
install without the extra a script needs (the core ``pip install .`` is jax and numpy) gets one
``error:`` line naming the extra and exit status 2, not a ``ModuleNotFoundError`` traceback.
"""

from __future__ import annotations

import importlib
import sys

from jaxloco import _extras

__all__ = ["train_main", "evaluate_main", "play_main", "export_main", "EXTRA"]

EXTRA: dict[str, str] = {"train": "train", "evaluate": "train", "play": "deploy",
                         "export": "train"}
"""Script -> the extra of ``pyproject.toml`` it needs (``export --onnx`` and ``play`` of an
ONNX policy need ``deploy``, which includes ``train``)."""


def _launch(name: str, argv: list[str] | None) -> int:
    """Import ``jaxloco.scripts.<name>`` and run its ``main``; a missing optional package (at
    import or later, e.g. the ONNX converter) is one line naming the extra, exit status 2."""
    try:
        return importlib.import_module(f"jaxloco.scripts.{name}").main(argv)
    except ImportError as e:
        line = _extras.hint(e, f"jaxloco-{name}", EXTRA[name])
        if line is None:
            raise
        print(f"error: {line}", file=sys.stderr)
        return 2


def train_main(argv: list[str] | None = None) -> int:
    """``jaxloco-train``: :func:`jaxloco.scripts.train.main`.

    Args:
      argv: the arguments after the program name (default: the process's).

    Returns:
      The script's exit status; 2 with one ``error:`` line where an extra is missing.
    """
    return _launch("train", argv)


def evaluate_main(argv: list[str] | None = None) -> int:
    """``jaxloco-evaluate``: :func:`jaxloco.scripts.evaluate.main`.

    Args:
      argv: the arguments after the program name (default: the process's).

    Returns:
      The script's exit status; 2 with one ``error:`` line where an extra is missing.
    """
    return _launch("evaluate", argv)


def play_main(argv: list[str] | None = None) -> int:
    """``jaxloco-play``: :func:`jaxloco.scripts.play.main`.

    Args:
      argv: the arguments after the program name (default: the process's).

    Returns:
      The script's exit status; 2 with one ``error:`` line where an extra is missing.
    """
    return _launch("play", argv)


def export_main(argv: list[str] | None = None) -> int:
    """``jaxloco-export``: :func:`jaxloco.scripts.export.main`.

    Args:
      argv: the arguments after the program name (default: the process's).

    Returns:
      The script's exit status; 2 with one ``error:`` line where an extra is missing.
    """
    return _launch("export", argv)
