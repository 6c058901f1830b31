"""
Inter-grid estimates from local rational models (Tacx & Oomen, Figs. 5-6)
=========================================================================

A 2x2 system with two lightly damped modes, excited by an orthogonal random-phase multisine on a
coarse 3.5 Hz grid: :func:`jaxhinf.lrm` fits a local rational model at every line and
:func:`jaxhinf.local_peak` takes each model's maximum over its validity range (13). The figure
shows the true largest singular value, the local models and the at-grid points; the table
compares the at-grid and the inter-grid estimates with SLICOT's norm over noise realizations.

Run it with ``python examples/local_models.py --quick`` (small sizes) or without ``--quick``
for the published sizes; the figure and the table go to ``examples/output/``. It is not run
while the site is built (its compilations would take the docs build past CI's budget); the slow
test group runs it.

The script, ``examples/local_models.py``:

.. literalinclude:: ../../examples/local_models.py
   :language: python
   :lines: 1-
"""

# from the root of a checkout:  python examples/local_models.py --quick
