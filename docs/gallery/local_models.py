"""
Inter-grid estimates from local rational models ([TO] Figs. 5-6)
================================================================

A 2x2 system with two lightly damped modes, excited by an orthogonal random-phase multisine
on a coarse 3.5 Hz grid: :func:`jaxhinf.lrm` fits a local rational model [TO (8)-(12)] at every
line and :func:`jaxhinf.local_peak` takes each model's maximum over its validity range
[TO (13)]. The figure shows the true largest singular value, the local models and the at-grid
points; the table compares the at-grid and the inter-grid estimates with SLICOT's norm over
noise realizations.

The output and the figures below are those of the slow test group's run of
``python examples/local_models.py --quick`` (smaller sizes than the paper's, the same code paths; the
date, machine and commit of the run are printed under the output). The site's build does not
run it: it takes about 2 minutes on two cores. Without ``--quick`` it runs the published sizes and
writes to ``examples/output/``.
"""

# sphinx_gallery_thumbnail_number = 1
# sphinx_gallery_start_ignore
from _gallery_pages import slow_run

OUT = slow_run("local_models")  # the slow run's figures, shown below
# sphinx_gallery_end_ignore
# python examples/local_models.py --quick --out OUT

# %%
# The script
# ----------
#
# ``examples/local_models.py``, as it is in the repository (the download below is this file):
#
# .. literalinclude:: ../../examples/local_models.py
#    :language: python
