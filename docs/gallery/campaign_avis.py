"""
A measurement campaign through files: Procedure 4 on the AVIS model
===================================================================

A campaign as it runs on the real vibration-isolation table: :class:`jaxhinf.Campaign`
writes an excitation file (the reference ``r`` of [O14 (30)] for the loop with the experimental
controller), the rig applies it and writes a record of the measured plant outputs, and the
campaign validates the record and computes the output of ``Delta_o`` by [O14 (31)]. The rig is
:class:`jaxhinf.CampaignRig` on the AVIS model with measurement noise, so nothing passes between
the estimator and the rig but CSV files; the same campaign runs from the command line
(:ref:`campaign files <campaign-files>`). The estimate is printed after every record, with
whether it has converged, beside SLICOT's norm of the model's ``Delta_o`` and the finite-time
norm at N that the iteration converges to.

The output and the figures below are those of the slow test group's run of
``python examples/campaign_avis.py --quick`` (smaller sizes than the paper's, the same code paths; the
date, machine and commit of the run are printed under the output). The site's build does not
run it: it takes about a minute on two cores. Without ``--quick`` it runs the published sizes and
writes to ``examples/output/``.
"""

# sphinx_gallery_thumbnail_number = 1
# sphinx_gallery_start_ignore
from _gallery_pages import slow_run

OUT = slow_run("campaign_avis")  # the slow run's figures, shown below
# sphinx_gallery_end_ignore
# python examples/campaign_avis.py --quick --out OUT

# %%
# The script
# ----------
#
# ``examples/campaign_avis.py``, as it is in the repository (the download below is this file):
#
# .. literalinclude:: ../../examples/campaign_avis.py
#    :language: python
