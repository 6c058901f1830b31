"""
A certified inter-grid estimate of a dual-Youla uncertainty ([TO] Table I)
==========================================================================

A 12th-order 2x2 mass-spring-damper system in closed loop with a PD controller, an 8th-order
nominal model, and the uncertainty of the robust-control-relevant structure [TO (24)] excited
by a multisine at a signal-to-noise ratio of 11: local rational models at every line, their
finite-frequency peaks certified by the generalized-KYP LMI of [TO] Theorem 1 [TO (22)-(23)]
with the bisection of [TO] Algorithm 1, and Table I beside the paper's values.

The output and the figures below are those of the slow test group's run of
``python examples/lrm_kyp_msd.py --quick`` (smaller sizes than the paper's, the same code paths; the
date, machine and commit of the run are printed under the output). The site's build does not
run it: it takes about 3 minutes on two cores. Without ``--quick`` it runs the published sizes and
writes to ``examples/output/``.
"""

# sphinx_gallery_thumbnail_number = 1
# sphinx_gallery_start_ignore
from _gallery_pages import slow_run

OUT = slow_run("lrm_kyp_msd")  # the slow run's figures, shown below
# sphinx_gallery_end_ignore
# python examples/lrm_kyp_msd.py --quick --out OUT

# %%
# The script
# ----------
#
# ``examples/lrm_kyp_msd.py``, as it is in the repository (the download below is this file):
#
# .. literalinclude:: ../../examples/lrm_kyp_msd.py
#    :language: python
