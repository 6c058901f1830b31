"""
A certified inter-grid estimate of a dual-Youla uncertainty (Tacx & Oomen, Table I)
===================================================================================

A 12th-order 2x2 mass-spring-damper system in closed loop with a PD controller, an 8th-order
nominal model, and the uncertainty of the dual-Youla structure excited by a multisine at a
signal-to-noise ratio of 11: local rational models at every line, their finite-frequency peaks
certified by the generalized-KYP LMI of Theorem 1, and Table I beside the paper's values.

Run it with ``python examples/lrm_kyp_msd.py --quick`` (small sizes) or without ``--quick`` for
the published sizes; the figures and tables go to ``examples/output/``. It is not run while the
site is built (it takes minutes); the slow test group runs it.

The script, ``examples/lrm_kyp_msd.py``:

.. literalinclude:: ../../examples/lrm_kyp_msd.py
   :language: python
   :lines: 1-
"""

# from the root of a checkout:  python examples/lrm_kyp_msd.py --quick
