"""
The AVIS uncertainty-modelling study ([O14] Table I, Figs. 4, 10-13)
====================================================================

The main study, :func:`jaxhinf.robust.avis_study` (``jaxhinf avis`` runs it): the model of the
active vibration isolation system as the true plant, its experimental controller, a
control-relevant nominal model of order 8, the dual-Youla uncertainty ``Delta_o`` [O14 (29)] and
its norm by SLICOT, then the data-driven estimates through the noisy closed loop of [O14]
Procedure 4 [O14 (30)-(31)]: an FRF grid, [O14] Procedure 2 with the paper's estimator and with
Lanczos, and local models with KYP certificates; Table I beside the paper's values and the
report.

The output and the figures below are those of the slow test group's run of
``python examples/avis_uncertainty.py --quick`` (smaller sizes than the paper's, the same code paths; the
date, machine and commit of the run are printed under the output). The site's build does not
run it: it takes about 3 minutes on two cores. Without ``--quick`` it runs the published sizes and
writes to ``examples/output/``.
"""

# sphinx_gallery_thumbnail_number = 1
# sphinx_gallery_start_ignore
from _gallery_pages import slow_run

OUT = slow_run("avis_uncertainty")  # the slow run's figures, shown below
# sphinx_gallery_end_ignore
# python examples/avis_uncertainty.py --quick --out OUT

# %%
# The script
# ----------
#
# ``examples/avis_uncertainty.py``, as it is in the repository (the download below is this file):
#
# .. literalinclude:: ../../examples/avis_uncertainty.py
#    :language: python
