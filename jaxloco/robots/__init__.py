"""MJCF robot models (``a1.xml``), loaded by ``jaxloco.robot.build_model``.

A data package: it exports no Python names.
"""

__all__ = []
