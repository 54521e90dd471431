"""The optional extras of ``pyproject.toml`` and the one line that names the extra a missing
import needs.

The core install (``pip install .``) is jax and numpy; the rest comes with extras. Where a module
or a console script meets a package the install lacks, it says which extra brings it, e.g.
``jaxloco.env needs mujoco (not installed): pip install 'jaxloco[env]'``, instead of a bare
``ModuleNotFoundError``. Standard library only; ``tests/test_packaging.py`` checks the tables
below against ``pyproject.toml``.
"""

from __future__ import annotations

import contextlib
import re
from collections.abc import Iterator

PACKAGES: dict[str, str] = {
    "flax": "flax",
    "optax": "optax",
    "mujoco": "mujoco",
    "mujoco.mjx": "mujoco-mjx",
    "orbax": "orbax-checkpoint",
    "tensorboardX": "tensorboardX",
    "tqdm": "tqdm",
    "matplotlib": "matplotlib",
    "PIL": "pillow",
    "tyro": "tyro",
    "jax2onnx": "jax2onnx",
    "onnxruntime": "onnxruntime",
    "imageio": "imageio",
    "brax": "brax",
    "mujoco_playground": "playground",
    "wandb": "wandb",
    "viser": "viser",
}
"""Import name -> the distribution an extra installs for it (the optional ones)."""

_LEARN = ("flax", "optax")
_ENV = ("flax", "mujoco", "mujoco.mjx")
_TRAIN = (*dict.fromkeys(_LEARN + _ENV), "orbax", "tensorboardX", "tqdm", "matplotlib", "PIL",
          "tyro")

EXTRAS: dict[str, tuple[str, ...]] = {
    "learn": _LEARN,
    "env": _ENV,
    "train": _TRAIN,
    "deploy": (*_TRAIN, "jax2onnx", "onnxruntime", "imageio"),
    "interop": (*_TRAIN, "brax", "mujoco_playground"),
    "wandb": (*_TRAIN, "wandb"),
    "viewer": (*_TRAIN, "jax2onnx", "onnxruntime", "imageio", "viser"),
}
"""Extra -> the import names it makes available (the extras it includes counted in), smallest
first: the first extra that has a package is the one a message names for it."""


def _import_name(name: str | None) -> str | None:
    """The :data:`PACKAGES` key of a missing module's name (``flax.linen`` -> ``flax``)."""
    while name:
        if name in PACKAGES:
            return name
        name = name.rpartition(".")[0]
    return None


def extra_for(module: str | None, preferred: str | None = None) -> str | None:
    """The extra to install for a missing module.

    Args:
      module: the missing module's name (``ModuleNotFoundError.name``), e.g. ``"tyro"`` or
        ``"mujoco.mjx"``.
      preferred: the extra of whatever needed it (a console script's), named when it brings the
        module.

    Returns:
      ``preferred`` if it brings ``module``, else the smallest extra that does; ``None`` for a
      module no extra brings.
    """
    name = _import_name(module)
    if name is None:
        return None
    if preferred is not None and name in EXTRAS[preferred]:
        return preferred
    return next(extra for extra, names in EXTRAS.items() if name in names)


def missing_module(error: ImportError) -> str | None:
    """The module an import error says is missing: a ``ModuleNotFoundError``'s ``name``, or
    ``package.name`` of ``from package import name`` where the submodule is absent (``from mujoco
    import mjx`` without mujoco-mjx: "cannot import name 'mjx' from 'mujoco'").

    Args:
      error: the import's error.

    Returns:
      The module's dotted name, or ``None`` where the error names none.
    """
    if isinstance(error, ModuleNotFoundError):
        return error.name
    m = re.match(r"cannot import name '([\w.]+)' from '([\w.]+)'", str(error))
    return f"{m.group(2)}.{m.group(1)}" if m else None


def hint(error: ImportError, what: str, preferred: str | None = None) -> str | None:
    """The one line that says which extra ``what`` needs, for a missing optional package.

    Args:
      error: the import's error (:func:`missing_module` reads the missing module's name).
      what: who needs it, e.g. ``"jaxloco.env"`` or ``"jaxloco-train"``.
      preferred: the extra to name where it brings the package (see :func:`extra_for`).

    Returns:
      ``"<what> needs <distribution> (not installed): pip install 'jaxloco[<extra>]' (in a
      checkout: pip install -e '.[<extra>]')"``, or ``None`` when the missing module is not an
      optional package of jaxloco's (a bug, or a package outside the extras: let it raise).
    """
    module = missing_module(error)
    extra = extra_for(module, preferred)
    if extra is None:
        return None
    package = PACKAGES[_import_name(module)]
    return (f"{what} needs {package} (not installed): pip install 'jaxloco[{extra}]' "
            f"(in a checkout: pip install -e '.[{extra}]')")


@contextlib.contextmanager
def required_by(what: str, preferred: str | None = None) -> Iterator[None]:
    """Around a module's optional imports: a missing optional package raises a
    ``ModuleNotFoundError`` whose message is :func:`hint`'s line and whose ``name`` is the
    missing module.

    Args:
      what: the module that imports, e.g. ``"jaxloco.env"``.
      preferred: the extra to name where it brings the package.

    Yields:
      Nothing; the body is the imports.
    """
    try:
        yield
    except ImportError as e:
        line = hint(e, what, preferred)
        if line is None:
            raise
        raise ModuleNotFoundError(line, name=missing_module(e)) from None
