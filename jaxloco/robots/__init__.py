"""MJCF robot models (``a1.xml``), loaded by ``jaxloco.robot.build_model``."""
