"""Policies on numpy arrays: an exported ONNX graph (onnxruntime, no JAX), a run's checkpoint
(through JAX), or zeros."""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Callable
from pathlib import Path

import numpy as np

from jaxloco import export

__all__ = ["Policy", "load_policy", "zero_policy"]


@dataclasses.dataclass
class Policy:
    """A deterministic policy on numpy arrays.

    Attributes:
      name: for messages.
      act: ``act(proprio (N, 48), scan_xyz (N, 17, 11, 3), footmap (N, 17, 11, 4)) -> (N, 12)``
        float32 numpy.
      directory: where its files are (the export or run directory), or ``None``.
      backend: ``"onnx"``, ``"jax"`` or ``"constant"``.
    """

    name: str
    act: Callable[[np.ndarray, np.ndarray, np.ndarray], np.ndarray]
    directory: Path | None
    backend: str


def _onnx_policy(onnx_path: Path) -> Policy:
    import onnxruntime as ort

    options = ort.SessionOptions()
    options.log_severity_level = 3  # the graph's unused constants are not worth a warning
    options.intra_op_num_threads = 1
    session = ort.InferenceSession(str(onnx_path), options, providers=["CPUExecutionProvider"])
    names = [i.name for i in session.get_inputs()]

    def act(proprio, scan_xyz, footmap):
        feed = dict(zip(names, (proprio, scan_xyz, footmap), strict=True))
        feed = {k: np.ascontiguousarray(v, np.float32) for k, v in feed.items()}
        return session.run(None, feed)[0]

    return Policy(onnx_path.stem, act, onnx_path.parent, "onnx")


def load_policy(path: str | Path, step: int | None = None) -> tuple[Policy, dict]:
    """A policy and its ``policy.json`` dict from an ONNX file, an export or a run directory.

    Args:
      path: a ``.onnx`` file (its JSON beside it: ``<stem>.json`` or ``policy.json``), a
        directory with ``policy.onnx`` (a ``jaxloco.export`` output), or a directory with
        ``config.json`` and ``checkpoints/`` (a training run, or an ``examples/export_policy.py``
        directory; read by the one loader, ``jaxloco.checkpoint.load_policy``, and run through
        JAX).
      step: checkpoint step of a run directory (default the newest).

    Returns:
      ``(policy, meta)``.

    Raises:
      FileNotFoundError: ``path`` is none of these (the message says what was looked for).
    """
    path = Path(path)
    if path.is_dir() and (path / "policy.onnx").exists():
        path = path / "policy.onnx"
    if path.suffix == ".onnx" and path.is_file():
        for meta_path in (path.with_suffix(".json"), path.parent / "policy.json"):
            if meta_path.exists():
                return _onnx_policy(path), json.loads(meta_path.read_text())
        raise FileNotFoundError(
            f"load_policy: argument 'path' {str(path)!r} has no {path.stem}.json or policy.json "
            "beside it (write both with examples/export_policy.py --onnx)"
        )
    if path.is_dir() and (path / "config.json").exists() and (path / "checkpoints").is_dir():
        import jax

        fn, config, got = export.load_deterministic_policy(path, step)
        jitted = jax.jit(fn)

        def act(proprio, scan_xyz, footmap):
            return np.asarray(jitted(proprio.astype(np.float32), scan_xyz.astype(np.float32),
                                     footmap.astype(np.float32)))

        meta = export.policy_metadata(config, {"run": str(path), "step": int(got)})
        return Policy(path.name, act, path, "jax"), meta
    raise FileNotFoundError(
        f"load_policy: argument 'path' is {str(path)!r}; expected a .onnx file, a directory with "
        "policy.onnx, or a run directory with config.json and checkpoints/"
    )


def zero_policy() -> Policy:
    """A policy that always outputs zeros: it stands in the default pose (a test's baseline).

    Returns:
      The :class:`Policy` (backend ``"constant"``).
    """

    def act(proprio, scan_xyz, footmap):
        return np.zeros((proprio.shape[0], 12), np.float32)

    return Policy("zero", act, None, "constant")
