"""
IDDA on the twin-rotor plant ([R] Table 1, Figs. 2-5)
=====================================================

Iterative data-driven PI tuning (:func:`jaxhinf.tuning.idda`, the steps S1-S5 of [R]) of the
twin-rotor vertical dynamics [R (34)-(35)]: the gradient of the cost [R (2)] from perturbed
closed-loop experiments [R (4)-(5)] through a neural-network model [R (6)-(9)] trained by
norm-optimal ILC [R (10)-(18)], the reduced-sensitivity cost [R (24)-(27)] and the actuator
constraints [R (28)-(32)]; every run beside the exact ``jax.grad`` gradient of the same
simulated experiment, IFT and SPSA, and, beyond the paper, ARX closed-loop models and a step
safeguard.

The output and the figures below are those of the slow test group's run of
``python examples/idda_trms.py --quick`` (smaller sizes than the paper's, the same code paths; the
date, machine and commit of the run are printed under the output). The site's build does not
run it: it takes about 4 minutes on two cores. Without ``--quick`` it runs the published sizes and
writes to ``examples/output/``.
"""

# sphinx_gallery_thumbnail_number = 1
# sphinx_gallery_start_ignore
from _gallery_pages import slow_run

OUT = slow_run("idda_trms")  # the slow run's figures, shown below
# sphinx_gallery_end_ignore
# python examples/idda_trms.py --quick --out OUT

# %%
# The script
# ----------
#
# ``examples/idda_trms.py``, as it is in the repository (the download below is this file):
#
# .. literalinclude:: ../../examples/idda_trms.py
#    :language: python
