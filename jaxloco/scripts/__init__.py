"""The console scripts an installed package runs without the checkout: ``jaxloco-train``
(:mod:`jaxloco.scripts.train`), ``jaxloco-evaluate`` (:mod:`jaxloco.scripts.evaluate`) and
``jaxloco-play`` (:mod:`jaxloco.scripts.play`); ``examples/train.py``, ``evaluate.py`` and
``play.py`` run the same ``main``. Each is also ``python -m jaxloco.scripts.<name>``.
"""

__all__: list[str] = []
