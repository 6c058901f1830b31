"""
The AVIS uncertainty-modelling study (Oomen et al., Table I, Figs. 4, 10-13)
============================================================================

The main study, :func:`jaxhinf.robust.avis_study` (``jaxhinf avis`` runs it): the model of the active vibration isolation system, its
experimental controller, the control-relevant nominal fit, the dual-Youla uncertainty through
the noisy closed loop by SLICOT, an FRF grid, Procedure 2 with Procedure 4, Lanczos and local
models with KYP certificates, then Table I and the report.

Run it with ``python examples/avis_uncertainty.py --quick`` (small sizes) or without ``--quick``
for the published sizes; the figures and tables go to ``examples/output/``. It is not run while
the site is built (it takes minutes); the slow test group runs it.

The script, ``examples/avis_uncertainty.py``:

.. literalinclude:: ../../examples/avis_uncertainty.py
   :language: python
   :lines: 1-
"""

# from the root of a checkout:  python examples/avis_uncertainty.py --quick
