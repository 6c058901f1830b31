"""
A reference Monte Carlo study through the harness
=================================================

Twelve thousand plus three thousand realizations of the data-driven estimates through
:func:`jaxhinf.montecarlo.run`: keys folded per realization, vmapped blocks, checkpoints,
summaries with bootstrap intervals and the harness's plots.

Run it with ``python examples/montecarlo_noise.py --quick`` (small sizes) or without ``--quick``
for the published sizes; the figures and tables go to ``examples/output/``. It is not run while
the site is built (it takes minutes); the slow test group runs it.

The script, ``examples/montecarlo_noise.py``:

.. literalinclude:: ../../examples/montecarlo_noise.py
   :language: python
   :lines: 1-
"""

# from the root of a checkout:  python examples/montecarlo_noise.py --quick
