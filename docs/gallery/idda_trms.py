"""
IDDA on the twin-rotor plant (Radac et al., Table 1, Figs. 2-5)
===============================================================

Iterative data-driven PI tuning of the twin-rotor vertical dynamics with NN gradient estimates,
reduced sensitivity and actuator constraints, against the exact ``jax.grad`` gradient, IFT and
SPSA; ARX closed-loop models and the step safeguard beyond the paper.

Run it with ``python examples/idda_trms.py --quick`` (small sizes) or without ``--quick`` for
the published sizes; the figures and tables go to ``examples/output/``. It is not run while the
site is built (it takes minutes); the slow test group runs it.

The script, ``examples/idda_trms.py``:

.. literalinclude:: ../../examples/idda_trms.py
   :language: python
   :lines: 1-
"""

# from the root of a checkout:  python examples/idda_trms.py --quick
